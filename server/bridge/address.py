"""Where the rig I/O is (`--io`): "sim", the simulated rig in process, or a bridge's URL,
"udp://HOST:PORT[?OPTIONS]", that says where the bridge is and how its link is judged."""

from __future__ import annotations

import math
from dataclasses import dataclass
from urllib.parse import parse_qs, urlsplit

from tribo.controller.rig_io import DEFAULT_MAX_MISSED_PERIODS

MAX_MISSED_LIMIT = 10_000
"""The largest `max_missed` a URL may ask (20 s at 2 ms): beyond, a dead link goes unseen."""
MAX_REPLY_TIMEOUT_MS = 1000.0


@dataclass(frozen=True, slots=True)
class BridgeAddress:
    """Where the bridge is and how the link is judged: "udp://HOST:PORT[?OPTIONS]"."""

    host: str
    port: int
    max_missed_periods: int = DEFAULT_MAX_MISSED_PERIODS
    reply_timeout_s: float | None = None  # None: `rig_io.REPLY_TIMEOUT_PERIODS` periods

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"udp://{host}:{self.port}"

    def options(self) -> dict[str, float | int]:
        """`UdpRigIO`'s keyword options of this address."""
        out: dict[str, float | int] = {"max_missed_periods": self.max_missed_periods}
        if self.reply_timeout_s is not None:
            out["reply_timeout_s"] = self.reply_timeout_s
        return out


URL_FORM = ("udp://HOST:PORT (port 1 to 65535), optionally ?max_missed=N (1 to "
            f"{MAX_MISSED_LIMIT}) and &reply_timeout_ms=X (above 0, at most "
            f"{MAX_REPLY_TIMEOUT_MS:g})")


def parse_udp_url(url: str) -> BridgeAddress:
    """The bridge address of "udp://HOST:PORT[?max_missed=N&reply_timeout_ms=X]"
    ("udp://[::1]:PORT" for IPv6); ValueError naming the accepted form otherwise."""
    if not isinstance(url, str):
        raise ValueError(f"a bridge is {URL_FORM}, got {url!r}")
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if (parts.scheme != "udp" or not parts.hostname or port is None or port == 0
            or parts.path or parts.fragment):
        raise ValueError(f"a bridge is {URL_FORM}, got {url!r}")
    try:
        query = parse_qs(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
    except ValueError:
        raise ValueError(f"{url!r}: the options are name=value pairs joined by &") from None
    unknown = sorted(set(query) - {"max_missed", "reply_timeout_ms"})
    if unknown:
        raise ValueError(f"{url!r}: unknown option {unknown[0]!r} (known: max_missed, "
                         "reply_timeout_ms)")
    for name, values in query.items():
        if len(values) > 1:
            raise ValueError(f"{url!r}: option {name!r} given {len(values)} times")
    max_missed = DEFAULT_MAX_MISSED_PERIODS
    if "max_missed" in query:
        text = query["max_missed"][0]
        if not (text.isascii() and text.isdigit() and len(text) <= 6
                and 1 <= int(text) <= MAX_MISSED_LIMIT):
            raise ValueError(f"{url!r}: max_missed is an integer from 1 to "
                             f"{MAX_MISSED_LIMIT} (periods in a row), got {text!r}")
        max_missed = int(text)
    timeout_s = None
    if "reply_timeout_ms" in query:
        text = query["reply_timeout_ms"][0]
        try:
            ms = float(text)
        except ValueError:
            ms = math.nan
        if not (math.isfinite(ms) and 0 < ms <= MAX_REPLY_TIMEOUT_MS):
            raise ValueError(f"{url!r}: reply_timeout_ms is a number above 0 and at most "
                             f"{MAX_REPLY_TIMEOUT_MS:g}, got {text!r}")
        timeout_s = ms * 1e-3
    return BridgeAddress(parts.hostname, port, max_missed, timeout_s)


def parse_io(text: str) -> BridgeAddress | None:
    """`--io`: "sim" (None: the simulated rig in process) or a bridge's udp:// URL."""
    if text == "sim":
        return None
    if isinstance(text, str) and text.startswith("udp:"):
        return parse_udp_url(text)
    raise ValueError(f"--io is 'sim' or {URL_FORM}, got {text!r}")

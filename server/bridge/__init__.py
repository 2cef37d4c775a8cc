"""The rig over the network: a UDP bridge protocol (docs/udp-protocol.md), the simulated
rig behind it (`plant`, `tribo plant`) and the console's `RigIO` over it (`rig_io`).

- `protocol`: the datagrams, versioned, little-endian, one fixed size per kind;
- `address`: `--io`'s forms, "sim" or a bridge's "udp://HOST:PORT[?OPTIONS]";
- `plant`: `PlantBridge`, the simulated rig stepped once per request, and its UDP server;
- `rig_io`: `UdpRigIO`, the console side: a session per handshake, a request per period,
  a reply awaited until a deadline, misses counted, a lost link reported by `faults()`.

The control system (`controller/`) never imports this package: the engine is handed a
`RigIO`, and this is one; the control process holds it as its rig backend
(`controller.rig_backend`), as it would hold the simulated one.
"""

from __future__ import annotations

from tribo.controller.model import RigModel
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.bridge.address import BridgeAddress, parse_io, parse_udp_url
from tribo.server.bridge.rig_io import HELLO_TIMEOUT_S, BridgeError, UdpRigIO

__all__ = ["BridgeAddress", "BridgeError", "UdpRigIO", "connect", "parse_io", "parse_udp_url"]


def connect(address: BridgeAddress | str, rig: RigModel | RigConfig, seed: int | None = None,
            *, require_reset: bool = False, **options: float | int) -> UdpRigIO:
    """The rig behind the bridge at `address` (a `BridgeAddress` or its "udp://HOST:PORT
    [?max_missed=N]" URL), checked against `rig`. `seed` restarts a simulated bridge's rig
    with that noise seed, so that a run gives the numbers it gives in process; a bridge that
    cannot reset (a real rig) is taken as it is, or refused when `require_reset`.
    `options` override `UdpRigIO`'s (reply_timeout_s, max_missed_periods,
    hello_timeout_s). Raises ValueError for a malformed url, BridgeError for a bridge that
    does not answer, is refused or does not match `rig`."""
    if isinstance(address, str):
        address = parse_udp_url(address)
    options = {**address.options(), **options}
    hello_timeout_s = float(options.pop("hello_timeout_s", HELLO_TIMEOUT_S))
    io = UdpRigIO(address.host, address.port, rig, connect=False, **options)
    try:
        io.handshake(seed, hello_timeout_s, require_reset=require_reset)
    except BaseException:
        io.close()
        raise
    return io

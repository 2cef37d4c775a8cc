"""Failed logins slow the next ones down: past PER_ACCOUNT failures for one account, or
PER_SOURCE from one address, within WINDOW_S, a login is refused (429, Retry-After) before
any password is checked, so guessing is slow and a flood costs no argon2 hashes.

In memory, per console: a restart forgets it (and a guesser gains one window)."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

PER_ACCOUNT = 5
"""Failed logins of one account per window (a person mistyping stays well under it)."""
PER_SOURCE = 20
"""Failed logins from one address per window (a lab PC shared by several people)."""
WINDOW_S = 60.0
MAX_KEYS = 10_000
"""Keys kept at most (the oldest forgotten first), so a flood of names cannot grow memory."""


class LoginThrottle:
    def __init__(self, per_account: int = PER_ACCOUNT, per_source: int = PER_SOURCE,
                 window_s: float = WINDOW_S, clock: Callable[[], float] = time.monotonic
                 ) -> None:
        self.limits = {"account": per_account, "source": per_source}
        self.window_s = window_s
        self.clock = clock
        self._failures: dict[tuple[str, str], deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, key: tuple[str, str], now: float) -> deque[float]:
        times = self._failures.get(key)
        if times is None:
            return deque()
        while times and times[0] <= now - self.window_s:
            times.popleft()
        return times

    def retry_after_s(self, name: str, source: str | None) -> float | None:
        """None: a login may be tried; else the seconds until one may."""
        now = self.clock()
        wait = 0.0
        with self._lock:
            for kind, value in (("account", name.lower()), ("source", source or "")):
                times = self._recent((kind, value), now)
                if len(times) >= self.limits[kind]:
                    wait = max(wait, times[-self.limits[kind]] + self.window_s - now)
        return wait if wait > 0 else None

    def failed(self, name: str, source: str | None) -> None:
        now = self.clock()
        with self._lock:
            for key in (("account", name.lower()), ("source", source or "")):
                self._failures.setdefault(key, deque()).append(now)
            while len(self._failures) > MAX_KEYS:
                self._failures.pop(next(iter(self._failures)))

    def succeeded(self, name: str) -> None:
        """The account's failures are forgotten (its source's are not)."""
        with self._lock:
            self._failures.pop(("account", name.lower()), None)

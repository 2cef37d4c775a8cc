"""Failed logins slow the next ones down. Within WINDOW_S, a login is refused (429, with
Retry-After) before any password is checked once there were PER_ACCOUNT_SOURCE failures of
one account from one address, PER_SOURCE failures from one address, or PER_ACCOUNT failures
of one account from anywhere: guessing is slow, a flood costs no argon2 hashes, and one
address cannot lock an account for everyone else with a handful of tries.

An attempt counts as a failure from the moment it is let through (so requests sent in
parallel are counted before their passwords are checked) until it succeeds. In memory, per
console: a restart forgets it (a guesser gains one window)."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

PER_ACCOUNT_SOURCE = 5
"""Failures of one account from one address (a person mistyping stays well under it)."""
PER_SOURCE = 20
"""Failures from one address, whatever the accounts (a lab PC shared by several people)."""
PER_ACCOUNT = 50
"""Failures of one account from anywhere: guessing from many addresses is slowed too."""
WINDOW_S = 60.0
MAX_KEYS = 10_000
"""Keys kept at most (the oldest forgotten first), so a flood of names cannot grow memory."""


class LoginThrottle:
    def __init__(self, per_account_source: int = PER_ACCOUNT_SOURCE,
                 per_source: int = PER_SOURCE, per_account: int = PER_ACCOUNT,
                 window_s: float = WINDOW_S, clock: Callable[[], float] = time.monotonic
                 ) -> None:
        self.window_s = window_s
        self.clock = clock
        self._limits = (per_account_source, per_source, per_account)
        self._failures: dict[tuple[str, ...], deque[float]] = {}
        self._lock = threading.Lock()

    @staticmethod
    def _keys(name: str, source: str | None) -> tuple[tuple[str, ...], ...]:
        name, source = name.lower(), source or ""
        return (("account@source", name, source), ("source", source), ("account", name))

    def _recent(self, key: tuple[str, ...], now: float) -> deque[float]:
        times = self._failures.get(key, deque())
        while times and times[0] <= now - self.window_s:
            times.popleft()
        return times

    def attempt(self, name: str, source: str | None) -> float | None:
        """Let a login be tried now (None; it counts as a failure until `succeeded`), or
        the seconds until one may be."""
        now = self.clock()
        keys = self._keys(name, source)
        with self._lock:
            wait = 0.0
            for key, limit in zip(keys, self._limits, strict=True):
                times = self._recent(key, now)
                if len(times) >= limit:
                    wait = max(wait, times[-limit] + self.window_s - now)
            if wait > 0:
                return wait
            for key in keys:
                self._failures.setdefault(key, deque()).append(now)
            while len(self._failures) > MAX_KEYS:
                self._failures.pop(next(iter(self._failures)))
        return None

    def succeeded(self, name: str, source: str | None) -> None:
        """The login was right: the account's failures from that address are forgotten,
        and the attempt no longer counts against the address or the account."""
        with self._lock:
            for key in self._keys(name, source):
                times = self._failures.get(key)
                if times:
                    times.pop()
            self._failures.pop(self._keys(name, source)[0], None)

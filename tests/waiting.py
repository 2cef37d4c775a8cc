"""Waiting for a state or an event in a test, never for a time: poll until it holds.

The timeout only bounds a hang (a loaded CI machine may take many times longer than a
quiet one): a test states what it waits for, and fails naming it if it never comes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

POLL_S = 0.05
"""How often a condition is asked again by default: quick enough not to slow a test
down, slow enough not to load the server the test is watching."""


def wait_until(predicate: Callable[[], T], timeout_s: float, what: str | Callable[[], str],
               *, interval_s: float = POLL_S) -> T:
    """Ask `predicate()` until it returns a true value, and return that value (so a test
    can wait for a state and use it). `timeout_s` passing first raises AssertionError
    naming `what` was waited for (a callable: asked then, to say what was seen last).
    The predicate is asked once more after the deadline, so a slow last poll still
    counts; `interval_s` 0 asks again at once (a predicate that itself blocks, such as a
    socket read)."""
    deadline = time.monotonic() + timeout_s
    while True:
        last_chance = time.monotonic() >= deadline
        value = predicate()
        if value:
            return value
        if last_chance:
            said = what() if callable(what) else what
            raise AssertionError(f"not within {timeout_s:g} s: {said}")
        if interval_s:
            time.sleep(interval_s)


def wait_for(what: str, get: Callable[[], T], accept: Callable[[T], object], timeout_s: float,
             *, interval_s: float = POLL_S) -> T:
    """`get()` polled (by `wait_until`) until `accept` holds of its value; that value, a
    falsy one too. The failure names `what` and the last value seen."""
    last: list[T] = []

    def accepted() -> tuple[T] | None:
        last[:] = [get()]
        return (last[0],) if accept(last[0]) else None

    return wait_until(accepted, timeout_s, lambda: f"{what} (last: {last[0]!r})",
                      interval_s=interval_s)[0]

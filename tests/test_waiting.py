"""tests/waiting.py: a wait returns what it waited for, or fails naming it."""

from __future__ import annotations

import itertools

import pytest

from tests import waiting
from tests.waiting import wait_for, wait_until


def test_the_wait_returns_the_first_true_value_and_asks_no_more():
    asked = itertools.count(1)
    seen: list[int] = []

    def third() -> dict | None:
        n = next(asked)
        seen.append(n)
        return {"status": "completed", "after": n} if n == 3 else None

    assert wait_until(third, 60, "the third call", interval_s=0) == {"status": "completed",
                                                                      "after": 3}
    assert seen == [1, 2, 3]


def test_a_wait_that_never_holds_fails_naming_what_it_waited_for():
    with pytest.raises(AssertionError, match=r"^not within 0 s: run 7 to end$"):
        wait_until(lambda: None, 0, "run 7 to end")


class FakeClock:
    """time.monotonic and time.sleep of tests.waiting: a sleep moves the clock on."""

    def __init__(self) -> None:
        self.now = 0.0
        self.sleeps: list[float] = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def test_the_condition_is_asked_once_more_after_the_deadline_and_the_failure_says_what_was_seen(
        monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(waiting.time, "monotonic", clock.monotonic)
    monkeypatch.setattr(waiting.time, "sleep", clock.sleep)
    seen: list[str] = []
    statuses = iter(["queued", "running", "running"])

    def ended() -> bool:
        seen.append(next(statuses))
        return False

    with pytest.raises(AssertionError, match=r"^not within 1 s: run 7 to end \(still running\)$"):
        wait_until(ended, 1.0, lambda: f"run 7 to end (still {seen[-1]})", interval_s=0.5)
    assert seen == ["queued", "running", "running"]  # at 0 s, 0.5 s, and 1 s: the deadline
    assert clock.sleeps == [0.5, 0.5]


def test_a_value_is_polled_until_accepted_and_returned_even_when_falsy():
    values = iter([[1, 2], [1], []])
    assert wait_for("no trip left", lambda: next(values), lambda v: v == [], 60,
                    interval_s=0) == []
    with pytest.raises(AssertionError, match=r"^not within 0 s: the latch \(last: \{'latched': "
                       r"False\}\)$"):
        wait_for("the latch", lambda: {"latched": False}, lambda s: s["latched"], 0)

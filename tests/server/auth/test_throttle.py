"""Failed logins are throttled per account and address, per address and per account, on a
clock the test turns; an attempt counts before its password is checked."""

from __future__ import annotations

from tribo.server.auth.throttle import LoginThrottle


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def throttle(**limits) -> tuple[LoginThrottle, Clock]:
    clock = Clock()
    values = {"per_account_source": 100, "per_source": 100, "per_account": 100, **limits}
    return LoginThrottle(**values, window_s=60, clock=clock), clock


def test_an_account_from_one_address_is_refused_until_the_window_passes():
    t, clock = throttle(per_account_source=3)
    for _ in range(3):
        assert t.attempt("Ada", "10.0.0.1") is None  # each a failure until it succeeds
        clock.t += 1
    assert t.attempt("ada", "10.0.0.1") == 57  # the first failure + 60 s
    assert t.attempt("ada", "10.0.0.2") is None  # from elsewhere she still may
    assert t.attempt("otto", "10.0.0.1") is None
    clock.t += 57
    assert t.attempt("ada", "10.0.0.1") is None


def test_parallel_attempts_are_counted_before_any_password_is_checked():
    t, _ = throttle(per_account_source=5)
    let_through = [t.attempt("ada", "10.0.0.1") is None for _ in range(40)]
    assert let_through.count(True) == 5


def test_an_address_is_refused_after_its_failures_whatever_the_names():
    t, _ = throttle(per_source=4)
    for i in range(4):
        t.attempt(f"name{i}", "10.0.0.9")
    assert t.attempt("someone", "10.0.0.9") == 60
    assert t.attempt("someone", "10.0.0.8") is None


def test_an_account_guessed_from_many_addresses_is_slowed_too():
    t, _ = throttle(per_account=10)
    for i in range(10):
        t.attempt("ada", f"10.0.1.{i}")
    assert t.attempt("ada", "10.0.2.1") == 60


def test_a_success_forgets_the_attempt_and_the_failures_from_that_address():
    t, _ = throttle(per_account_source=2, per_source=2)
    t.attempt("ada", "a")
    t.succeeded("ada", "a")
    t.attempt("ada", "a")
    assert t.attempt("ada", "a") is None  # one failure counted, not two
    t.succeeded("ada", "a")
    assert t.attempt("otto", "a") is None

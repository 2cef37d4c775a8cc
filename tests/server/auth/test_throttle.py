"""Failed logins are throttled per account and per address, on a clock the test turns."""

from __future__ import annotations

from server.auth.throttle import LoginThrottle


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_an_account_is_refused_after_its_failures_until_the_window_passes():
    clock = Clock()
    throttle = LoginThrottle(per_account=3, per_source=100, window_s=60, clock=clock)
    for _ in range(3):
        assert throttle.retry_after_s("Ada", "10.0.0.1") is None
        throttle.failed("Ada", "10.0.0.1")
        clock.t += 1
    assert throttle.retry_after_s("ada", "10.0.0.2") == 57  # the first failure + 60 s
    assert throttle.retry_after_s("otto", "10.0.0.1") is None
    clock.t += 57
    assert throttle.retry_after_s("ada", "10.0.0.1") is None


def test_an_address_is_refused_after_its_failures_whatever_the_names():
    clock = Clock()
    throttle = LoginThrottle(per_account=100, per_source=4, window_s=60, clock=clock)
    for i in range(4):
        throttle.failed(f"name{i}", "10.0.0.9")
    assert throttle.retry_after_s("someone", "10.0.0.9") == 60
    assert throttle.retry_after_s("someone", "10.0.0.8") is None


def test_a_success_forgets_the_accounts_failures():
    throttle = LoginThrottle(per_account=2, per_source=100, clock=Clock())
    throttle.failed("ada", "a")
    throttle.succeeded("ada")
    throttle.failed("ada", "a")
    assert throttle.retry_after_s("ada", "a") is None

"""The packaging tests: `slow` (a wheel build and a fresh venv), run in the normal suite;
`-m "not slow"` leaves them out."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: builds and installs the wheel (about a minute)")

"""The traces of one recipe of each step type are bit-identical to those recorded before
a change meant to move code, not behaviour (tests/golden.py records them)."""

from __future__ import annotations

import pytest

from tests.golden import CASES, fingerprint, recorded


@pytest.mark.parametrize("name", sorted(CASES))
def test_trace_is_bit_identical_to_the_recorded_one(name: str) -> None:
    want = recorded()[name]
    got = fingerprint(name)
    assert (got["rows"], got["columns"]) == (want["rows"], want["columns"])
    assert got["last_row"] == want["last_row"]
    assert got["rows_sha256"] == want["rows_sha256"]
    assert got["summary_sha256"] == want["summary_sha256"]

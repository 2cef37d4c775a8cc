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


def test_the_recorded_examples_hold_every_step_type() -> None:
    """A new step type is recorded too: its example joins an example's steps."""
    import json

    from tests.golden import ROOT
    from tribo.controller.steps.registry import STEP_TYPES

    held = {step["type"] for example, _, _ in CASES.values()
            for step in json.loads((ROOT / "examples" / example).read_text())["steps"]}
    assert held == set(STEP_TYPES)

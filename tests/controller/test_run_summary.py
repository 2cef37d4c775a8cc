"""The run summary's type (controller.run_summary): it declares every key the engine, the
control process and a headless run write, and reads a stored summary back as it was (or
not at all, when it is not one)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tests.golden import CASES
from tests.simrun import run_recipe
from tribo.controller.run_summary import EventRecord, RunSummary, StepResult, readable_summary
from tribo.server.values.json_ready import json_ready


def _keys(typed: type) -> frozenset[str]:
    return typed.__required_keys__ | typed.__optional_keys__


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_key_a_run_writes_is_declared_and_read_back_unchanged(case: str) -> None:
    example, rig, seed = CASES[case]
    recipe = json.loads((Path(__file__).parents[2] / "examples" / example).read_text())
    summary = json_ready(run_recipe(recipe, rig, seed=seed).summary)
    assert set(summary) <= _keys(RunSummary), set(summary) - _keys(RunSummary)
    assert len(summary["steps"]) >= 3 and summary["events"]
    for step in summary["steps"]:
        assert set(step) <= _keys(StepResult), set(step) - _keys(StepResult)
    for event in summary["events"]:
        assert set(event) <= _keys(EventRecord), set(event) - _keys(EventRecord)
    assert readable_summary(summary) == summary  # nothing dropped, nothing changed


def test_a_partial_or_older_summary_is_read_and_an_unreadable_one_is_none() -> None:
    partial = {"status": "completed", "duration_s": 12.5, "mu": None,
               "steps": [{"index": 0, "type": "force", "figures": {"rise_time_s": 0.25}}],
               "events": [{"t_s": 0.5, "kind": "a_kind_of_another_version", "step": 0,
                           "message": "m"}]}
    assert readable_summary(partial) == partial  # extra keys and unknown kinds kept
    assert readable_summary(None) is None
    for odd in ({"steps": "three"}, {"steps": [{"type": "force"}]}, {"samples": "many"},
                {"events": [{"t_s": "soon"}]}, [1, 2], "text"):
        assert readable_summary(odd) is None, odd


def test_figures_keep_their_kinds() -> None:
    figures = {"overshoot_n": 1.5, "samples": 3, "identified": True, "phase": "ramp",
               "rise_time_s": None}
    out = readable_summary({"steps": [{"index": 1, "type": "force", "figures": figures}]})
    assert out is not None
    got = out["steps"][0]["figures"]
    assert got == figures
    assert [type(v) for v in got.values()] == [float, int, bool, str, type(None)]
    assert not math.isnan(got["overshoot_n"])

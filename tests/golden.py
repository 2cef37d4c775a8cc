"""Test helper: the fingerprints of recorded traces, so a change meant to move code and not
behaviour can show the traces stayed the same bit for bit.

A fingerprint is the SHA-256 of a run's rows (every column as IEEE-754 doubles, in row order)
and of its summary (canonical JSON, floats by repr), with the row count and the last row kept
readable for a failure's message. `python -m tests.golden` records them again; do that only
when a change is meant to alter the traces, and say so in its commit.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from tests.simrun import run_recipe

ROOT = Path(__file__).resolve().parents[1]
RECORD = Path(__file__).parent / "controller" / "golden_traces.json"

CASES: dict[str, tuple[str, dict, int]] = {
    # name: (example recipe, rig overrides, seed); the four examples hold every step type
    "commissioning": ("commissioning.json", {}, 3),
    "stribeck": ("stribeck-200N.json", {}, 5),
    "wear_suspended": ("wear-test-dry.json", {"suspension": {"fitted": True}}, 11),
    "dynamic_lugre": ("dynamic-friction.json",
                      {"friction_pair": {"dynamics": {"model": "lugre",
                                                      "normal_force_lag_s": 0.02}}}, 7),
}


def _canonical(value: object) -> object:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    return value


def fingerprint(name: str) -> dict:
    """Run one case and return its fingerprint."""
    example, rig, seed = CASES[name]
    recipe = json.loads((ROOT / "examples" / example).read_text())
    outcome = run_recipe(recipe, rig, seed=seed)
    rows = np.asarray(outcome.rows, dtype=np.float64)
    summary = json.dumps(_canonical(outcome.summary), sort_keys=True)
    return {
        "rows": int(rows.shape[0]),
        "columns": int(rows.shape[1]),
        "rows_sha256": hashlib.sha256(np.ascontiguousarray(rows).tobytes()).hexdigest(),
        "summary_sha256": hashlib.sha256(summary.encode()).hexdigest(),
        "last_row": [repr(float(v)) for v in rows[-1]],
    }


def recorded() -> dict:
    return json.loads(RECORD.read_text())


if __name__ == "__main__":
    RECORD.write_text(json.dumps({name: fingerprint(name) for name in CASES}, indent=1) + "\n")
    print(f"recorded {RECORD}")

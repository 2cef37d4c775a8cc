"""Test helper: run a recipe on the simulated rig headless and keep its rows."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

from tribo.controller.engine import Engine
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, load_rig
from tribo.server.headless.run import run_to_completion


@dataclass(frozen=True)
class RunOutcome:
    summary: dict
    rows: tuple

    def figures(self, step_type: str, nth: int = 0) -> dict:
        matches = [s["figures"] for s in self.summary["steps"] if s["type"] == step_type]
        return matches[nth]


@lru_cache(maxsize=64)
def _run_cached(recipe_json: str, rig_json: str, seed: int, nominal: bool) -> RunOutcome:
    rig = load_rig(json.loads(rig_json))
    model = RigModel.build(rig) if nominal else exact_model(rig)
    recipe = validate_recipe(json.loads(recipe_json), rig, model=model)
    engine = Engine(SimulatedRigIO(rig, seed), model)
    rows: list[tuple] = []
    run_to_completion(engine, recipe, rows.append)
    return RunOutcome(engine.summary(), tuple(rows))


def run_recipe(recipe: dict, rig: dict | None = None, seed: int = 0,
               nominal: bool = False) -> RunOutcome:
    """Run on the reference rig with `rig` overrides, tuned from the plant's exact
    parameters (as a perfect commissioning would find them: the findings are the paper's,
    judged on a commissioned rig) or, `nominal`, from the nominal model an uncommissioned
    console uses; identical runs are computed once."""
    return _run_cached(json.dumps(recipe, sort_keys=True), json.dumps(rig or {}, sort_keys=True),
                       seed, nominal)

"""The force loop's robustness from a rig model (paper Figs. 6-7, docs/robustness.md):
the root loci and the tuning's limits, and their check by a simulated force step."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query

from tribo.controller.config import ControllerConfig
from tribo.controller.robustness import robustness_analysis
from tribo.server.api.errors import responses
from tribo.server.api.models import MAX_ID
from tribo.server.api.robustness_models import RobustnessCheckOut, RobustnessOut
from tribo.server.api.routes import ConsoleDep
from tribo.server.api.routes.rig_models import stored_version
from tribo.server.auth.guard import VIEWER
from tribo.server.console.rig_model import ActiveModel, version_on
from tribo.server.console.supervisor import Console

router = APIRouter(tags=["rig model"])

VersionQuery = Annotated[int | None, Query(
    ge=1, le=MAX_ID, description="a stored rig-model version (default: the active model)")]
PlantQuery = Annotated[Literal["rig", "ideal"], Query(
    description="rig: the rig file's truth; ideal: without its vertical friction and contact "
    "damping (and the compensator), the loop (16) describes")]
MethodQuery = Annotated[Literal["damping_optimum", "symmetrical_optimum"], Query(
    description="the vertical speed controller's tuning whose limits and Fig. 7 are given")]


def _model(console: Console, version_id: int | None) -> ActiveModel:
    """The active model, or a stored version on the current rig (404 unknown; 409 a
    version of another rig configuration, or one whose stored body is not a model of this
    rig, as activating it would be)."""
    if version_id is None:
        return console.rig_setup.active
    try:
        return version_on(console.rig_setup.rig, stored_version(console, version_id))
    except ValueError as exc:
        raise HTTPException(409, str(exc)) from None


@router.get("/api/rig/robustness", dependencies=[VIEWER], response_model=RobustnessOut,
            responses=responses(404, 409, 422),
            summary="Root loci of the full-order force loop (16) and the tuning's limits",
            description="From the active rig model (or `version_id`): Fig. 6, the damping "
            "optimum against the symmetrical optimum over Omega0, each axis tuned for "
            "itself; Fig. 7, the model's tuning on true axes of other stiffness, and the "
            "paper's framing (the model's axis tuned for another Omega0); the stability and "
            "bracket limits, the refusal beyond them and the warnings near them. A model "
            "whose tuning is refused still gets its loci, with the reason. Tens of ms.")
def get_robustness(console: ConsoleDep, version_id: VersionQuery = None,
                   method: MethodQuery = "damping_optimum") -> dict[str, Any]:
    active = _model(console, version_id)
    return {"model_version_id": active.version_id,
            **robustness_analysis(active.model, ControllerConfig(tuning=method))}


@router.get("/api/rig/robustness/check", dependencies=[VIEWER], response_model=RobustnessCheckOut,
            responses=responses(404, 409, 422),
            summary="The loci checked by a force step simulated with the plant's stiffness "
            "x 0.5 and x 2 of the model's",
            description="Touchdown, a hold and a force step (5 -> 10 % of the load-cell "
            "range) run by the engine on the simulated rig of the current rig file, whose "
            "stiffness is half and twice the model's, the controllers tuned from the model; "
            "the step's figures beside those (16) predicts. `plant=ideal` leaves out the "
            "vertical friction and contact damping that (16) omits. Tens of ms (the simulation's "
            "first use in the process loads its compiled kernels: a fraction of a second).")
def get_robustness_check(console: ConsoleDep, version_id: VersionQuery = None,
                         method: MethodQuery = "damping_optimum",
                         plant: PlantQuery = "rig") -> dict[str, Any]:
    # lazy: the simulation (its compiled kernels) on demand, not at the server's start
    from tribo.controller.sim.robustness_check import force_step_check

    active = _model(console, version_id)
    return {"model_version_id": active.version_id,
            **force_step_check(active.rig, active.model, ControllerConfig(tuning=method),
                               plant=plant)}

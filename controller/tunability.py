"""Whether the controllers can be tuned on a rig model, and if not why: a recipe's
controller section against the rig model that will tune the run (`controller_refusal`),
and the reason and circumstances the rig file's own check builds its refusal from
(`controller.sim.rig_file.untunable`: the rig file's plant, taken as exactly measured,
must be tunable, so that its commissioned model will be).

The vertical loop's tuning depends on the axis's natural frequency Omega0 (stiffness,
inertia, spindle ratio, suspension) and on the lumped lag T_sigma (torque lag plus
sampling period): a refusal states both with the tuning's own reason.
"""

from __future__ import annotations

import math

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.tuning import TuningInfeasibleError, stable_tuning
from tribo.controller.units import MS_PER_S


def tuning_error(model: RigModel, controller: ControllerConfig) -> str | None:
    """Why no stable tuning of `controller.tuning` exists on `model` (None: one does)."""
    try:
        stable_tuning(model, controller)
    except (TuningInfeasibleError, ValueError, ZeroDivisionError, OverflowError) as exc:
        return str(exc)
    return None


def controller_refusal(rig: RigModel, controller: ControllerConfig) -> str | None:
    """Why `controller`'s settings (tuning method, characteristic ratios) give no stable
    tuning from the rig model that will tune the run (None: they do)."""
    reason = tuning_error(rig, controller)
    if reason is None:
        return None
    return (f"no stable {controller.tuning} tuning with d2_omega {controller.d2_omega:g}, "
            f"d3_omega {controller.d3_omega:g}, d2_force {controller.d2_force:g} on this rig "
            f"({circumstances(rig, reason)})")


def circumstances(model: RigModel, reason: str) -> str:
    """The axis's Omega0 and T_sigma on `model` with the tuning's `reason`, shortened."""
    omega0 = math.sqrt(model.effective_stiffness_n_per_m / (
        model.spindle_ratio_rad_per_m ** 2 * model.vertical.inertia_kgm2))
    t_sigma_ms = (model.vertical.torque_lag_s + model.sampling.period_s) * MS_PER_S
    return f"Omega0 = {omega0:.4g} rad/s, T_sigma = {t_sigma_ms:.4g} ms: {_short(reason)}"


def _short(reason: str) -> str:
    """The tuning's reason without its derivation."""
    if "too stiff for the damping optimum" in reason or "damping optimum infeasible" in reason:
        return "the damping optimum has no positive gains"
    if "unstable" in reason:
        return "the force loop would be unstable"
    return reason.split(":", 1)[0][:200]

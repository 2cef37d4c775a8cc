"""Whether the controllers can be tuned on a rig, and if not, which field to change and to
what: the check `RigConfig` runs as part of validation (its plant, taken as exactly
measured, must be tunable, so that its commissioned model will be), and a recipe's
controller section against the rig model that will tune the run.

The vertical loop's tuning depends on the axis's natural frequency Omega0 (stiffness,
inertia, spindle ratio, suspension) and on the lumped lag T_sigma (torque lag plus
sampling period). When no stable tuning exists, the refusal names the one of these fields
the rig file set (or the stiffness), and the limit found by bisection with every other
value kept: "vertical.stiffness_n_per_m: 1e+12 N/m leaves no stable damping_optimum
tuning (...); it must stay below 5.78e+07 N/m".
"""

from __future__ import annotations

import math

from tribo.controller.config import ControllerConfig, RigConfig
from tribo.controller.model import RigModel
from tribo.controller.tuning import TuningInfeasibleError, stable_tuning
from tribo.controller.units import MS_PER_S

# (section, field, unit, the side of the limit on which the rig stays tunable)
_CAUSES: tuple[tuple[str, str, str, str], ...] = (
    ("vertical", "stiffness_n_per_m", "N/m", "below"),
    ("suspension", "stiffness_n_per_m", "N/m", "below"),
    ("vertical", "torque_lag_s", "s", "below"),
    ("sampling", "period_s", "s", "below"),
    ("vertical", "inertia_kgm2", "kg m^2", "above"),
    ("vertical", "spindle_ratio_rad_per_mm", "rad/mm", "above"),
)
_BISECTIONS = 48


def tuning_error(rig: RigConfig | RigModel, controller: ControllerConfig) -> str | None:
    """Why no stable tuning of `controller.tuning` exists on `rig` (None: one does): a rig
    model, or a rig file, whose plant is then taken as exactly measured."""
    model = rig if isinstance(rig, RigModel) else RigModel.of_rig_file(rig)
    try:
        stable_tuning(model, controller)
    except (TuningInfeasibleError, ValueError, ZeroDivisionError, OverflowError) as exc:
        return str(exc)
    return None


def _with(rig: RigConfig, section: str, field: str, value: float) -> RigConfig:
    part = getattr(rig, section).model_copy(update={field: value})
    return rig.model_copy(update={section: part})


def _bounds(rig: RigConfig, section: str, field: str) -> tuple[float, float]:
    """The field's own range (ge/le of its definition)."""
    lo, hi = 0.0, math.inf
    for meta in type(getattr(rig, section)).model_fields[field].metadata:
        lo = getattr(meta, "ge", None) or getattr(meta, "gt", None) or lo
        hi = getattr(meta, "le", None) or getattr(meta, "lt", None) or hi
    return lo, hi


def _limit(rig: RigConfig, controller: ControllerConfig, section: str, field: str,
           side: str) -> float | None:
    """The value of the field beyond which (with everything else kept) the rig stops being
    tunable, or None when no value in its range makes it tunable."""
    value = getattr(getattr(rig, section), field)
    lo, hi = _bounds(rig, section, field)
    good = lo if side == "below" else hi
    if tuning_error(_with(rig, section, field, good), controller) is not None:
        return None
    bad = value
    for _ in range(_BISECTIONS):  # geometric bisection: the ranges span decades
        mid = math.sqrt(good * bad)
        if tuning_error(_with(rig, section, field, mid), controller) is None:
            good = mid
        else:
            bad = mid
    return good


def _cause(rig: RigConfig) -> tuple[str, str, str, str]:
    """The field to blame: the first of _CAUSES the rig file set, else the stiffness."""
    for cause in _CAUSES:
        section, field = cause[0], cause[1]
        if section == "suspension" and not rig.suspension.fitted:
            continue
        if field in getattr(rig, section).model_fields_set:
            return cause
    return _CAUSES[0]


def untunable(rig: RigConfig, controller: ControllerConfig | None = None
              ) -> tuple[tuple[str, str], str] | None:
    """(location, one-line message) when the rig cannot be tuned with `controller` (the
    default controller settings when None), else None."""
    controller = controller or ControllerConfig()
    reason = tuning_error(rig, controller)
    if reason is None:
        return None
    section, field, unit, side = _cause(rig)
    value = getattr(getattr(rig, section), field)
    limit = _limit(rig, controller, section, field, side)
    what = (f"{value:.4g} {unit} leaves no stable {controller.tuning} tuning of the vertical "
            f"loop ({_circumstances(rig, reason)})")
    if limit is None:
        advice = f"no {field} in its range is tunable with the rest of this rig"
    else:
        advice = f"with the rest of this rig it must stay {side} {limit:.4g} {unit}"
    return (section, field), f"{what}; {advice}"


def controller_refusal(rig: RigModel, controller: ControllerConfig) -> str | None:
    """Why `controller`'s settings (tuning method, characteristic ratios) give no stable
    tuning from the rig model that will tune the run (None: they do)."""
    reason = tuning_error(rig, controller)
    if reason is None:
        return None
    return (f"no stable {controller.tuning} tuning with d2_omega {controller.d2_omega:g}, "
            f"d3_omega {controller.d3_omega:g}, d2_force {controller.d2_force:g} on this rig "
            f"({_circumstances(rig, reason)})")


def _circumstances(rig: RigConfig | RigModel, reason: str) -> str:
    omega0 = math.sqrt(rig.effective_stiffness_n_per_m / (
        rig.spindle_ratio_rad_per_m ** 2 * rig.vertical.inertia_kgm2))
    t_sigma_ms = (rig.vertical.torque_lag_s + rig.sampling.period_s) * MS_PER_S
    return f"Omega0 = {omega0:.4g} rad/s, T_sigma = {t_sigma_ms:.4g} ms: {_short(reason)}"


def _short(reason: str) -> str:
    """The tuning's reason without its derivation."""
    if "too stiff for the damping optimum" in reason or "damping optimum infeasible" in reason:
        return "the damping optimum has no positive gains"
    if "unstable" in reason:
        return "the force loop would be unstable"
    return reason.split(":", 1)[0][:200]


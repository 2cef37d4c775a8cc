"""What every step's schema shares: the strict base model, the limits every step has, and
the checks against the rig a step is validated for.

Rig-dependent limits use the pydantic validation context ``{"rig": RigFacts, "model":
RigModel or None, "profile_available": ...}`` (`controller.recipe.recipe_context`; a rig
file is a `RigFacts`: its hardware facts are all a step is checked against); without a
context the default rig applies.
"""

from __future__ import annotations

from typing import Any

from pydantic import ConfigDict, ValidationInfo
from pydantic_core import PydanticCustomError

from tribo.controller.model import RigModel
from tribo.controller.rig_facts import RigFacts
from tribo.controller.strict import StrictModel, fmt

__all__ = ["MAX_STEP_DURATION_S", "MIN_FORCE_N", "StepModel", "check_disk_rpm",
           "check_force", "check_implied_duration", "check_periodic_duration", "check_ramp",
           "context_model",
           "context_rig", "normal_force_limit_n", "rig_limit", "validation_context"]


MAX_STEP_DURATION_S = 86400.0
"""No step may last longer than one day (a typo such as 1e6 s must not start a long run)."""


MIN_FORCE_N = 1.0
"""The smallest normal force a step may ask for (chosen: three times the load cell's noise)."""


_DEFAULT_RIG: RigFacts | None = None


def validation_context(info: ValidationInfo) -> dict[str, Any]:
    """The validation context as a dict (empty when none was given)."""
    ctx = info.context
    return ctx if isinstance(ctx, dict) else {}


def context_rig(info: ValidationInfo) -> RigFacts:
    """The rig of the validation context (a rig file, or a dict of its facts), or the
    default rig."""
    global _DEFAULT_RIG
    rig = validation_context(info).get("rig")
    if rig is None:
        if _DEFAULT_RIG is None:
            _DEFAULT_RIG = RigFacts()
        return _DEFAULT_RIG
    if isinstance(rig, RigFacts):
        return rig
    if isinstance(rig, dict):
        return RigFacts.model_validate(rig)
    raise TypeError(f"validation context 'rig' must be a RigFacts (a rig file is one), not "
                    f"{type(rig).__name__}")


def rig_limit(message: str, **ctx: Any) -> PydanticCustomError:
    """A refusal by a limit of the rig (type `rig_limit`), the limit in its context."""
    return PydanticCustomError("rig_limit", message, ctx or None)


def normal_force_limit_n(rig: RigFacts) -> float:
    """The normal force interlock's limit on `rig` (a share of the load cell's range)."""
    return rig.load_cell.normal_range_n * rig.interlocks.normal_force_limit_pct / 100.0


def check_force(value: float, info: ValidationInfo, what: str = "") -> float:
    """A normal force a step asks for, at most the normal force interlock's limit (`what`
    prefixes the refusal's number when it is a sum)."""
    rig = context_rig(info)
    limit = normal_force_limit_n(rig)
    if value > limit:
        raise rig_limit(
            f"{what}{fmt(value)} N exceeds the normal force interlock's limit {fmt(limit)} N "
            f"({fmt(rig.interlocks.normal_force_limit_pct)} % of the load-cell normal range "
            f"{fmt(rig.load_cell.normal_range_n)} N)", limit=limit)
    return value


def check_disk_rpm(value: float, info: ValidationInfo, what: str = "") -> float:
    """A disk speed a step asks for, at most the rig's maximum (`what` prefixes the
    refusal's number when it is a sum)."""
    limit = context_rig(info).max_disk_speed_rpm
    if value > limit:
        raise rig_limit(
            f"{what}{fmt(value)} rpm exceeds the maximum disk speed {fmt(limit)} rpm "
            "(disk motor rated speed / belt ratio)",
            limit=limit,
        )
    return value


def check_ramp(value: float, info: ValidationInfo) -> float:
    """A ramp no longer than its step's duration_s."""
    duration = info.data.get("duration_s")
    if duration is not None and value > duration:
        raise PydanticCustomError(
            "ramp_too_long",
            f"ramp {fmt(value)} s is longer than the step's duration_s {fmt(duration)} s",
            {"limit": duration},
        )
    return value


def check_implied_duration(duration: float, what: str) -> None:
    """A step whose time follows from its fields (`what` says how) lasts at most a day."""
    if duration > MAX_STEP_DURATION_S:
        raise PydanticCustomError(
            "duration_limit",
            f"{what} last {fmt(duration)} s, longer than the {fmt(MAX_STEP_DURATION_S)} s "
            "(one day) step limit",
            {"limit": MAX_STEP_DURATION_S},
        )


def check_periodic_duration(count: float, info: ValidationInfo, unit: str = "periods") -> float:
    """`count` periods (or cycles) of the step's `frequency_hz` last at most a day."""
    frequency = info.data.get("frequency_hz")
    if frequency is not None:
        check_implied_duration(count / frequency, f"{fmt(count)} {unit} at {fmt(frequency)} Hz")
    return count


def context_model(info: ValidationInfo) -> RigModel:
    """The rig model of the validation context, or the rig's nominal model."""
    return validation_context(info).get("model") or RigModel.build(context_rig(info))


def _type_required(schema: dict[str, Any]) -> None:
    # The tag has a default for Python callers, but a JSON step without it is refused:
    # say so in the schema (OpenAPI discriminators need the property required).
    required = schema.setdefault("required", [])
    if "type" not in required:
        required.insert(0, "type")


class StepModel(StrictModel):
    """The base of every step's schema: its `type` tag required in JSON."""

    model_config = ConfigDict(json_schema_extra=_type_required)

"""The step families, registered once: type tag -> family, and the state machine that runs
a step of it.

The order here is the recipe schema's (the editor's list of step types, the types an
unknown one is answered with). A new step type is a module of this package defining its
`StepFamily`, the `_run` module beside it holding its state machine, and its line in
`FAMILIES`. A family names its state machine ("module:Class"), imported here when a run
first builds a step of it: the state machines import the control loops and numba, and
reading a recipe (the recipe model is built from this registry) must not.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Annotated, Any, Union

from pydantic import Field

from tribo.controller.steps.contact import LIFT_OFF, SAFE_STOP, SAFE_STOP_LABEL, TARE, TOUCHDOWN
from tribo.controller.steps.disk_speed import DISK_SPEED
from tribo.controller.steps.family import StepFamily, StepTraits
from tribo.controller.steps.force import FORCE
from tribo.controller.steps.harmonic_force import HARMONIC_FORCE
from tribo.controller.steps.harmonic_speed import HARMONIC_SPEED
from tribo.controller.steps.hold import HOLD
from tribo.controller.steps.identify_drive import IDENTIFY_DRIVE
from tribo.controller.steps.loading_curve import LOADING_CURVE
from tribo.controller.steps.oscillation import OSCILLATION
from tribo.controller.steps.presliding import PRESLIDING
from tribo.controller.steps.record_profile import RECORD_PROFILE
from tribo.controller.steps.wear_test import WEAR_TEST

if TYPE_CHECKING:
    from tribo.controller.steps.base import Step

__all__ = ["BY_TYPE", "FAMILIES", "STEP_TYPES", "StepSpec", "behaviour", "build_step",
           "step_label", "step_types_served", "types_with"]

FAMILIES: tuple[StepFamily, ...] = (
    TOUCHDOWN,
    RECORD_PROFILE,
    FORCE,
    DISK_SPEED,
    HARMONIC_SPEED,
    HARMONIC_FORCE,
    OSCILLATION,
    PRESLIDING,
    HOLD,
    LIFT_OFF,
    TARE,
    IDENTIFY_DRIVE,
    LOADING_CURVE,
    WEAR_TEST,
)

BY_TYPE: dict[str, StepFamily] = {family.type: family for family in FAMILIES}
"""Each family by its steps' type tag."""

STEP_TYPES: tuple[str, ...] = tuple(BY_TYPE)
"""The type tags a recipe's steps may have, in the schema's order."""

StepSpec = Annotated[
    Union[tuple(family.model for family in FAMILIES)],  # noqa: UP007 (a union built at run time)
    Field(discriminator="type"),
]
"""One recipe step as validated, told apart by its `type` field."""


def behaviour(step_type: str) -> type[Step]:
    """The state machine class of `step_type`'s steps (its family's `behaviour`)."""
    module, _, name = BY_TYPE[step_type].behaviour.partition(":")
    # lazy: start-up time (the state machines import numba; the recipe's schema must not)
    return getattr(importlib.import_module(f"{__package__}.{module}"), name)


def build_step(spec: Any) -> Step:
    """The state machine that runs the validated step `spec`."""
    return behaviour(spec.type)(spec)


def step_label(step_type: str) -> str:
    """A step type as people read it (a run's records name the safe stop too); an unknown
    type (a run recorded by another version) as it is."""
    if step_type == SAFE_STOP:
        return SAFE_STOP_LABEL
    family = BY_TYPE.get(step_type)
    return family.label if family is not None else step_type


def types_with(trait: str) -> frozenset[str]:
    """The step types whose families have `trait` (a `StepTraits` field, by name)."""
    if trait not in StepTraits.__dataclass_fields__:
        raise ValueError(f"no step trait {trait!r}")
    return frozenset(f.type for f in FAMILIES if getattr(f.traits, trait))


def step_types_served() -> dict[str, dict[str, Any]]:
    """Every step type a run's records may name, in the schema's order and the safe stop
    last, with its label and its traits (`StepTraits`, by name): what the report and the
    dashboard read instead of restating them."""
    served = {family.type: {"label": family.label, "traits": family.traits.as_dict()}
              for family in FAMILIES}
    served[SAFE_STOP] = {"label": SAFE_STOP_LABEL, "traits": StepTraits().as_dict()}
    return served

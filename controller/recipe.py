"""Test recipes: the public JSON format an operator submits, validated once, up front.

A recipe is a name, the controller settings and a list of steps. Validation refuses, before
the disk turns, anything the rig cannot do: every number is checked against its fixed range
and against the rig's own limits (load-cell range, vertical motor speed, disk speed; each
step's own, `controller.steps`), and the sequence is checked as a whole (force control
needs the specimen in contact, the disk-unevenness feedforward needs a recorded profile).

Rig-dependent limits use the pydantic validation context (`recipe_context`: the rig's
`RigFacts`, a rig file being one: its hardware facts are all a recipe is checked against);
without a context the default rig applies. Use `validate_recipe`: it turns pydantic's
errors into `RecipeError` whose locations read ``steps.2.force_n``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    Field,
    StringConstraints,
    ValidationError,
    ValidationInfo,
    model_validator,
)

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.rig_facts import RigFacts
from tribo.controller.steps.contact import SAFE_STOP
from tribo.controller.steps.family import RunPlan, SequenceState
from tribo.controller.steps.registry import BY_TYPE, StepSpec
from tribo.controller.steps.schema import context_model, validation_context
from tribo.controller.strict import FormatError, StrictModel, fmt, parse_json, refused
from tribo.controller.text import RULE, check_text

__all__ = [
    "MAX_SEED",
    "Recipe",
    "RecipeError",
    "estimate_duration_s",
    "recipe_context",
    "step_type",
    "validate_recipe",
]

MAX_SEED = 2**31 - 1
"""The largest noise seed of a run (the simulated rig's sensor noise)."""

_DEFAULT_CONTROLLER = ControllerConfig()


Name = Annotated[
    str, StringConstraints(strip_whitespace=True, min_length=1, max_length=100),
    AfterValidator(check_text),
]
"""A name shown to people: 1 to 100 characters, surrounding spaces removed, none that
`controller.text` refuses (it is shown in lists, logs and file names as it is)."""


class Recipe(StrictModel):
    """A test recipe: controller settings and the steps run in order."""

    name: Name = Field(..., description=f"recipe name, 1 to 100 characters, {RULE} "
                       "(surrounding spaces removed)")
    controller: ControllerConfig = Field(
        default_factory=ControllerConfig, description="control system settings for this run"
    )
    steps: list[StepSpec] = Field(
        ..., min_length=1, max_length=1000, description="steps, run in order (1 to 1000)"
    )
    max_normal_force_n: float | None = Field(
        None, ge=1, le=1e5, description="this test's own normal force trip limit, N (null: the "
        "rig's interlock limit only; below it, the lower one trips); no step may ask for more")

    @model_validator(mode="after")
    def _check_sequence(self, info: ValidationInfo) -> Recipe:
        """The steps in order, by their traits and their families' own rules."""
        seq = SequenceState(self.controller, context_model(info))
        profile = False  # asked only when the feedforward needs it (it may query a store)
        available = validation_context(info).get("profile_available", False)
        feedforward_checked = False

        for i, step in enumerate(self.steps):
            kind = step.type
            family = BY_TYPE[kind]
            traits = family.traits
            if traits.needs_contact and not seq.in_contact:
                seq.refuse(("steps", i), "sequence",
                           f"a {kind} step needs the specimen in contact, but "
                           f"{seq.lifted_note()}; add a touchdown step before it")
            elif traits.needs_lifted and seq.in_contact:
                seq.refuse(("steps", i), "sequence",
                           f"a {kind} step needs the specimen lifted, but it is in contact since "
                           f"steps.{seq.contact_at}; add a lift_off step before it")
            if family.check is not None:
                family.check(step, i, seq)
            if traits.sets_force:
                seq.force_ref_n, seq.force_at = step.force_n, i
            field = family.peak_force_field
            top_force = family.peak_force_of(step)
            if (top_force is not None and self.max_normal_force_n is not None
                    and top_force > self.max_normal_force_n):
                seq.refuse(("steps", i, field), "rig_limit",
                           f"{fmt(top_force)} N exceeds the recipe's max_normal_force_n "
                           f"{fmt(self.max_normal_force_n)} N")

            if traits.records_profile:
                profile = True
            elif traits.turns_disk and not feedforward_checked:
                feedforward_checked = True
                if self.controller.feedforward and not profile and not (
                        available() if callable(available) else available):
                    seq.refuse(("controller", "feedforward"), "sequence",
                               f"feedforward needs a disk profile: add a record_profile step "
                               f"before steps.{i} (the first {kind} step), or run with a stored "
                               "profile")

        if self.controller != _DEFAULT_CONTROLLER:  # the rig's own validation tuned the default
            # lazy: start-up time (the tuning imports numpy; most recipes keep the default)
            from tribo.controller.tunability import controller_refusal

            refusal = controller_refusal(context_model(info), self.controller)
            if refusal is not None:
                seq.refuse(("controller", "tuning"), "untunable", refusal)

        if seq.errors:
            raise ValidationError.from_exception_data(type(self).__name__, seq.errors)
        return self


class RecipeError(FormatError):
    """A recipe was refused; `errors` lists every problem found."""


def recipe_context(rig: RigFacts | None, profile_available: bool | Callable[[], bool],
                   model: RigModel | None = None) -> dict[str, Any]:
    """The validation context of a recipe (or of a model holding one) run on `rig` and
    tuned from `model` (None: the rig's nominal model); `profile_available` may be a
    callable, asked only if a recipe's feedforward needs it."""
    return {"rig": rig if rig is not None else RigFacts(),
            "profile_available": profile_available, "model": model}


def validate_recipe(
    data: dict[str, Any] | str,
    rig: RigFacts | None = None,
    profile_available: bool = False,
    model: RigModel | None = None,
) -> Recipe:
    """Validate a recipe (dict or JSON text) against `rig` (default rig when None), its
    controller settings against the rig model `model` that will tune the run (None: the
    rig's nominal model).

    `profile_available`: a disk profile stored by an earlier run exists, so the feedforward
    may be used without a record_profile step. Raises `RecipeError`.
    """
    if rig is not None and not isinstance(rig, RigFacts):
        raise TypeError(f"rig must be a rig file (see controller.sim.rig_file.load_rig) or "
                        f"its RigFacts, not {type(rig).__name__}")
    if isinstance(data, (str, bytes, bytearray)):
        data = parse_json(data, RecipeError, "recipe")
    try:
        return Recipe.model_validate(data, context=recipe_context(rig, profile_available,
                                                                  model))
    except ValidationError as exc:
        raise RecipeError(refused(exc, Recipe)) from None


def step_type(recipe: Any, index: int | None) -> str | None:
    """The type of step `index` of a recipe (a stored snapshot, whatever its shape): the
    safe stop past the last step, None when there is no step."""
    if index is None:
        return None
    steps = recipe.get("steps") if isinstance(recipe, dict) else None
    steps = steps if isinstance(steps, list) else []
    if 0 <= index < len(steps):
        entry = steps[index]
        return entry.get("type") if isinstance(entry, dict) else None
    return SAFE_STOP


def estimate_duration_s(recipe: Recipe, rig: RigFacts) -> float:
    """Nominal run time: the sum of the steps' planned durations, s, each as its family
    plans it (`StepFamily.plan`: a timed step its duration_s, a touchdown its gap at the
    lowering speed, an identification experiment as the rig's nominal model predicts it)."""
    plan = RunPlan(rig)
    for step in recipe.steps:
        BY_TYPE[step.type].plan(step, plan)
    return plan.total_s

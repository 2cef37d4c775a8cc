"""What makes a step type: its family, and what its rules and its estimate are handed.

A step family is everything one step type is, defined once in one module of this package
(say `force`): the schema an operator's step is validated by, its traits (what it does to
the rig), its label, its share of a recipe's duration estimate, any rule of its own about
the steps before it, and where the state machine that runs it is (its `_run` module:
`force_run`). The registry (`controller.steps.registry`) lists the families; the recipe,
the engine, the report and the dashboard (through `GET /api/schema/recipe`) read them from
there. The state machines import the control loops and numba, the schemas only pydantic:
reading a recipe (the console's and the CLI's start) loads no state machine.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.rig_facts import RigFacts
from tribo.controller.steps.schema import StepModel
from tribo.controller.units import RPM_TO_RAD_S, TWO_PI

__all__ = ["RunPlan", "SequenceState", "StepFamily", "StepTraits"]


@dataclass(frozen=True)
class StepTraits:
    """What a step does to the rig, as the recipe's sequence rules, the report and the
    dashboard read it (served as booleans by name)."""

    needs_contact: bool = False
    """Refused unless a touchdown before it left the specimen in contact."""
    needs_lifted: bool = False
    """Refused while the specimen is in contact."""
    sets_force: bool = False
    """Its `force_n` is the normal force the specimen is pressed with, and the force
    reference held after it ends."""
    holds_disk_speed: bool = False
    """Its `rpm` is a constant disk speed of the test."""
    turns_disk: bool = False
    """It turns the disk under the disk-unevenness feedforward (which needs a profile)."""
    records_profile: bool = False
    """It records the disk profile the feedforward uses."""

    def as_dict(self) -> dict[str, bool]:
        return asdict(self)


class RunPlan:
    """A recipe's duration estimate as its steps add to it, in order: the rig, its nominal
    model (an estimate must not know the plant), the time so far and what the steps before
    left (a lift_off: the next touchdown starts from the lift height)."""

    def __init__(self, rig: RigFacts) -> None:
        self.rig = rig
        self.model = RigModel.build(rig)
        self.total_s = 0.0
        self.lifted_off = False

    def add(self, seconds: float) -> None:
        self.total_s += seconds

    def carrier_speed_mm_s(self, motor_rpm: float) -> float:
        """The vertical carrier's speed at the vertical motor speed `motor_rpm`."""
        return motor_rpm * RPM_TO_RAD_S / self.rig.vertical.spindle_ratio_rad_per_mm


class SequenceState:
    """A recipe's steps checked in order as a whole: what the steps before this one left
    (contact, the force reference held) and the refusals found so far."""

    def __init__(self, controller: ControllerConfig, model: RigModel) -> None:
        self.controller = controller
        self.model = model  # the rig model that will tune and run the recipe
        self.in_contact = False
        self.contact_at: int | None = None  # the touchdown that made the contact
        self.lifted_at: int | None = None  # the lift_off that broke it
        self.force_ref_n = 0.0  # the force reference held at this point of the sequence
        self.force_at = 0  # ... and the step that set it
        self.errors: list[InitErrorDetails] = []

    def refuse(self, loc: tuple[str | int, ...], kind: str, message: str) -> None:
        self.errors.append(
            InitErrorDetails(type=PydanticCustomError(kind, message), loc=loc, input=None))

    def lifted_note(self) -> str:
        """Why the specimen is not in contact, as a refusal says it."""
        if self.lifted_at is None:
            return "no touchdown step comes before it"
        return f"the specimen was lifted off at steps.{self.lifted_at}"


@dataclass(frozen=True)
class StepFamily:
    """One step type: `model` its schema (its `type` field's tag names the family),
    `behaviour` where the `Step` that runs a validated step is ("module:Class" of this
    package, imported by `registry.behaviour` when a run builds one), `label` what people
    read it as, `plan` its share of the duration estimate, `traits` what it does to the
    rig, `peak_force_field` the field holding the most normal force it asks (refused above
    the recipe's max_normal_force_n, at that field), `peak_force` that force where it is
    not the field's value alone (a mean plus an amplitude), `check` its own rules about the
    steps before it (called after the traits' contact rules, before its force reference is
    taken)."""

    model: type[StepModel]
    behaviour: str
    label: str
    plan: Callable[[Any, RunPlan], None]
    traits: StepTraits = field(default_factory=StepTraits)
    peak_force_field: str | None = None
    peak_force: Callable[[Any], float] | None = None
    check: Callable[[Any, int, SequenceState], None] | None = None

    @property
    def type(self) -> str:
        """The type tag of the family's steps (the default of its model's `type`)."""
        return self.model.model_fields["type"].default

    def peak_force_of(self, step: Any) -> float | None:
        """The most normal force `step` asks (None for a family that asks none)."""
        if self.peak_force_field is None:
            return None
        if self.peak_force is not None:
            return self.peak_force(step)
        return getattr(step, self.peak_force_field)


REVERSAL_TORQUE_SHARE = 0.5
"""The share of the disk motor's peak torque a reversal may need (chosen: half, so the speed
loop keeps as much again to follow its reference)."""
REVERSAL_MU = 1.0
"""The friction coefficient a reversal is judged against (chosen: 1, more than a dry pair
shows; the pair's own is what the test measures, so it cannot be assumed smaller)."""


def reversal_refusal(seq: SequenceState, amplitude_rad_s: float, frequency_hz: float,
                     what: str, problem: str = "a reversal the disk cannot make in time",
                     advice: str = "lower frequency_hz or the amplitude") -> str | None:
    """Why the disk drive cannot reverse a harmonic disk speed of `amplitude_rad_s` at
    `frequency_hz` in time (None when it can): its peak acceleration, with the drive's own
    friction and the pad's at REVERSAL_MU under the force held, needs more than
    REVERSAL_TORQUE_SHARE of the disk motor's peak torque (the rig model's figures). At
    zero amplitude it is the check of a pad held against the drive (a breakaway ramp), with
    its own `problem` and `advice`."""
    disk = seq.model.disk
    belt = disk.belt_ratio
    accel_motor = amplitude_rad_s * TWO_PI * frequency_hz * belt
    pad_nm = REVERSAL_MU * seq.force_ref_n * disk.track_radius_m / belt
    need = disk.inertia_kgm2 * accel_motor + disk.coulomb_torque_nm + pad_nm
    allowed = REVERSAL_TORQUE_SHARE * disk.peak_torque_nm
    if need <= allowed:
        return None
    return (f"{problem}: {what} needs {need:.3g} N m of the "
            f"disk motor (its inertia, its friction and the pad's at mu {REVERSAL_MU:g} "
            f"under {seq.force_ref_n:g} N), more than {REVERSAL_TORQUE_SHARE:.0%} of its "
            f"peak torque, {allowed:.3g} N m; {advice}")

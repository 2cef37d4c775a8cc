"""The rig model: what the control system believes about the rig, and nothing else.

Three kinds of numbers describe a rig:

(a) facts of the hardware a lab writes down: the sampling period, the spindle and belt
    ratios, the track radius, the encoders' resolutions, the load cell's ranges, the
    motors' torque and speed limits, the start and lift heights, whether the leaf-spring
    suspension is fitted, the interlocks' trip limits; they come from the rig file
    (`RigFacts`, `controller.rig_facts`);
(b) parameters that must be measured on the rig (commissioning): per drive its inertia,
    torque lag, Coulomb and viscous friction; the vertical axis's effective stiffness (the
    spindle alone, or in series with the suspension); the load cell's zero offsets. Before
    a rig is commissioned they hold the reference rig's nominal (design) values, and the
    model says so (`source: nominal`); `MeasuredParameters` is their file, `model.json`,
    with the rig file's names and nesting;
(c) the simulated plant's truth (friction pair, surface, damping, noise, end stops, the
    true values of (b), the faults it is told to develop), which only the simulation knows
    (`controller.sim.truth`).

`RigModel` is (a) + (b), with the same names as the rig file: the tuning, the controllers,
the steps and the engine are handed a `RigModel` and never see (c).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from tribo.controller.rig_facts import (
    DiskFacts,
    FrictionPairFacts,
    InterlockConfig,
    LoadCellFacts,
    RigFacts,
    SamplingFacts,
    VerticalFacts,
)
from tribo.controller.strict import StrictModel
from tribo.controller.units import MM_PER_M

ModelSource = Literal["nominal", "identified"]

# (b)'s nominal values: the reference rig's design figures (docs/reference-rig.md)
NOMINAL_VERTICAL = {"inertia_kgm2": 2e-4, "torque_lag_s": 0.002, "coulomb_torque_nm": 0.05,
                    "viscous_nm_s_per_rad": 1e-5}
NOMINAL_DISK = {"inertia_kgm2": 8e-3, "torque_lag_s": 0.002, "coulomb_torque_nm": 0.1,
                "viscous_nm_s_per_rad": 2e-4}
NOMINAL_SPINDLE_STIFFNESS_N_PER_M = 1e7
NOMINAL_SUSPENSION_STIFFNESS_N_PER_M = 1e5


def series(a: float, b: float) -> float:
    """Two springs in series."""
    return a * b / (a + b)


# --------------------------------------------------------------------------- (b)


class DriveParameters(StrictModel):
    """A drive's measured parameters (at the motor shaft)."""

    inertia_kgm2: float = Field(..., ge=1e-7, le=10, description="J, kg m^2")
    torque_lag_s: float = Field(..., ge=1e-5, le=0.05, description="torque loop lag T_m, s")
    coulomb_torque_nm: float = Field(..., ge=0, le=1000, description="Coulomb friction, N m")
    viscous_nm_s_per_rad: float = Field(..., ge=0, le=100,
                                        description="viscous friction, N m s/rad")


class VerticalParameters(DriveParameters):
    effective_stiffness_n_per_m: float = Field(
        ..., ge=1e2, le=1e10, description="the vertical axis's stiffness c as a loading curve "
        "measures it: the spindle alone, or in series with the suspension, N/m")


class LoadCellParameters(StrictModel):
    normal_offset_n: float = Field(0.0, ge=-100, le=100,
                                   description="normal channel's zero offset, N (tare)")
    tangential_offset_n: float = Field(0.0, ge=-100, le=100,
                                       description="tangential channel's zero offset, N")


class SuspensionState(StrictModel):
    fitted: bool = Field(description="the suspension the stiffness was measured with")


class MeasuredParameters(StrictModel):
    """(b): what commissioning measures (`model.json`)."""

    source: ModelSource = Field(description="nominal (design values) or identified")
    vertical: VerticalParameters
    suspension: SuspensionState
    disk: DriveParameters
    load_cell: LoadCellParameters = Field(default_factory=LoadCellParameters)

    @classmethod
    def nominal(cls, suspension_fitted: bool) -> MeasuredParameters:
        """Before commissioning: the design values, for the suspension as fitted."""
        c = NOMINAL_SPINDLE_STIFFNESS_N_PER_M
        if suspension_fitted:
            c = series(c, NOMINAL_SUSPENSION_STIFFNESS_N_PER_M)
        return cls(source="nominal",
                   vertical=VerticalParameters(**NOMINAL_VERTICAL,
                                               effective_stiffness_n_per_m=c),
                   suspension=SuspensionState(fitted=suspension_fitted),
                   disk=DriveParameters(**NOMINAL_DISK))


# --------------------------------------------------------------------------- (a) + (b)


class VerticalModel(VerticalParameters, VerticalFacts):
    """The vertical axis: its facts, then what commissioning measured."""


class DiskModel(DriveParameters, DiskFacts):
    """The disk drive: its facts, then what commissioning measured."""


class LoadCellModel(LoadCellParameters, LoadCellFacts):
    """The load cell: its ranges, then its measured zero offsets."""


class RigModel(StrictModel):
    """(a) + (b): everything the control system may know of the rig."""

    source: ModelSource
    sampling: SamplingFacts
    vertical: VerticalModel
    suspension_fitted: bool
    disk: DiskModel
    load_cell: LoadCellModel
    friction_pair: FrictionPairFacts
    interlocks: InterlockConfig

    @classmethod
    def build(cls, rig: RigFacts, measured: MeasuredParameters | None = None) -> RigModel:
        """The facts of `rig` (a rig file: its facts alone) with `measured` (nominal values
        when None)."""
        if measured is None:
            measured = MeasuredParameters.nominal(rig.suspension.fitted)
        return cls(
            source=measured.source,
            sampling=SamplingFacts(**_facts(rig.sampling, SamplingFacts)),
            vertical=VerticalModel(**_facts(rig.vertical, VerticalFacts),
                                   **measured.vertical.model_dump()),
            suspension_fitted=rig.suspension.fitted,
            disk=DiskModel(**_facts(rig.disk, DiskFacts), **measured.disk.model_dump()),
            load_cell=LoadCellModel(**_facts(rig.load_cell, LoadCellFacts),
                                    **measured.load_cell.model_dump()),
            friction_pair=FrictionPairFacts(**_facts(rig.friction_pair, FrictionPairFacts)),
            interlocks=rig.interlocks)

    @property
    def spindle_ratio_rad_per_m(self) -> float:
        return self.vertical.spindle_ratio_rad_per_mm * MM_PER_M

    @property
    def effective_stiffness_n_per_m(self) -> float:
        return self.vertical.effective_stiffness_n_per_m

    @property
    def max_disk_speed_rpm(self) -> float:
        return self.disk.rated_speed_rpm / self.disk.belt_ratio


def _facts(part: StrictModel, facts: type[StrictModel]) -> dict[str, object]:
    """The fields of `facts` of a rig file's section: what the model may take of it."""
    return {name: getattr(part, name) for name in facts.model_fields}

"""The rig model: what the control system believes about the rig, and nothing else.

Three kinds of numbers describe a rig:

(a) facts of the hardware a lab writes down: the sampling period, the spindle and belt
    ratios, the track radius, the encoders' resolutions, the load cell's ranges, the
    motors' torque and speed limits, the start and lift heights, whether the leaf-spring
    suspension is fitted, the interlocks' trip limits; they come from the rig file
    (`RigConfig`);
(b) parameters that must be measured on the rig (commissioning): per drive its inertia,
    torque lag, Coulomb and viscous friction; the vertical axis's effective stiffness (the
    spindle alone, or in series with the suspension); the load cell's zero offsets. Before
    a rig is commissioned they hold the reference rig's nominal (design) values, and the
    model says so (`source: nominal`); `MeasuredParameters` is their file, `model.json`,
    with the rig file's names and nesting;
(c) the simulated plant's truth (friction pair, surface, damping, noise, end stops, the
    true values of (b), the faults it is told to develop), which only the simulation knows.

`RigModel` is (a) + (b), with the same names as the rig file: the tuning, the controllers,
the steps and the engine are handed a `RigModel` and never see (c).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from tribo.controller.config import InterlockConfig, RigConfig, StrictModel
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

    @classmethod
    def of_rig_file(cls, rig: RigConfig) -> MeasuredParameters:
        """What an exact commissioning of the rig file's plant would find: to validate a rig
        file (its plant must be tunable once measured) and for tests. The control system
        itself is always handed a model."""
        v, d, lc = rig.vertical, rig.disk, rig.load_cell
        return cls(
            source="identified",
            vertical=VerticalParameters(
                inertia_kgm2=v.inertia_kgm2, torque_lag_s=v.torque_lag_s,
                coulomb_torque_nm=v.coulomb_torque_nm,
                viscous_nm_s_per_rad=v.viscous_nm_s_per_rad,
                effective_stiffness_n_per_m=rig.effective_stiffness_n_per_m),
            suspension=SuspensionState(fitted=rig.suspension.fitted),
            disk=DriveParameters(inertia_kgm2=d.inertia_kgm2, torque_lag_s=d.torque_lag_s,
                                 coulomb_torque_nm=d.coulomb_torque_nm,
                                 viscous_nm_s_per_rad=d.viscous_nm_s_per_rad),
            load_cell=LoadCellParameters(normal_offset_n=lc.normal_offset_n,
                                         tangential_offset_n=lc.tangential_offset_n))


# --------------------------------------------------------------------------- (a) + (b)


class SamplingModel(StrictModel):
    period_s: float


class VerticalModel(StrictModel):
    rated_torque_nm: float
    peak_torque_nm: float
    rated_speed_rpm: float
    spindle_ratio_rad_per_mm: float
    encoder_counts_per_rev: float
    initial_gap_mm: float
    lift_height_mm: float
    inertia_kgm2: float
    torque_lag_s: float
    coulomb_torque_nm: float
    viscous_nm_s_per_rad: float
    effective_stiffness_n_per_m: float


class DiskModel(StrictModel):
    rated_torque_nm: float
    peak_torque_nm: float
    rated_speed_rpm: float
    belt_ratio: float
    track_radius_m: float
    motor_encoder_counts_per_rev: float
    disk_encoder_counts_per_rev: float
    inertia_kgm2: float
    torque_lag_s: float
    coulomb_torque_nm: float
    viscous_nm_s_per_rad: float


class LoadCellModel(StrictModel):
    normal_range_n: float
    tangential_range_n: float
    normal_offset_n: float
    tangential_offset_n: float


class FrictionPairModel(StrictModel):
    """The specimen's facts a lab writes down (its friction and wear are the test's
    result, not the model's)."""

    pin_contact_area_mm2: float
    pin_expansion_um_per_k: float


class RigModel(StrictModel):
    """(a) + (b): everything the control system may know of the rig."""

    source: ModelSource
    sampling: SamplingModel
    vertical: VerticalModel
    suspension_fitted: bool
    disk: DiskModel
    load_cell: LoadCellModel
    friction_pair: FrictionPairModel
    interlocks: InterlockConfig

    @classmethod
    def build(cls, rig: RigConfig, measured: MeasuredParameters | None = None) -> RigModel:
        """The facts of `rig` with `measured` (nominal values when None)."""
        if measured is None:
            measured = MeasuredParameters.nominal(rig.suspension.fitted)
        v, d, lc = rig.vertical, rig.disk, rig.load_cell
        mv, md, ml = measured.vertical, measured.disk, measured.load_cell
        return cls(
            source=measured.source,
            sampling=SamplingModel(period_s=rig.sampling.period_s),
            vertical=VerticalModel(
                rated_torque_nm=v.rated_torque_nm, peak_torque_nm=v.peak_torque_nm,
                rated_speed_rpm=v.rated_speed_rpm,
                spindle_ratio_rad_per_mm=v.spindle_ratio_rad_per_mm,
                encoder_counts_per_rev=v.encoder_counts_per_rev,
                initial_gap_mm=v.initial_gap_mm, lift_height_mm=v.lift_height_mm,
                **mv.model_dump()),
            suspension_fitted=rig.suspension.fitted,
            disk=DiskModel(
                rated_torque_nm=d.rated_torque_nm, peak_torque_nm=d.peak_torque_nm,
                rated_speed_rpm=d.rated_speed_rpm, belt_ratio=d.belt_ratio,
                track_radius_m=d.track_radius_m,
                motor_encoder_counts_per_rev=d.motor_encoder_counts_per_rev,
                disk_encoder_counts_per_rev=d.disk_encoder_counts_per_rev, **md.model_dump()),
            load_cell=LoadCellModel(normal_range_n=lc.normal_range_n,
                                    tangential_range_n=lc.tangential_range_n,
                                    **ml.model_dump()),
            friction_pair=FrictionPairModel(
                pin_contact_area_mm2=rig.friction_pair.pin_contact_area_mm2,
                pin_expansion_um_per_k=rig.friction_pair.pin_expansion_um_per_k),
            interlocks=rig.interlocks)

    @classmethod
    def of_rig_file(cls, rig: RigConfig) -> RigModel:
        """The facts of `rig` with its plant's exact parameters (see
        `MeasuredParameters.of_rig_file`)."""
        return cls.build(rig, MeasuredParameters.of_rig_file(rig))

    @property
    def spindle_ratio_rad_per_m(self) -> float:
        return self.vertical.spindle_ratio_rad_per_mm * MM_PER_M

    @property
    def effective_stiffness_n_per_m(self) -> float:
        return self.vertical.effective_stiffness_n_per_m

    @property
    def max_disk_speed_rpm(self) -> float:
        return self.disk.rated_speed_rpm / self.disk.belt_ratio


def rig_file_facts() -> frozenset[str]:
    """(a) as dotted rig-file paths (`disk.track_radius_m`): the fields `RigModel` takes from
    the rig file, derived from the classes (a section's fields less those `MeasuredParameters`
    supplies; a flattened scalar such as `suspension_fitted` is `suspension.fitted`), so a
    fact added to `RigModel` is one here. Everything else of the rig file is (c)."""
    measured = MeasuredParameters.model_fields
    facts: set[str] = set()
    for name, field in RigModel.model_fields.items():
        if name == "source":
            continue
        part = field.annotation
        if isinstance(part, type) and issubclass(part, StrictModel):
            supplied = measured[name].annotation.model_fields if name in measured else {}
            facts.update(f"{name}.{f}" for f in part.model_fields if f not in supplied)
        else:
            section = next(s for s in RigConfig.model_fields if name.startswith(f"{s}_"))
            facts.add(f"{section}.{name.removeprefix(section + '_')}")
    return frozenset(facts)

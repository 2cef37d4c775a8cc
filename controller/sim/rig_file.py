"""The rig file: the rig's hardware facts (`controller.rig_facts`) and the simulated plant's
truth (`controller.sim.truth`) in one document, section by section as a lab writes it, and
when it is accepted.

Each section of the file holds the facts and the truth of one part of the rig (the vertical
axis: its motor's ratings, its spindle ratio, encoder and heights, which the controllers
are told, and its true inertia, friction and stiffness, which they are not); `rig_section`
composes a section from the two definitions, field by field in the file's order, so that a
rig file reads, validates and refuses exactly as one model. `RigConfig` is a `RigFacts`:
the control system is handed a rig file and reads its facts alone.

A rig is accepted only if the simulation can integrate it, the specimen clears the surface
at rest, and the controllers can be tuned on it (default settings) with its plant taken as
exactly measured (`exact_model`): an untunable rig is refused with the field and the limit
found for it (`untunable`) instead of failing later in the control process.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import Field, ValidationError, create_model, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.config import ControllerConfig
from tribo.controller.faults import MAX_FAULTS, Fault
from tribo.controller.model import (
    DriveParameters,
    LoadCellParameters,
    MeasuredParameters,
    RigModel,
    SuspensionState,
    VerticalParameters,
    series,
)
from tribo.controller.rig_facts import (
    DiskFacts,
    FrictionPairFacts,
    LoadCellFacts,
    RigFacts,
    SamplingFacts,
    SuspensionFacts,
    VerticalFacts,
)
from tribo.controller.sim.truth import (
    DiskTruth,
    FrictionPairTruth,
    LoadCellTruth,
    SamplingTruth,
    SuspensionTruth,
    ThermalConfig,
    VerticalTruth,
)
from tribo.controller.strict import FormatError, StrictModel, parse_json, refused
from tribo.controller.tunability import circumstances, tuning_error
from tribo.controller.units import MM_PER_UM, MS_PER_S

__all__ = ["DiskConfig", "FrictionPairConfig", "LoadCellConfig", "RigConfig", "RigConfigError",
           "SamplingConfig", "SuspensionConfig", "VerticalConfig", "exact_model",
           "exact_parameters", "load_rig", "rig_section", "untunable"]


def rig_section(name: str, *parts: type[StrictModel], layout: tuple[str, ...] | None = None,
                doc: str | None = None) -> type[StrictModel]:
    """A section of the rig file: the fields of `parts` (its facts, its truth), each as its
    part defines it, in the file's order `layout` (None: the parts' fields in turn). A
    layout that does not name every field of the parts once stops this module from loading:
    a field added to a part must be given its place in the file."""
    defined = {field: info for part in parts for field, info in part.model_fields.items()}
    if sum(len(part.model_fields) for part in parts) != len(defined):
        raise TypeError(f"{name}: {', '.join(p.__name__ for p in parts)} define a field twice")
    layout = tuple(defined) if layout is None else layout
    if sorted(layout) != sorted(defined):
        missing = sorted(set(defined) - set(layout))
        unknown = sorted(set(layout) - set(defined))
        raise TypeError(f"{name}: the layout must name each field of "
                        f"{', '.join(p.__name__ for p in parts)} once (missing: {missing}, "
                        f"unknown or twice: {unknown or sorted(layout)})")
    return create_model(name, __base__=StrictModel, __module__=__name__, __doc__=doc,
                        **{field: (defined[field].annotation, defined[field])
                           for field in layout})


SamplingConfig = rig_section("SamplingConfig", SamplingFacts, SamplingTruth)
VerticalConfig = rig_section("VerticalConfig", VerticalFacts, VerticalTruth, layout=(
    "inertia_kgm2", "torque_lag_s", "rated_torque_nm", "peak_torque_nm", "rated_speed_rpm",
    "coulomb_torque_nm", "viscous_nm_s_per_rad", "spindle_ratio_rad_per_mm",
    "stiffness_n_per_m", "contact_damping_ratio", "encoder_counts_per_rev", "initial_gap_mm",
    "lift_height_mm", "end_stop_margin_mm"))
SuspensionConfig = rig_section("SuspensionConfig", SuspensionFacts, SuspensionTruth)
DiskConfig = rig_section("DiskConfig", DiskFacts, DiskTruth, layout=(
    "inertia_kgm2", "torque_lag_s", "rated_torque_nm", "peak_torque_nm", "rated_speed_rpm",
    "belt_ratio", "coulomb_torque_nm", "viscous_nm_s_per_rad", "track_radius_m",
    "motor_encoder_counts_per_rev", "disk_encoder_counts_per_rev", "profile_um"))
FrictionPairConfig = rig_section("FrictionPairConfig", FrictionPairTruth, FrictionPairFacts,
                                 doc=FrictionPairTruth.__doc__)
LoadCellConfig = rig_section("LoadCellConfig", LoadCellFacts, LoadCellTruth)


class RigConfig(RigFacts):
    """The simulated tribometer. Defaults are the reference rig (`docs/reference-rig.md`)."""

    sampling: SamplingConfig = Field(default_factory=SamplingConfig)
    vertical: VerticalConfig = Field(default_factory=VerticalConfig)
    suspension: SuspensionConfig = Field(default_factory=SuspensionConfig)
    disk: DiskConfig = Field(default_factory=DiskConfig)
    friction_pair: FrictionPairConfig = Field(default_factory=FrictionPairConfig)
    load_cell: LoadCellConfig = Field(default_factory=LoadCellConfig)
    thermal: ThermalConfig = Field(default_factory=ThermalConfig)
    faults: list[Fault] = Field(
        default_factory=list, max_length=MAX_FAULTS, description="simulation only: faults "
        "the simulated rig develops during a run (`controller.faults`)")

    @property
    def effective_stiffness_n_per_m(self) -> float:
        """Spindle in series with the leaf springs when they are fitted (paper, Sec. 2.3)."""
        c_sp = self.vertical.stiffness_n_per_m
        if not self.suspension.fitted:
            return c_sp
        return series(c_sp, self.suspension.stiffness_n_per_m)

    @property
    def surface_peak_mm(self) -> float:
        """The disk surface's highest point above its mean (the harmonics' amplitudes)."""
        return sum(h.amplitude_um for h in self.disk.profile_um) * MM_PER_UM

    @model_validator(mode="after")
    def _runnable(self) -> RigConfig:
        """A rig is accepted only if the simulation can integrate it, the specimen clears
        the surface at rest, and the controllers can be tuned on it (default settings): a
        rig the loop cannot run is refused here, naming the field and its limit."""
        refusal = self._unintegrable() or untunable(self)
        if refusal is not None:
            loc, message = refusal
            raise ValidationError.from_exception_data(type(self).__name__, [InitErrorDetails(
                type=PydanticCustomError("unrunnable", message), loc=loc,
                input=getattr(getattr(self, loc[0]), loc[1]))])
        return self

    def _unintegrable(self) -> tuple[tuple[str, str], str] | None:
        """The first of the simulation's own conditions the rig breaks: a viscous friction
        the explicit sub-step integrates stably (b h / J below 1), start and lift heights
        above the surface's highest point, a LuGre pair whose Stribeck curve stays above 0, a
        soft travel limit beyond it, a load cell whose noise the frozen-cell interlock
        needs."""
        v, d = self.vertical, self.disk
        sub_step_s = self.sampling.period_s / self.sampling.integration_substeps
        for section, part, step_s in (("vertical", v, sub_step_s),
                                      ("disk", d, self.sampling.period_s)):
            limit = part.inertia_kgm2 / step_s
            if part.viscous_nm_s_per_rad >= limit:
                return (section, "viscous_nm_s_per_rad"), (
                    f"{part.viscous_nm_s_per_rad:g} N m s/rad is too much for the simulation's "
                    f"step of {step_s * MS_PER_S:g} ms with this inertia: it must stay below "
                    f"{limit:.4g} N m s/rad (inertia / step)")
        peak = self.surface_peak_mm
        for field in ("initial_gap_mm", "lift_height_mm"):
            height = getattr(v, field)
            if height <= peak:
                return ("vertical", field), (
                    f"{height:g} mm does not clear the disk surface, whose highest point is "
                    f"{peak:.4g} mm above its mean (disk.profile_um): it must be more")
        pair = self.friction_pair
        if pair.dynamics.model == "lugre":
            if self.sampling.integration_substeps < LUGRE_MIN_SUBSTEPS:
                return ("sampling", "integration_substeps"), (
                    f"a LuGre pair needs at least {LUGRE_MIN_SUBSTEPS} sub-steps a period: "
                    "with fewer, a stiff contact (sigma0_per_m of 1e6 or more) chatters at "
                    "rest instead of holding")
            for field in ("mu_static", "mu_coulomb"):
                if getattr(pair, field) <= 0.0:
                    return ("friction_pair", field), (
                        "a LuGre pair's bristles relax towards the Stribeck curve, which "
                        "must not reach 0 anywhere: give mu_static and mu_coulomb more than 0 "
                        "(or use dynamics.model \"static\")")
        lc, lim = self.load_cell, self.interlocks
        if lc.noise_n == 0.0 and lim.load_cell_frozen_periods > 0:
            return ("load_cell", "noise_n"), (
                "a noise-free load cell reads the same value every period, which the "
                "load_cell_frozen interlock takes for a stuck cell: give noise_n more than 0 "
                "(any real amplifier's reading flickers) or set "
                "interlocks.load_cell_frozen_periods to 0")
        reach = v.initial_gap_mm + peak
        if self.interlocks.travel_max_mm <= reach:
            return ("interlocks", "travel_max_mm"), (
                f"{self.interlocks.travel_max_mm:g} mm does not reach the disk surface, "
                f"whose highest point is {reach:.4g} mm from the carrier's start "
                "(vertical.initial_gap_mm and disk.profile_um): it must be more")
        return None


LUGRE_MIN_SUBSTEPS = 4
"""The fewest sub-steps a period a LuGre pair is simulated with (chosen from the stiffest
pairs the rig file accepts: at 100 N and sigma0_per_m 1e6 to 1e7, a disk held at rest under
half its breakaway torque flips its friction's sign every period with 1 sub-step, never
with 4)."""


class RigConfigError(FormatError):
    """A rig file was refused; `errors` lists every problem found (how it is read and how a
    refusal is worded are `controller.strict`'s)."""


def load_rig(data: dict[str, Any] | str | None) -> RigConfig:
    """A rig from a rig file's dict or JSON text; None gives the default rig. Nested
    sections are partial overrides: other values keep their defaults. Raises
    `RigConfigError` naming every field refused."""
    if data is None:
        return RigConfig()
    if isinstance(data, (str, bytes, bytearray)):
        data = parse_json(data, RigConfigError, "rig file")
    try:
        return RigConfig.model_validate(data)
    except ValidationError as exc:
        raise RigConfigError(refused(exc, RigConfig)) from None


# --------------------------------------------------------------------------- the plant measured


def exact_parameters(rig: RigConfig) -> MeasuredParameters:
    """What an exact commissioning of the rig file's plant would find: to validate a rig
    file (its plant must be tunable once measured) and for tests. The control system
    itself is always handed a model."""
    v, d, lc = rig.vertical, rig.disk, rig.load_cell
    return MeasuredParameters(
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


def exact_model(rig: RigConfig) -> RigModel:
    """The facts of `rig` with its plant's exact parameters (`exact_parameters`)."""
    return RigModel.build(rig, exact_parameters(rig))


# --------------------------------------------------------------------------- tunability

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
    if tuning_error(exact_model(_with(rig, section, field, good)), controller) is not None:
        return None
    bad = value
    for _ in range(_BISECTIONS):  # geometric bisection: the ranges span decades
        mid = math.sqrt(good * bad)
        if tuning_error(exact_model(_with(rig, section, field, mid)), controller) is None:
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
    """(location, one-line message) when the rig's plant, taken as exactly measured, cannot
    be tuned with `controller` (the default controller settings when None), else None. The
    vertical loop's tuning depends on the axis's natural frequency Omega0 (stiffness,
    inertia, spindle ratio, suspension) and on the lumped lag T_sigma (torque lag plus
    sampling period): the refusal names the one of these fields the rig file set (or the
    stiffness), and the limit found by bisection with every other value kept:
    "vertical.stiffness_n_per_m: 1e+12 N/m leaves no stable damping_optimum tuning (...);
    it must stay below 5.78e+07 N/m"."""
    controller = controller or ControllerConfig()
    model = exact_model(rig)
    reason = tuning_error(model, controller)
    if reason is None:
        return None
    section, field, unit, side = _cause(rig)
    value = getattr(getattr(rig, section), field)
    limit = _limit(rig, controller, section, field, side)
    what = (f"{value:.4g} {unit} leaves no stable {controller.tuning} tuning of the vertical "
            f"loop ({circumstances(model, reason)})")
    if limit is None:
        advice = f"no {field} in its range is tunable with the rest of this rig"
    else:
        advice = f"with the rest of this rig it must stay {side} {limit:.4g} {unit}"
    return (section, field), f"{what}; {advice}"

"""The simulated plant's truth: what only the simulation knows of the rig it simulates.

The friction pair's Stribeck curve, fade and wear; the disk's surface; the drives' true
inertia, torque lag and friction (what commissioning measures, `controller.model`); the
spindle's and the suspension's stiffness and damping; the carrier's end stops; the load
cell's noise and zero offsets; the thermal model; the integration's sub-steps. Defaults
are the reference rig's (`docs/reference-rig.md`), sourced as `controller.rig_facts`
sources the facts ("paper", "reference", "chosen" with its reason), with ranges and
strict types as there.

The rig file composes these with the hardware facts section by section
(`controller.sim.rig_file`); the control system never imports this module (a test
checks): it meets the truth only through the rig's readings.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from tribo.controller.strict import StrictModel

FADE_FLOOR = 0.2
"""The least fraction of mu(v) fade leaves: a hot pair still rubs (chosen)."""

REFERENCE_NORMAL_FORCE_N = 100.0
"""The normal force at which a dynamic pair's mu is its Stribeck curve: mu scales by
(F_n / 100 N)^(n - 1) (chosen: the paper's typical test load)."""


class SamplingTruth(StrictModel):
    integration_substeps: int = Field(
        8, ge=1, le=64, description="plant integration sub-steps per sampling period (chosen: "
        "halving the sub-step from 8 moves no test figure by more than 2 %)"
    )


class VerticalTruth(StrictModel):
    inertia_kgm2: float = Field(
        2e-4, ge=1e-7, le=1.0, description="J_v at the motor shaft, kg m^2 (reference)")
    torque_lag_s: float = Field(
        0.002, ge=1e-5, le=0.05, description="torque loop lag T_m, s (paper)")
    coulomb_torque_nm: float = Field(
        0.05, ge=0, le=100, description="Coulomb friction M_Cv, N m (reference)")
    viscous_nm_s_per_rad: float = Field(
        1e-5, ge=0, le=10, description="viscous friction, N m s/rad (reference)")
    stiffness_n_per_m: float = Field(
        1e7, ge=1e3, le=1e10, description="spindle-drive stiffness c_sp, N/m (reference)"
    )
    contact_damping_ratio: float = Field(
        0.02, ge=0, lt=1, description="damping ratio of the vertical mode (reference)"
    )
    end_stop_margin_mm: float = Field(
        1.0, ge=0.01, le=100, description="simulation: the carrier's hard end stops lie this "
        "far beyond the soft travel limits (interlocks.travel_min_mm, travel_max_mm), mm "
        "(chosen: 1 mm, a typical stop clearance)"
    )


class SuspensionTruth(StrictModel):
    stiffness_n_per_m: float = Field(
        1e5, ge=1e2, le=1e10, description="three leaf springs c_ls, N/m (reference)")
    damping_ratio: float = Field(
        0.02, ge=0, lt=1, description="damping of the rubbing leaves, as a ratio of the suspended "
        "vertical mode (reference: light, about 0.02)"
    )


class ProfileHarmonic(StrictModel):
    harmonic: int = Field(..., ge=1, le=360, description="order per disk revolution")
    amplitude_um: float = Field(..., ge=0, le=1000, description="surface height amplitude, um")
    phase_rad: float = Field(0.0, ge=-100, le=100, description="phase at disk angle 0, rad")


def _default_profile() -> list[ProfileHarmonic]:
    # reference: harmonics 1, 2, 3 of 20, 4 and 2 um (about 40 um peak to peak);
    # phases chosen so the shape is not symmetric.
    return [
        ProfileHarmonic(harmonic=1, amplitude_um=20.0, phase_rad=0.3),
        ProfileHarmonic(harmonic=2, amplitude_um=4.0, phase_rad=1.1),
        ProfileHarmonic(harmonic=3, amplitude_um=2.0, phase_rad=-0.7),
    ]


class DiskTruth(StrictModel):
    inertia_kgm2: float = Field(
        8e-3, ge=1e-6, le=10, description="J_r at the motor shaft, kg m^2 (reference)")
    torque_lag_s: float = Field(
        0.002, ge=1e-5, le=0.05, description="torque loop lag T_m, s (paper)")
    coulomb_torque_nm: float = Field(
        0.1, ge=0, le=1000, description="drive Coulomb friction, N m (reference)")
    viscous_nm_s_per_rad: float = Field(
        2e-4, ge=0, le=100, description="drive viscous friction, N m s/rad (reference)"
    )
    profile_um: list[ProfileHarmonic] = Field(
        default_factory=_default_profile, max_length=64, description="disk surface height"
    )


class FrictionDynamicsTruth(StrictModel):
    """How the pair's friction follows a change of speed and load (`docs/dynamic-friction.md`).

    "static": mu is the Stribeck curve of the present speed, and a disk at rest sticks
    (Coulomb); the other fields are not used. "lugre": the normalised LuGre model, a bristle
    deflection z (m) with dz/dt = v - sigma0 |v| z / g(v), g the Stribeck curve without its
    viscous part, and mu = sigma0 z + sigma1 dz/dt + mu_v v; its steady state is the
    Stribeck curve, so a "lugre" pair at constant speed rubs as the "static" one does. The
    friction force is mu F (F / 100 N)^(n - 1), with F the normal force through a
    first-order lag (the pair's memory of its load).
    """

    model: Literal["static", "lugre"] = Field(
        "static", description="the friction model (chosen: \"static\" until a rig's pair has "
        "been identified dynamically: it is the model the paper's steady-state findings and "
        "every recorded trace were made with)")
    sigma0_per_m: float = Field(
        5e4, ge=1e3, le=1e7, description="bristle stiffness sigma0 per unit normal force, "
        "1/m; the contact's tangential stiffness is sigma0 F_n (chosen: breakaway after "
        "mu_s / sigma0 = 9 um at the reference pair's mu_s, within the 1 to 50 um of "
        "presliding that dry metallic and organic contacts show)")
    sigma1_s_per_m: float = Field(
        100.0, ge=0, le=1e5, description="bristle damping sigma1 per unit normal force, "
        "s/m (chosen: sigma1 / sigma0 = 2 ms, which damps the presliding mode of the "
        "reference disk at 100 N near critically, zeta 0.8, as LuGre's authors choose it)")
    normal_force_exponent: float = Field(
        1.0, ge=0.5, le=1.5, description="n: the friction force grows as F_n^n, mu as "
        "(F_n / 100 N)^(n - 1) (chosen: 1, Amontons' law; polymers and organic facings "
        "show 0.8 to 1)")
    normal_force_lag_s: float = Field(
        0.0, ge=0, le=2, description="tau_N: the friction follows a change of the normal "
        "force through a first-order lag of this time constant, s (chosen: 0, no memory of "
        "the load, until a harmonic-force test measures it)")


class FrictionPairTruth(StrictModel):
    """Stribeck curve mu(v) = mu_c + (mu_s - mu_c) exp(-(|v|/v_s)^delta) + mu_v |v|, and
    its dynamics."""

    mu_static: float = Field(0.45, ge=0, le=2, description="near zero sliding speed (reference)")
    mu_coulomb: float = Field(0.35, ge=0, le=2, description="at speed (reference)")
    stribeck_speed_m_s: float = Field(
        0.05, ge=1e-4, le=10, description="v_s, m/s (reference)")
    exponent: float = Field(1.0, ge=0.1, le=10, description="delta (reference)")
    mu_viscous_s_per_m: float = Field(0.0, ge=0, le=10, description="mu_v (chosen: dry pair)")
    fade_per_k: float = Field(
        0.0, ge=0, le=0.05, description="fade: mu(v) is multiplied by 1 - fade_per_k (T - "
        "T_ambient) with T the specimen's temperature, at least by FADE_FLOOR, 1/K (chosen: "
        "0, a pair without fade; a clutch facing fades by about 0.002/K)")
    specific_wear_rate_mm3_per_n_m: float = Field(
        1e-5, ge=0, le=1e-2, description="the pin's Archard specific wear rate k: worn "
        "volume per normal force and sliding distance, mm^3/(N m) (chosen: 1e-5, the mild "
        "wear of a dry organic facing on steel, 1e-6 to 1e-4; simulation truth)")
    dynamics: FrictionDynamicsTruth = Field(
        default_factory=FrictionDynamicsTruth, description="how mu follows a change of speed "
        "and load: static Stribeck curve or LuGre bristles")


class LoadCellTruth(StrictModel):
    noise_n: float = Field(
        0.3, ge=0, le=100, description="RMS noise of each channel, N (reference)")
    normal_offset_n: float = Field(
        0.6, ge=-100, le=100, description="the normal channel's zero offset, N (simulation "
        "truth: what a tare measures; reference: a small zero drift, 0.03 % of the range)")
    tangential_offset_n: float = Field(
        -0.4, ge=-100, le=100, description="the tangential channel's zero offset, N "
        "(simulation truth; reference: 0.07 % of the range)")


class ThermalConfig(StrictModel):
    """The simulated rig's lumped thermal model (simulation truth; `docs/thermal-and-wear.md`).

    The friction power mu F_n v heats the contact; `partition_specimen` of it flows into the
    specimen, the rest into the disk; each is one lumped heat capacity that loses heat to
    the surroundings through one resistance (time constant tau = R C). The load cell sits
    behind the specimen holder: its temperature follows `load_cell_coupling` of the
    specimen's rise with its own time constant. Thermocouples read each with a first-order
    lag and noise. No source gives these for the reference rig: every value is chosen for a
    steel pin in a holder, a steel disk and a piezoelectric cell, reason given.
    """

    ambient_temp_c: float = Field(
        23.0, ge=-50, le=150, description="the room and every body at the start, degC "
        "(chosen: a laboratory's standard 23 degC)")
    partition_specimen: float = Field(
        0.5, ge=0, le=1, description="share of the friction power into the specimen "
        "(chosen: equal shares, between Blok's partition for a slow and a fast disk)")
    specimen_heat_capacity_j_per_k: float = Field(
        100.0, ge=0.1, le=1e6, description="specimen and holder, J/K (chosen: 0.2 kg of "
        "steel, 460 J/(kg K))")
    specimen_time_constant_s: float = Field(
        120.0, ge=0.1, le=1e6, description="specimen cooling time constant R C, s (chosen: "
        "2 min for a small holder in still air)")
    disk_heat_capacity_j_per_k: float = Field(
        1500.0, ge=0.1, le=1e7, description="the disk, J/K (chosen: 3.3 kg of steel)")
    disk_time_constant_s: float = Field(
        900.0, ge=0.1, le=1e7, description="disk cooling time constant R C, s (chosen: "
        "15 min for a turning disk on its spindle)")
    load_cell_coupling: float = Field(
        0.2, ge=0, le=1, description="share of the specimen's temperature rise the load cell "
        "reaches in the steady state (chosen: the holder between them is a heat break)")
    load_cell_time_constant_s: float = Field(
        600.0, ge=0.1, le=1e7, description="the load cell's thermal time constant, s "
        "(chosen: a steel-housed cell, 10 min)")
    normal_drift_n_per_k: float = Field(
        0.04, ge=-100, le=100, description="the normal channel's zero drift per kelvin of "
        "the load cell above ambient, N/K (chosen: 0.002 % of the 2000 N range per K, a "
        "piezoelectric cell with its charge amplifier)")
    thermocouple_lag_s: float = Field(
        1.0, ge=0, le=100, description="each thermocouple's first-order lag, s (chosen: a "
        "1.5 mm sheathed type K in a drilled hole)")
    thermocouple_noise_c: float = Field(
        0.05, ge=0, le=10, description="RMS noise of each thermocouple reading, degC "
        "(chosen: a type K amplifier's flicker)")

"""The robustness analysis's answers (`GET /api/rig/robustness` and its `/check`), typed:
the layouts `controller.robustness` and `controller.sim.robustness_check` document, so the
OpenAPI document states every field and the route cannot drift from the module silently."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Method = Literal["damping_optimum", "symmetrical_optimum"]
Series = list[float | None]


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PoleOut(_Out):
    re_rad_s: float
    im_rad_s: float


class BranchOut(_Out):
    """One branch of a locus, point by point (null where there is no tuning)."""

    re_rad_s: Series
    im_rad_s: Series


class LocusPointOut(_Out):
    """The poles of (16) on one axis and what they say."""

    omega0_rad_s: float | None
    feasible: bool
    stable: bool
    poles: list[PoleOut]
    pair_damping_ratio: float | None = Field(description="least damped complex pair, -Re/|p|")
    pair_natural_frequency_rad_s: float | None
    dominant_real_pole_rad_s: float | None = Field(description="the slowest real pole")
    max_real_part_rad_s: float | None = Field(description="< 0 when stable")


class LocusOut(_Out):
    feasible: list[bool] = Field(description="the tuning exists (the DO's brackets positive)")
    stable: list[bool]
    branches: list[BranchOut]
    pair_damping_ratio: Series
    pair_natural_frequency_rad_s: Series
    dominant_real_pole_rad_s: Series
    max_real_part_rad_s: Series


class OwnAxisLocusOut(LocusOut):
    """Fig. 6: each axis tuned for itself."""

    stability_limit_omega0_rad_s: float | None
    stability_limit_stiffness_n_per_m: float | None
    feasibility_limit_omega0_rad_s: float | None
    at_model: LocusPointOut


class ModelTuningLocusOut(LocusOut):
    at_model: LocusPointOut


class Fig6Out(_Out):
    omega0_rad_s: list[float]
    stiffness_n_per_m: list[float]
    damping_optimum: OwnAxisLocusOut
    symmetrical_optimum: OwnAxisLocusOut
    crossover_omega0_rad_s: float | None = Field(
        description="from this Omega0 the SO's pair is the better damped")


class MistunedOut(_Out):
    """The paper's framing of Fig. 7: the true axis is the model's, the tuning's Omega0
    varies."""

    actual_omega0_rad_s: float
    tuned_over_actual: list[float]
    tuned_omega0_rad_s: list[float]
    locus: LocusOut
    stability_lost_below_tuned_over_actual: float | None
    stability_lost_above_tuned_over_actual: float | None


class Fig7Out(_Out):
    """The model's tuning on true axes of `omega0_factor` x the model's Omega0."""

    tuning: Method
    tuned_omega0_rad_s: float
    refusal: str | None
    omega0_factor: list[float]
    stiffness_factor: list[float]
    true_omega0_rad_s: list[float]
    true_stiffness_n_per_m: list[float]
    locus: ModelTuningLocusOut
    stability_lost_above_omega0_factor: float | None
    stability_lost_below_omega0_factor: float | None
    stable_stiffness_factor_range: tuple[float | None, float | None] | None = Field(
        description="true c over the model's; null: unstable on the model's own axis")
    mistuned: MistunedOut
    unstable_when_tuned: Literal["below_true", "above_true", "both"] | None


class LimitsOut(_Out):
    tuning: Method
    omega0_rad_s: float
    stiffness_n_per_m: float
    stability_limit_omega0_rad_s: float | None
    stability_limit_stiffness_n_per_m: float | None
    feasibility_limit_omega0_rad_s: float | None
    feasibility_limit_stiffness_n_per_m: float | None
    margin_pct: float | None = Field(description="below the stability limit, % of it")
    refusal: str | None
    warnings: list[str]


class AnalysedModelOut(_Out):
    source: Literal["nominal", "identified"]
    suspension_fitted: bool
    omega0_rad_s: float
    stiffness_n_per_m: float
    inertia_kgm2: float
    spindle_ratio_rad_per_m: float
    t_sigma_s: float


class ControllerSettingsOut(_Out):
    tuning: Method
    d2_omega: float
    d3_omega: float
    d2_force: float


class RobustnessOut(_Out):
    """Figs. 6-7 of the full-order force loop (16) from a rig model (docs/robustness.md)."""

    model_version_id: int | None = Field(description="the rig-model version (null: nominal)")
    model: AnalysedModelOut
    controller: ControllerSettingsOut
    limits: LimitsOut
    fig6: Fig6Out
    fig7: Fig7Out
    warnings: list[str]


class PredictedStepOut(_Out):
    stable: bool
    pair_damping_ratio: float | None
    pair_natural_frequency_rad_s: float | None
    dominant_real_pole_rad_s: float | None
    max_real_part_rad_s: float | None
    overshoot_pct: float | None
    rise_time_90_s: float | None
    settling_time_s: float | None
    speed_rebound_pct: float | None


class SimulatedStepOut(_Out):
    status: str
    reason: str | None
    settled: bool
    peak_force_n: float
    overshoot_pct: float | None
    rise_time_90_s: float | None
    settling_time_s: float | None
    speed_rebound_pct: float | None


class CheckCaseOut(_Out):
    stiffness_factor: float
    plant_stiffness_n_per_m: float
    plant_omega0_rad_s: float
    tuned_over_true_omega0: float
    predicted: PredictedStepOut
    simulated: SimulatedStepOut
    agrees: bool


class CheckStepOut(_Out):
    from_n: float
    to_n: float
    hold_s: float
    duration_s: float


class RobustnessCheckOut(_Out):
    """A force step simulated on plants of c x 0.5 and x 2 of the model's, against (16)."""

    model_version_id: int | None
    tuning: Method
    plant: Literal["rig", "ideal"] = Field(
        description="the rig file's truth, or without the friction and damping (16) omits")
    refusal: str | None
    model_omega0_rad_s: float
    model_stiffness_n_per_m: float
    step: CheckStepOut
    cases: list[CheckCaseOut]
    less_damped_rings_more: bool | None
    consistent: bool

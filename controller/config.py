"""The control system's settings: the recipe's `controller` section, with their sourced
defaults and ranges.

"paper" marks a value the paper states, "chosen" a value this project picked where it says
nothing (reason given). The rig's own numbers are elsewhere: its hardware facts in
`controller.rig_facts`, what commissioning measures in `controller.model`, the simulated
plant's truth in `controller.sim.truth`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from tribo.controller.strict import StrictModel

TuningMethod = Literal["damping_optimum", "symmetrical_optimum"]


class ControllerConfig(StrictModel):
    """The control system's settings; the recipe's `controller` section."""

    tuning: TuningMethod = Field("damping_optimum", description="vertical speed PI tuning")
    feedforward: bool = Field(False, description="disk-unevenness feedforward (needs a profile)")
    friction_compensation: bool = Field(True, description="relay Coulomb-friction compensator")
    d2_omega: float = Field(0.5, ge=0.05, le=0.95, description="speed loop ratio D_2w (paper)")
    d3_omega: float = Field(0.5, ge=0.05, le=0.95, description="speed loop ratio D_3w (paper)")
    d2_force: float = Field(0.25, ge=0.05, le=0.95, description="force loop ratio D_2F (paper)")
    friction_lag_s: float = Field(
        0.02, ge=1e-3, le=1, description="compensator lag T_f, s (paper)")
    coulomb_estimate_nm: float | None = Field(
        None, ge=0, le=10, description="compensator magnitude; default: the rig's identified "
        "Coulomb torque"
    )
    learning: bool = Field(
        False, description="learning feedforward of a harmonic_force step's sinusoid: the "
        "reference's amplitude and phase corrected window by window until the measured force "
        "follows the one asked (beyond the paper; controller/harmonic_learning.py)")
    learning_gain: float = Field(
        0.5, ge=0.05, le=1, description="the learning's step per window, the share of the "
        "error removed on a linear loop (chosen: half, convergent while the loop's gain "
        "changes by less than a factor 4 between windows)")
    disk_prefilter: bool = Field(
        True, description="first-order 4 T_sigma prefilter on the disk speed reference (chosen: "
        "the standard way to tame the symmetrical optimum's step overshoot)"
    )
    contact_threshold_n: float = Field(
        15.0, ge=0.1, le=500, description="touchdown detection threshold (chosen: 50 times the "
        "load-cell noise)"
    )
    settle_band_n: float = Field(
        5.0, ge=0.1, le=500, description="force is settled when within this band of the reference "
        "(chosen)"
    )
    settle_time_s: float = Field(
        0.1, ge=0, le=10, description="how long the force must stay in the band to count as "
        "settled (chosen: the paper's short delay for robust detection)"
    )
    analysis_settle_s: float = Field(
        1.0, ge=0, le=600, description="constant-speed figures skip this start-up part of a step "
        "(chosen: the disk spin-up)"
    )

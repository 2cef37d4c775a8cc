"""The force loop's step in time (controller/force_step_response.py): what (16) predicts on
the reference axis, and the step's figures of responses whose figures are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.config import ControllerConfig
from tribo.controller.force_step_response import force_step_figures, predicted_force_step
from tribo.controller.sim.rig_file import RigConfig, exact_model
from tribo.controller.tuning import tune

# reference rig (docs/reference-rig.md)
J_V = 2e-4  # kg m^2
I_V = 2 * math.pi * 1e3  # rad/m
C_SP = 1e7  # N/m
W0_REF = math.sqrt(C_SP / (I_V**2 * J_V))  # 35.59 rad/s
DO = ControllerConfig(tuning="damping_optimum")
REFERENCE = exact_model(RigConfig())


def test_predicted_step_of_eq16() -> None:
    """The step of (16) ends at the reference (the force loop has an integrator) and rises
    in about 0.15 s on the reference axis (the paper's critically damped design)."""
    t = tune(REFERENCE, DO)
    ts, y, rate = predicted_force_step(t, J_V, I_V, W0_REF, 0.002, 1.0)
    assert len(ts) == 501 and ts[-1] == pytest.approx(1.0)
    assert y[0] == 0.0 and y[-1] == pytest.approx(1.0, abs=1e-4)
    assert np.trapezoid(rate, ts) == pytest.approx(y[-1], abs=5e-3)  # the rate is dy/dt
    fig = force_step_figures(ts, 100 + 100 * y, 100 * rate, 100.0, 200.0)
    assert fig["rise_time_90_s"] == pytest.approx(0.152, abs=0.003)
    assert fig["overshoot_pct"] < 0.01
    # on a true axis beyond Fig. 7's limit the step diverges: never settles
    ts, y, rate = predicted_force_step(t, J_V, I_V, 3.0 * W0_REF, 0.002, 1.0)
    fig = force_step_figures(ts, 100 + 100 * y, 100 * rate, 100.0, 200.0)
    assert fig["settling_time_s"] is None and fig["overshoot_pct"] > 100
    with pytest.raises(ValueError):
        predicted_force_step(t, J_V, I_V, W0_REF, 0.002, 0.0)


def test_force_step_figures_of_known_responses() -> None:
    ts = np.arange(0, 2.0, 1e-4)
    tau = 0.05
    first = 1 - np.exp(-ts / tau)
    fig = force_step_figures(ts, 10 + 10 * first, 10 * np.exp(-ts / tau) / tau, 10.0, 20.0)
    assert fig["overshoot_pct"] == 0.0
    assert fig["rise_time_90_s"] == pytest.approx(tau * math.log(10), abs=2e-4)
    assert fig["settling_time_s"] == pytest.approx(tau * math.log(50), abs=2e-4)
    assert fig["speed_rebound_pct"] == 0.0
    zeta, wn = 0.2, 50.0
    wd = wn * math.sqrt(1 - zeta**2)
    env = np.exp(-zeta * wn * ts)
    y = 1 - env * (np.cos(wd * ts) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * ts))
    dy = wn / math.sqrt(1 - zeta**2) * env * np.sin(wd * ts)
    fig = force_step_figures(ts, 100 - 50 * y, -50 * dy, 100.0, 50.0)  # a step down
    assert fig["overshoot_pct"] == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-3)
    assert fig["speed_rebound_pct"] > 20.0
    diverged = force_step_figures(ts, np.full(len(ts), np.inf), np.zeros(len(ts)), 0.0, 1.0)
    assert diverged == {"overshoot_pct": None, "rise_time_90_s": None, "settling_time_s": None,
                        "speed_rebound_pct": None}

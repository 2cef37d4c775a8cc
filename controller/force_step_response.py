"""The force loop's unit step in time: what the full-order loop (16) predicts, sampled
every period, and the step's figures, read the same way from a prediction and from a
simulated run (`controller.sim.robustness_check` holds one against the other).

scipy.linalg is imported where a step is predicted, not with the module, as
`controller.stribeck` does with scipy.signal and scipy.optimize: the console imports this
module, and scipy takes longer to import than most checks take to run.
"""

from __future__ import annotations

import math

import numpy as np

from tribo.controller.force_loop import characteristic_polynomials, json_number
from tribo.controller.tuning import Tuning, speed_loop_polynomials

__all__ = ["force_step_figures", "predicted_force_step"]


def predicted_force_step(tuning: Tuning, inertia_kgm2: float, spindle_ratio_rad_per_m: float,
                         omega0_true_rad_s: float, period_s: float, duration_s: float
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit force step of (16) the loci predict, sampled every period: (t_s, the force's
    progress 0 -> 1, its rate in 1/s). What the simulated step is held against (the same
    figures are read from both); exact for the linear loop (its state space's matrix
    exponential). Raises ValueError for a duration of more than 10^6 periods."""
    from scipy.linalg import expm  # lazy: scipy's import outlasts most checks (docstring)

    if not (period_s > 0.0 and 0.0 < duration_s <= 1e6 * period_s):
        raise ValueError("the step needs a positive period and 1 to 10^6 periods")
    w = np.array([float(omega0_true_rad_s)])
    char = characteristic_polynomials([tuning], inertia_kgm2, spindle_ratio_rad_per_m, w)[0]
    num, _ = speed_loop_polynomials(tuning.k_rv, tuning.t_rv_s, inertia_kgm2,
                                    float(omega0_true_rad_s), tuning.t_sigma_s)
    k_force = tuning.k_rf * spindle_ratio_rad_per_m * inertia_kgm2 * w[0] ** 2
    return _step_of(k_force * num, char, period_s, duration_s, expm)


def _step_of(num: np.ndarray, den: np.ndarray, period_s: float, duration_s: float, expm
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step response of num/den (strictly proper), exact at the samples."""
    a_n = den / den[0]
    b = np.zeros(len(a_n) - 1)
    b[len(b) - len(num):] = num / den[0]
    n = len(b)
    a = np.zeros((n, n))  # controllable canonical form, x = (x^(n-1), ..., x)
    a[0, :] = -a_n[1:]
    a[1:, :-1] = np.eye(n - 1)
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a * period_s
    m[0, n] = period_s
    e = expm(m)
    phi, gamma = e[:n, :n], e[:n, n]
    steps = int(round(duration_s / period_s)) + 1
    xs = np.empty((steps, n))
    x = np.zeros(n)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging loop may overflow
        for k in range(steps):
            xs[k] = x
            x = phi @ x + gamma
        u = np.zeros(n)
        u[0] = 1.0
        return np.arange(steps) * period_s, xs @ b, (xs @ a.T + u) @ b


def force_step_figures(t_s: np.ndarray, force_n: np.ndarray, rate_n_per_s: np.ndarray,
                       force_from_n: float, force_to_n: float, band: float = 0.02
                       ) -> dict[str, float | None]:
    """The figures of a force step, read the same way from the simulation and from (16):

    overshoot_pct (percent of the step here, where the force step reports overshoot_n) and
    rise_time_90_s as the force step's own figures; settling_time_s,
    after which the force stays within `band` of the step of the target (null: not within
    the record); speed_rebound_pct, the oscillation measure: how far the force's rate (the
    vertical motor's speed, dF/dt = c/i_v w_v) climbs again after its first peak has
    fallen, % of that peak: 0 for a force that rises without a wobble, large for a poorly
    damped pair's ringing. Null for what the record does not show (or a diverged one).
    """
    span = force_to_n - force_from_n
    if span == 0.0 or len(t_s) == 0:
        raise ValueError("a force step needs a record and a nonzero step")
    with np.errstate(over="ignore", invalid="ignore"):
        progress = (np.asarray(force_n, dtype=float) - force_from_n) / span
        r = np.asarray(rate_n_per_s, dtype=float) * math.copysign(1.0, span)
    if not (np.all(np.isfinite(progress)) and np.all(np.isfinite(r))):
        return {"overshoot_pct": None, "rise_time_90_s": None, "settling_time_s": None,
                "speed_rebound_pct": None}
    reached = np.nonzero(progress >= 0.9)[0]
    outside = np.nonzero(np.abs(progress - 1.0) > band)[0]
    settled = None
    if outside.size == 0:
        settled = 0.0
    elif outside[-1] + 1 < len(t_s):
        settled = float(t_s[outside[-1] + 1])
    k = int(np.argmax(r))
    peak = float(r[k])
    low = np.minimum.accumulate(r[k:])
    rebound = float((r[k:] - low).max()) / peak * 100.0 if peak > 0.0 else None
    return {
        "overshoot_pct": json_number(max(0.0, float(progress.max()) - 1.0) * 100.0),
        "rise_time_90_s": float(t_s[reached[0]]) if reached.size else None,
        "settling_time_s": settled,
        "speed_rebound_pct": json_number(rebound),
    }

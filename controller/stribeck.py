"""Stribeck friction model and the paper's friction-coefficient recording (Sec. 4.3).

The model mu(v) = mu_c + (mu_s - mu_c) exp(-(|v|/v_s)^delta) + mu_v |v| is what the
simulated rig uses for the pin/disk contact (its rig file's friction pair), and what a recorded
Stribeck curve is fitted with, so that a measurement can be compared with, or loaded
back into, a rig file.

Processing follows the paper: mu = F_t / F_v and a forward-backward (zero-phase)
4th-order Butterworth low-pass at 3 Hz. The paper then averages over the periods of the
harmonic speed profile; that keeps the accelerating and the decelerating half of each
period apart, as two points at each speed, and a pair whose friction lags the speed shows
two branches the model cannot describe. Here the samples are averaged in bins of sliding
speed, each branch on its own (accelerating: the filtered speed's magnitude rising): the
curve's point at a speed is the mean of its two branches, which cancels a lag to first
order, and their difference is the pair's hysteresis, reported beside it
(`docs/equations.md`).

scipy.signal and scipy.optimize are imported where a curve is processed or fitted, not with
the module: the plant imports this module for `mu_scalar`, and the two take longer to
import than a whole 70 s run takes to simulate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, overload

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# Fit bounds: mu_s, mu_c >= 0; v_s > 1e-4 m/s; delta in [0.2, 5]; mu_v >= 0.
_LOWER = np.array([0.0, 0.0, 1e-4, 0.2, 0.0])
_UPPER = np.array([np.inf, np.inf, np.inf, 5.0, np.inf])
_N_PARAMS = 5

PAPER_CUTOFF_HZ = 3.0
"""The paper's low-pass on mu before the averaging: 4th-order Butterworth at 3 Hz, run
forward and backward (zero phase); for its 0.2 Hz profile that passes fifteen harmonics."""
CUTOFF_HARMONICS = 15.0
"""The low-pass passes at least this many harmonics of the speed profile: mu(v(t)) is not a
sine, and where the sweep crosses the Stribeck speeds it changes within a small part of a
period, which a 3 Hz filter smooths at a faster profile (at 1 Hz on the reference pair the
curve's worst bin is 0.023 off the pair's with 3 Hz, 0.005 with 15 Hz; the fit's v_s 0.22
and 0.059 m/s against 0.05). Chosen: the paper's ratio, so its 0.2 Hz profile keeps its
3 Hz."""


def stribeck_cutoff_hz(frequency_hz: float, sample_period_s: float) -> float:
    """The low-pass for a recording at the profile `frequency_hz`: the paper's 3 Hz or
    CUTOFF_HARMONICS harmonics of the profile, whichever is higher, below 0.8 of Nyquist."""
    return min(max(PAPER_CUTOFF_HZ, CUTOFF_HARMONICS * frequency_hz), 0.4 / sample_period_s)


MIN_SPEED_SPAN_M_S = 1e-3
"""A Stribeck curve spans at least this sliding speed, m/s; one that spans less is a curve
of one speed, which no fit can describe (chosen: 0.1 rpm at the reference rig's 0.1 m track
radius, a twentieth of the slowest speed of the example's sweep; the reference pair's
Stribeck speed is 50 times more)."""


@njit(cache=True)
def mu_scalar(
    speed_m_s: float,
    mu_static: float,
    mu_coulomb: float,
    stribeck_speed_m_s: float,
    exponent: float,
    mu_viscous_s_per_m: float,
) -> float:
    """mu(v) for one speed, compiled: the plant kernel calls it every period."""
    v = abs(speed_m_s)
    return (
        mu_coulomb
        + (mu_static - mu_coulomb) * math.exp(-((v / stribeck_speed_m_s) ** exponent))
        + mu_viscous_s_per_m * v
    )


@overload
def stribeck_mu(
    speed_m_s: float,
    mu_static: float,
    mu_coulomb: float,
    stribeck_speed_m_s: float,
    exponent: float,
    mu_viscous_s_per_m: float,
) -> float: ...


@overload
def stribeck_mu(
    speed_m_s: ArrayLike,
    mu_static: float,
    mu_coulomb: float,
    stribeck_speed_m_s: float,
    exponent: float,
    mu_viscous_s_per_m: float,
) -> float | FloatArray: ...


def stribeck_mu(
    speed_m_s: ArrayLike,
    mu_static: float,
    mu_coulomb: float,
    stribeck_speed_m_s: float,
    exponent: float,
    mu_viscous_s_per_m: float,
) -> float | FloatArray:
    """Friction coefficient at sliding speed v; symmetric in v (the sign is the caller's).

    A Python (or numpy) float takes the compiled scalar path (`mu_scalar`, which the plant
    kernel calls every period) and returns a float. Anything else is
    evaluated element-wise with numpy; a 0-d array also comes back as a float.
    """
    if isinstance(speed_m_s, float | int):
        return float(mu_scalar(float(speed_m_s), mu_static, mu_coulomb, stribeck_speed_m_s,
                               exponent, mu_viscous_s_per_m))
    v_arr = np.abs(np.asarray(speed_m_s, dtype=float))
    mu = (
        mu_coulomb
        + (mu_static - mu_coulomb) * np.exp(-((v_arr / stribeck_speed_m_s) ** exponent))
        + mu_viscous_s_per_m * v_arr
    )
    if mu.ndim == 0:
        return float(mu)
    return mu


class StribeckParameters(Protocol):
    """The model's five parameters, by their names: a rig file's friction pair has them
    (the simulation's truth, which this module does not import), and so has a fit."""

    mu_static: float
    mu_coulomb: float
    stribeck_speed_m_s: float
    exponent: float
    mu_viscous_s_per_m: float


def mu_for(pair: StribeckParameters, speed_m_s: ArrayLike) -> float | FloatArray:
    """`stribeck_mu` with the parameters of a friction pair (or of a fit)."""
    return stribeck_mu(
        speed_m_s,
        pair.mu_static,
        pair.mu_coulomb,
        pair.stribeck_speed_m_s,
        pair.exponent,
        pair.mu_viscous_s_per_m,
    )


@dataclass(frozen=True)
class StribeckFit:
    """Fitted model parameters; rms_residual is against the averaged points, so it says
    how well the model shape describes the measured curve."""

    mu_static: float
    mu_coulomb: float
    stribeck_speed_m_s: float
    exponent: float
    mu_viscous_s_per_m: float
    rms_residual: float

    def as_dict(self) -> dict[str, float]:
        return {
            "mu_static": self.mu_static,
            "mu_coulomb": self.mu_coulomb,
            "stribeck_speed_m_s": self.stribeck_speed_m_s,
            "exponent": self.exponent,
            "mu_viscous_s_per_m": self.mu_viscous_s_per_m,
            "rms_residual": self.rms_residual,
        }

    def predict(self, speed_m_s: ArrayLike) -> float | FloatArray:
        """The fitted mu(v), e.g. to compare with the points or with a rig's pair."""
        return stribeck_mu(
            speed_m_s,
            self.mu_static,
            self.mu_coulomb,
            self.stribeck_speed_m_s,
            self.exponent,
            self.mu_viscous_s_per_m,
        )


@dataclass(frozen=True, eq=False)
class StribeckCurve:
    """Speed-binned points sorted by speed, with the model fitted to them: at each point the
    mean of the accelerating and the decelerating branch (`friction_coefficient`), and each
    branch's own mean (NaN where a curve was made without branches).

    eq=False: a field-wise == on arrays is ambiguous; the arrays are made read-only so
    the instance is frozen in substance too.
    """

    sliding_speed_m_s: FloatArray
    friction_coefficient: FloatArray
    fit: StribeckFit
    accelerating_mu: FloatArray | None = None
    decelerating_mu: FloatArray | None = None

    def __post_init__(self) -> None:
        size = np.shape(self.sliding_speed_m_s)
        for name in ("sliding_speed_m_s", "friction_coefficient", "accelerating_mu",
                     "decelerating_mu"):
            value = getattr(self, name)
            arr = np.full(size, np.nan) if value is None else np.array(value, dtype=float)
            if arr.shape != size:
                raise ValueError(f"{name} has shape {arr.shape}, the speeds {size}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def hysteresis_mu(self) -> FloatArray:
        """Accelerating minus decelerating mu at each point: the pair's frictional lag."""
        assert self.accelerating_mu is not None and self.decelerating_mu is not None
        return self.accelerating_mu - self.decelerating_mu

    def hysteresis_figures(self) -> dict[str, float]:
        """The hysteresis in two figures: its mean magnitude over the points, and its
        largest with the speed it is at (NaN for a curve made without branches)."""
        h = np.abs(self.hysteresis_mu)
        if not np.isfinite(h).any():
            return {"hysteresis_mu_mean": math.nan, "hysteresis_mu_max": math.nan,
                    "hysteresis_max_at_m_s": math.nan}
        at = int(np.nanargmax(h))
        return {"hysteresis_mu_mean": float(np.nanmean(h)), "hysteresis_mu_max": float(h[at]),
                "hysteresis_max_at_m_s": float(self.sliding_speed_m_s[at])}

    def as_dict(self) -> dict[str, Any]:
        assert self.accelerating_mu is not None and self.decelerating_mu is not None
        return {
            "sliding_speed_m_s": self.sliding_speed_m_s.tolist(),
            "friction_coefficient": self.friction_coefficient.tolist(),
            "accelerating_mu": self.accelerating_mu.tolist(),
            "decelerating_mu": self.decelerating_mu.tolist(),
            "fit": self.fit.as_dict(),
        }


def _as_1d(name: str, values: ArrayLike) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinity")
    return arr


def _fill_gaps(values: FloatArray, valid: NDArray[np.bool_]) -> FloatArray:
    """Linear interpolation over excluded samples, so the filter sees no spikes there."""
    if valid.all():
        return values
    idx = np.arange(values.size)
    return np.interp(idx, idx[valid], values[valid])


def _initial_guesses(speed: FloatArray, mu: FloatArray) -> list[FloatArray]:
    """Starting points from the curve itself (speed sorted ascending).

    mu_s from mu at the lowest speed, mu_v from the slope over the top third of the
    speed range (clipped at 0), mu_c from mu at the highest speed minus the viscous
    part, v_s where the excess over mu_c + mu_v v has fallen to 1/e of its value at the
    lowest speed. A few (v_s, delta) variations guard against a poor local minimum.
    """
    v_lo, v_hi = float(speed[0]), float(speed[-1])
    top = speed >= v_lo + 2.0 / 3.0 * (v_hi - v_lo)
    mu_v0 = 0.0
    if np.count_nonzero(top) >= 2 and np.ptp(speed[top]) > 0:
        mu_v0 = max(float(np.polyfit(speed[top], mu[top], 1)[0]), 0.0)
    mu_c0 = max(float(mu[-1]) - mu_v0 * v_hi, 0.0)
    mu_s0 = max(float(mu[0]), 0.0)
    excess = mu - mu_c0 - mu_v0 * speed
    v_s0 = float(np.median(speed))
    if excess[0] > 0:
        below = np.nonzero(excess <= excess[0] / math.e)[0]
        if below.size:
            v_s0 = float(speed[below[0]])
    v_s0 = max(v_s0, 1e-3, 2.0 * _LOWER[2])
    guesses = []
    for v_scale in (1.0, 0.5, 2.0):
        for delta0 in (1.0, 2.0):
            guesses.append(np.array([mu_s0, mu_c0, v_s0 * v_scale, delta0, mu_v0]))
    return guesses


def fit_stribeck(speed_m_s: ArrayLike, friction_coefficient: ArrayLike) -> StribeckFit:
    """Least-squares fit of the Stribeck model to (|v|, mu) points, within the bounds
    mu >= 0, v_s > 1e-4 m/s, delta in [0.2, 5], mu_v >= 0."""
    # lazy: scipy.optimize takes a while to load, and only a Stribeck fit needs it
    from scipy.optimize import least_squares

    v = np.abs(_as_1d("speed_m_s", speed_m_s))
    mu = _as_1d("friction_coefficient", friction_coefficient)
    if v.size != mu.size:
        raise ValueError(f"speed has {v.size} points but friction_coefficient has {mu.size}")
    if v.size < _N_PARAMS:
        raise ValueError(f"need at least {_N_PARAMS} points to fit the model, got {v.size}")
    order = np.argsort(v, kind="stable")
    v, mu = v[order], mu[order]

    def residual(p: FloatArray) -> FloatArray:
        return np.asarray(stribeck_mu(v, p[0], p[1], p[2], p[3], p[4])) - mu

    best = None
    for x0 in _initial_guesses(v, mu):
        x0 = np.clip(x0, _LOWER, np.minimum(_UPPER, 1e6))
        res = least_squares(residual, x0, bounds=(_LOWER, _UPPER), x_scale="jac")
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None
    p = best.x
    rms = float(np.sqrt(np.mean(best.fun**2)))
    return StribeckFit(
        mu_static=float(p[0]),
        mu_coulomb=float(p[1]),
        stribeck_speed_m_s=float(p[2]),
        exponent=float(p[3]),
        mu_viscous_s_per_m=float(p[4]),
        rms_residual=rms,
    )


SAMPLES_PER_BIN = 40
"""A recording is binned into at most one speed bin per this many samples (chosen: a
harmonic spends 2 / pi of the mean time in its middle bins, so each branch of those then
holds about 13 samples, over MIN_BRANCH_SAMPLES; the example's five periods at 0.2 Hz keep
all 50 bins)."""

MIN_BRANCH_SAMPLES = 5
"""A speed bin gives a point only when each branch holds at least this many loaded samples
(chosen: 10 ms at 2 ms, a thirtieth of the 3 Hz filter's time scale, so a bin one branch
only grazes, at a turning point of the speed, gives none)."""


def process_stribeck(
    sliding_speed_m_s: ArrayLike,
    normal_force_n: ArrayLike,
    tangential_force_n: ArrayLike,
    sample_period_s: float,
    frequency_hz: float,
    cutoff_hz: float | None = None,
    order: int = 4,
    min_normal_force_n: float = 5.0,
    speed_bins: int = 50,
    min_speed_span_m_s: float = MIN_SPEED_SPAN_M_S,
) -> StribeckCurve:
    """The Stribeck recording: mu = F_t/F_v, zero-phase low-pass (at `cutoff_hz`; None: the
    profile's, `stribeck_cutoff_hz`), both branches by speed.

    The recording must start at the start of the harmonic speed step; only its whole
    periods are averaged, and a trailing partial period is dropped after filtering (it
    still helps the filter's end transient). Samples with F_v below `min_normal_force_n`
    (specimen not loaded) are bridged by interpolation for the filter and left out of the
    average. The filtered |v| splits the samples into the accelerating and the decelerating
    branch and sorts them into `speed_bins` equal bins over the speeds they span; a bin
    where each branch holds `MIN_BRANCH_SAMPLES` gives a point (fewer bins when the
    recording is short: one per SAMPLES_PER_BIN samples) at the mean of the branches'
    speeds, with mu the mean of the branches' mu. mu is used as measured (sign included);
    the speed as |v|. Points that span less than `min_speed_span_m_s` of sliding speed are
    a curve of one speed (a disk that did not turn): refused, never fitted.
    """
    speed = _as_1d("sliding_speed_m_s", sliding_speed_m_s)
    f_v = _as_1d("normal_force_n", normal_force_n)
    f_t = _as_1d("tangential_force_n", tangential_force_n)
    if not (speed.size == f_v.size == f_t.size):
        raise ValueError(
            "inputs differ in length: sliding_speed_m_s "
            f"{speed.size}, normal_force_n {f_v.size}, tangential_force_n {f_t.size}"
        )
    if not (math.isfinite(sample_period_s) and sample_period_s > 0):
        raise ValueError(f"sample_period_s must be positive, got {sample_period_s}")
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise ValueError(f"frequency_hz must be positive, got {frequency_hz}")
    nyquist = 0.5 / sample_period_s
    if cutoff_hz is None:
        cutoff_hz = stribeck_cutoff_hz(frequency_hz, sample_period_s)
    if not (0 < cutoff_hz < nyquist):
        raise ValueError(f"cutoff_hz must lie in (0, {nyquist:g}) Hz, got {cutoff_hz}")
    if order < 1:
        raise ValueError(f"order must be at least 1, got {order}")
    if speed_bins < _N_PARAMS:
        raise ValueError(f"speed_bins must be at least {_N_PARAMS}, got {speed_bins}")

    n = speed.size
    cycles_per_sample = sample_period_s * frequency_hz
    n_periods = math.floor(n * cycles_per_sample + 1e-9)
    if n_periods < 1:
        raise ValueError(
            f"recording holds {n * cycles_per_sample:.3g} periods of the {frequency_hz:g} Hz "
            "speed profile; at least one whole period is needed"
        )

    valid = f_v >= min_normal_force_n
    if not valid.any():
        raise ValueError(f"no sample has a normal force of at least {min_normal_force_n:g} N")

    # lazy: scipy.signal takes a while to load, and only a Stribeck analysis needs it
    from scipy.signal import butter, sosfiltfilt

    sos = butter(order, cutoff_hz, btype="low", output="sos", fs=1.0 / sample_period_s)
    padlen = 3 * (2 * len(sos) + 1)
    if n <= padlen:
        raise ValueError(f"recording too short for the filter: {n} samples, need > {padlen}")
    mu_raw = np.zeros(n)
    mu_raw[valid] = f_t[valid] / f_v[valid]
    mu_filt = sosfiltfilt(sos, _fill_gaps(mu_raw, valid))
    v_filt = sosfiltfilt(sos, np.abs(speed))

    keep = _whole_periods(valid, cycles_per_sample, n_periods)
    if not keep.any():
        raise ValueError(
            f"no sample within the whole periods has a normal force of at least "
            f"{min_normal_force_n:g} N")
    v_kept = v_filt[keep]
    rising = np.gradient(v_filt)[keep] > 0.0
    # as many bins as the samples fill: a harmonic dwells least at its middle speeds, where
    # a bin of a short recording would hold too few of a branch to give a point
    speed_bins = max(_N_PARAMS, min(speed_bins, int(keep.sum()) // SAMPLES_PER_BIN))
    edges = np.linspace(v_kept.min(), v_kept.max(), speed_bins + 1)
    bins = np.clip(np.searchsorted(edges, v_kept, side="right") - 1, 0, speed_bins - 1)
    index = bins + speed_bins * rising  # decelerating bins first, then accelerating
    counts = np.bincount(index, minlength=2 * speed_bins).reshape(2, speed_bins)
    sum_mu = np.bincount(index, weights=mu_filt[keep],
                         minlength=2 * speed_bins).reshape(2, speed_bins)
    sum_v = np.bincount(index, weights=np.abs(speed[keep]),
                        minlength=2 * speed_bins).reshape(2, speed_bins)
    both = np.all(counts >= MIN_BRANCH_SAMPLES, axis=0)
    mu_branch = sum_mu[:, both] / counts[:, both]
    v_branch = sum_v[:, both] / counts[:, both]
    v_avg = v_branch.mean(axis=0)
    mu_avg = mu_branch.mean(axis=0)
    # a spin-up from rest or a held speed's ripple is one branch, or both at one speed
    span = float(np.ptp(v_avg)) if v_avg.size else 0.0
    if not span >= min_speed_span_m_s:
        lowest = f" (from {v_avg.min():.4g} m/s)" if v_avg.size else ""
        raise ValueError(
            f"the points sweep {span:.3g} m/s of sliding speed{lowest}, under "
            f"{min_speed_span_m_s:g} m/s: a curve of one speed, which no fit can describe "
            "(did the disk turn?)"
        )
    if v_avg.size < _N_PARAMS:
        raise ValueError(
            f"only {v_avg.size} speed bins hold loaded samples (F_v >= "
            f"{min_normal_force_n:g} N) of both the accelerating and the decelerating "
            f"branch within whole periods; at least {_N_PARAMS} are needed"
        )
    by_speed = np.argsort(v_avg, kind="stable")
    return StribeckCurve(
        sliding_speed_m_s=v_avg[by_speed],
        friction_coefficient=mu_avg[by_speed],
        fit=fit_stribeck(v_avg, mu_avg),
        accelerating_mu=mu_branch[1][by_speed],
        decelerating_mu=mu_branch[0][by_speed],
    )


def _whole_periods(valid: NDArray[np.bool_], cycles_per_sample: float,
                   n_periods: int) -> NDArray[np.bool_]:
    """The samples averaged: valid, and within the recording's whole periods."""
    return valid & (np.arange(valid.size) * cycles_per_sample < n_periods - 1e-9)


def _phase_bins(valid: NDArray[np.bool_], cycles_per_sample: float, n_periods: int,
                phase_bins: int) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """The samples averaged (`_whole_periods`) and each one's phase bin: sample k has
    phase (k T f) mod 1."""
    keep = _whole_periods(valid, cycles_per_sample, n_periods)
    cycles = np.flatnonzero(keep) * cycles_per_sample
    phase = cycles - np.floor(cycles)
    return keep, np.minimum((phase * phase_bins).astype(np.int64), phase_bins - 1)


def _swept(v_avg: FloatArray, bins: NDArray[np.int64], phase_bins: int) -> float:
    """The speed span the phase-averaged points sweep: twice the amplitude of their
    component in phase with the harmonic asked (sin 2 pi phase), m/s. Not their raw span:
    a spin-up from rest at the step's start or the disk's own ripple spans speeds too, but
    neither sweeps in phase with the harmonic (a spin-up lies where sin is near 0, the
    ripple averages out over the periods)."""
    s = np.sin(2.0 * math.pi * (bins + 0.5) / phase_bins)
    c = np.cos(2.0 * math.pi * (bins + 0.5) / phase_bins)
    # least squares v = m + a sin + b cos on the bins there are: a is the in-phase part
    design = np.column_stack((np.ones_like(s), s, c))
    coef = np.linalg.lstsq(design, v_avg, rcond=None)[0]
    return float(2.0 * max(coef[1], 0.0))


def swept_span_m_s(
    sliding_speed_m_s: ArrayLike,
    normal_force_n: ArrayLike,
    sample_period_s: float,
    frequency_hz: float,
    min_normal_force_n: float = 5.0,
    phase_bins: int = 200,
) -> float:
    """The sliding speed span a harmonic recording swept (`_swept`), on its phase-averaged
    points (loaded samples of whole periods; 0 without one whole
    period or a loaded sample). No filter and no scipy: cheap enough for a step's end."""
    speed = _as_1d("sliding_speed_m_s", sliding_speed_m_s)
    f_v = _as_1d("normal_force_n", normal_force_n)
    cycles_per_sample = sample_period_s * frequency_hz
    n_periods = math.floor(speed.size * cycles_per_sample + 1e-9)
    keep, bins = _phase_bins(f_v >= min_normal_force_n, cycles_per_sample, n_periods,
                             phase_bins)
    if not keep.any():
        return 0.0
    counts = np.bincount(bins, minlength=phase_bins)
    sum_v = np.bincount(bins, weights=np.abs(speed[keep]), minlength=phase_bins)
    filled = counts > 0
    if np.count_nonzero(filled) < 3:
        return 0.0
    return _swept(sum_v[filled] / counts[filled], np.flatnonzero(filled), phase_bins)


def warm_up() -> None:
    """Analyse a small synthetic recording once: scipy's filter and least-squares code is
    imported and run before a real-time loop needs it (the first analysis otherwise costs
    about half a second inside one control period)."""
    t = np.arange(1000) * 0.002
    speed = 0.2 + 0.19 * np.sin(2 * math.pi * t)
    normal = np.full(t.size, 100.0)
    process_stribeck(speed, normal, normal * (0.35 + 0.1 * np.exp(-speed / 0.05)), 0.002, 1.0)

"""Commissioning's estimation math (paper Sec. 4.1; `docs/equations.md`, "Identification").

Pure functions of recorded samples, numpy only, SI units:

- `identify_drive`: the drive starting and stopping experiment. Each speed curve is fitted
  by a 4th-order polynomial over the speed range [w_l, w_u] (noise-free derivatives); at
  equal speeds (17) M_m - M_f(w) = J dw_I/dt and (18) -M_f(w) = J dw_II/dt give
  J = M_m / (dw_I/dt - dw_II/dt) and M_f(w) = -J dw_II/dt, fitted by M_f = M_c + b w. The
  torque lag T_m comes from the initial speed delay after the torque step (the early speed
  ramp extrapolated back to zero speed), less the speed measurement's delay T/2 and the
  time the drive stays stuck while the lagging torque is still below the Coulomb torque.
- `fit_loading_curve`: the vertical axis's stiffness, the slope of force against carrier
  travel (measured at the motor encoder), over the upper part of a slow loading curve.
- `measured_from_steps`: a commissioning run's step records into `MeasuredParameters`.

The steps that record the samples are in `controller.steps` (`identify_drive`,
`loading_curve`, `contact`: the tare).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.polynomial import Polynomial

from tribo.controller.model import (
    DriveParameters,
    LoadCellParameters,
    MeasuredParameters,
    SuspensionState,
    VerticalParameters,
)
from tribo.controller.units import MM_PER_M

__all__ = [
    "COMMISSIONING_STEP_TYPES",
    "CurveFit",
    "DriveIdentification",
    "IDENTIFICATION_STEP_TYPES",
    "LoadingCurveFit",
    "PLOT_POINTS",
    "SpeedCurve",
    "downsample",
    "fit_loading_curve",
    "fit_speed_curve",
    "identify_drive",
    "initial_delay",
    "measured_from_steps",
]

POLY_ORDER = 4
"""The order of the speed curves' polynomials (paper: fourth)."""

GRID_POINTS = 50
"""Speeds of the range at which the two curves are compared (chosen: more changes no
figure by 0.1 %)."""

SETTLE_LAGS = 5.0
"""Samples closer than this many torque lags to a torque change are left out of the fits:
the motor torque is then within exp(-5) = 0.7 % of its new value (chosen)."""

DELAY_WINDOW_S = 0.02
"""Length of the early speed ramp the delay's trend line is fitted over, s (chosen: ten
samples at 2 ms, short enough that the viscous friction does not bend the ramp)."""

PLOT_POINTS = 200
"""The most points of a plot series (chosen: a plot's width in pixels, well)."""

MIN_FIT_SAMPLES = POLY_ORDER + 4
"""Fewer samples in the range than this leave a 4th-order fit underdetermined in practice."""


def downsample(values: Sequence[float] | np.ndarray, points: int = PLOT_POINTS) -> list[float]:
    """At most `points` evenly spaced values (the first and the last kept), as plain floats
    (JSON-ready: the caller passes finite values only)."""
    a = np.asarray(values, dtype=float)
    if a.size <= points:
        return [float(v) for v in a]
    index = np.unique(np.linspace(0, a.size - 1, points).round().astype(int))
    return [float(v) for v in a[index]]


@dataclass(frozen=True)
class SpeedCurve:
    """One recorded speed curve: times since its torque change (s) and the speed in the
    experiment's direction (rad/s, positive), with the torque applied meanwhile (N m)."""

    time_s: np.ndarray
    speed_rad_s: np.ndarray
    torque_nm: float


@dataclass(frozen=True)
class CurveFit:
    """A 4th-order polynomial w(t) over the samples of one curve inside the speed range."""

    poly: Polynomial
    t_from_s: float
    t_to_s: float
    speed_from_rad_s: float
    speed_to_rad_s: float
    residual_rms_rad_s: float
    samples: int

    def time_at(self, speed_rad_s: np.ndarray) -> np.ndarray:
        """The times at which the fitted curve passes the given speeds (it is monotonic over
        the range: the drive only accelerates, or only decelerates)."""
        t = np.linspace(self.t_from_s, self.t_to_s, 2001)
        w = self.poly(t)
        order = np.argsort(w)
        return np.interp(speed_rad_s, w[order], t[order])

    def slope_at(self, speed_rad_s: np.ndarray) -> np.ndarray:
        """dw/dt of the fit at the given speeds, rad/s^2."""
        return self.poly.deriv()(self.time_at(speed_rad_s))


def fit_speed_curve(curve: SpeedCurve, speed_range_rad_s: tuple[float, float],
                    skip_s: float = 0.0) -> CurveFit:
    """The 4th-order fit of the curve's samples within the speed range, leaving out the
    first `skip_s` (the torque's transient). ValueError when too few samples remain."""
    lo, hi = speed_range_rad_s
    t, w = curve.time_s, curve.speed_rad_s
    keep = (w >= lo) & (w <= hi) & (t >= skip_s)
    if int(keep.sum()) < MIN_FIT_SAMPLES:
        raise ValueError(f"only {int(keep.sum())} samples between {lo:g} and {hi:g} rad/s "
                         f"(at least {MIN_FIT_SAMPLES} needed): widen speed_range_rad_s or "
                         "lower torque_nm")
    tk, wk = t[keep], w[keep]
    poly = Polynomial.fit(tk, wk, POLY_ORDER)
    residual = wk - poly(tk)
    return CurveFit(poly, float(tk[0]), float(tk[-1]), float(wk.min()), float(wk.max()),
                    float(np.sqrt(np.mean(residual**2))), int(keep.sum()))


def initial_delay(curve: SpeedCurve, period_s: float, lag_guess_s: float, coulomb_nm: float,
                  iterations: int = 4) -> tuple[float, float, tuple[float, float]]:
    """(initial speed delay d, torque lag T_m, the trend line's (slope, intercept)).

    After a torque step M at t = 0 through a first-order torque lag T_m onto a drive with
    Coulomb friction M_c, the drive stays stuck until the torque exceeds M_c, at
    t_s = -T_m ln(1 - M_c/M), and the speed then approaches the ramp
    (M - M_c)/J (t - t_s - T_m). The speed measured as a position difference over a
    period lags by T/2, so the ramp of the measured speed crosses zero at
    d = T/2 + T_m (1 - ln(1 - M_c/M)); the paper's "about 3 ms less T/2" is this with
    M_c << M. The trend line is fitted to the ramp once the torque has settled (from
    SETTLE_LAGS lags on), which needs T_m: a few fixed-point iterations from a guess.
    """
    t, w = curve.time_s, curve.speed_rad_s
    ratio = min(max(coulomb_nm / curve.torque_nm, 0.0), 0.95)
    stuck_factor = 1.0 - math.log(1.0 - ratio)
    lag = max(lag_guess_s, period_s)
    slope = intercept = math.nan
    delay = math.nan
    for _ in range(iterations):
        t0 = 0.5 * period_s + lag * stuck_factor + SETTLE_LAGS * lag
        window = (t >= t0) & (t <= t0 + max(DELAY_WINDOW_S, 5 * period_s))
        if int(window.sum()) < 3:
            raise ValueError("the start curve is too short for the initial delay's trend "
                             "line: lower torque_nm or raise the speed range's upper end")
        slope, intercept = np.polyfit(t[window], w[window], 1)
        if not slope > 0.0:
            raise ValueError("the speed did not rise after the torque step")
        delay = -intercept / slope
        lag = max((delay - 0.5 * period_s) / stuck_factor, 1e-5)
    return float(delay), float(lag), (float(slope), float(intercept))


@dataclass(frozen=True)
class DriveIdentification:
    """What one drive's starting and stopping experiments gave (SI units)."""

    inertia_kgm2: float
    coulomb_torque_nm: float
    viscous_nm_s_per_rad: float
    torque_lag_s: float
    initial_delay_s: float
    inertia_spread_pct: float  # the J estimates' relative standard deviation over the range
    start_fit_rms_rad_s: float
    stop_fit_rms_rad_s: float
    friction_fit_rms_nm: float
    speed_from_rad_s: float
    speed_to_rad_s: float
    cycles: int
    plot: dict[str, list[float]] = field(default_factory=dict)

    def figures(self) -> dict[str, float | int]:
        """The step's figures: the estimates and how well the fits matched."""
        return {
            "inertia_kgm2": self.inertia_kgm2,
            "coulomb_torque_nm": self.coulomb_torque_nm,
            "viscous_nm_s_per_rad": self.viscous_nm_s_per_rad,
            "torque_lag_s": self.torque_lag_s,
            "initial_delay_s": self.initial_delay_s,
            "inertia_spread_pct": self.inertia_spread_pct,
            "start_fit_rms_rad_s": self.start_fit_rms_rad_s,
            "stop_fit_rms_rad_s": self.stop_fit_rms_rad_s,
            "friction_fit_rms_nm": self.friction_fit_rms_nm,
            "fit_from_rad_s": self.speed_from_rad_s,
            "fit_to_rad_s": self.speed_to_rad_s,
            "cycles": self.cycles,
        }


def identify_drive(starts: Sequence[SpeedCurve], stops: Sequence[SpeedCurve],
                   speed_range_rad_s: tuple[float, float], period_s: float,
                   lag_guess_s: float) -> DriveIdentification:
    """J, M_c, b and T_m from one or more start (17) / stop (18) curve pairs.

    Per cycle: both curves fitted over the range (the torque transients left out), J from
    (17)-(18) at GRID_POINTS equal speeds; J is the mean over every speed and cycle; the
    friction torques -J dw_II/dt of all cycles are fitted by a line, M_c its value at zero
    speed, b its slope. T_m from the first start curve (`initial_delay`), refined once with
    the identified M_c. Raises ValueError (saying what to change) when a curve does not
    cover the range.
    """
    if not starts or len(starts) != len(stops):
        raise ValueError("need as many stop curves as start curves, at least one")
    lo, hi = speed_range_rad_s
    # the transient to skip needs T_m, T_m the Coulomb torque: a first pass with the guess
    lag = lag_guess_s
    coulomb = 0.0
    for _ in range(2):
        _, lag, _ = initial_delay(starts[0], period_s, lag, coulomb)
        skip = SETTLE_LAGS * lag + period_s
        inertias: list[np.ndarray] = []
        speeds: list[np.ndarray] = []
        fits: list[tuple[CurveFit, CurveFit]] = []
        for start, stop in zip(starts, stops, strict=True):
            fit_i = fit_speed_curve(start, (lo, hi), skip)
            fit_ii = fit_speed_curve(stop, (lo, hi), skip)
            w_lo = max(fit_i.speed_from_rad_s, fit_ii.speed_from_rad_s)
            w_hi = min(fit_i.speed_to_rad_s, fit_ii.speed_to_rad_s)
            if not w_hi > w_lo:
                raise ValueError("the start and stop curves share no speeds in the range")
            grid = np.linspace(w_lo, w_hi, GRID_POINTS)
            a_i, a_ii = fit_i.slope_at(grid), fit_ii.slope_at(grid)
            diff = a_i - a_ii
            if not np.all(diff > 0.0):
                raise ValueError("the drive did not accelerate faster under the torque than "
                                 "it decelerated without it")
            j = start.torque_nm / diff
            inertias.append(j)
            speeds.append(grid)
            fits.append((fit_i, fit_ii))
        j_all = np.concatenate(inertias)
        inertia = float(np.mean(j_all))
        frictions = [frictions_of(inertia, fit_ii, grid)
                     for grid, (_, fit_ii) in zip(speeds, fits, strict=True)]
        w_all, mf_all = np.concatenate(speeds), np.concatenate(frictions)
        b, mc = np.polyfit(w_all, mf_all, 1)
        coulomb = float(mc)
    b = float(b)
    delay, lag, (slope, intercept) = initial_delay(starts[0], period_s, lag, coulomb)
    mf_fit = coulomb + b * w_all
    fit_i, fit_ii = fits[0]
    plot = _drive_plot(starts[0], stops[0], fit_i, fit_ii, speeds[0], inertias[0],
                       frictions[0], coulomb, b, delay, slope, intercept, lag, period_s)
    return DriveIdentification(
        inertia_kgm2=inertia, coulomb_torque_nm=coulomb, viscous_nm_s_per_rad=b,
        torque_lag_s=lag, initial_delay_s=delay,
        inertia_spread_pct=float(np.std(j_all) / inertia * 100.0),
        start_fit_rms_rad_s=max(f[0].residual_rms_rad_s for f in fits),
        stop_fit_rms_rad_s=max(f[1].residual_rms_rad_s for f in fits),
        friction_fit_rms_nm=float(np.sqrt(np.mean((mf_all - mf_fit) ** 2))),
        speed_from_rad_s=float(w_all.min()), speed_to_rad_s=float(w_all.max()),
        cycles=len(starts), plot=plot)


def frictions_of(inertia: float, fit_ii: CurveFit, speeds: np.ndarray) -> np.ndarray:
    """M_f(w) = -J dw_II/dt (18) at the given speeds."""
    return -inertia * fit_ii.slope_at(speeds)


def _drive_plot(start: SpeedCurve, stop: SpeedCurve, fit_i: CurveFit, fit_ii: CurveFit,
                grid: np.ndarray, inertia: np.ndarray, friction: np.ndarray, coulomb: float,
                viscous: float, delay: float, slope: float, intercept: float, lag: float,
                period_s: float) -> dict[str, list[float]]:
    """Figs. 9 and 10 as JSON-ready series: the curves and their fits against time, the
    friction torque against speed with its line, the start's first milliseconds with the
    trend line that gives the delay."""
    t_i = np.linspace(fit_i.t_from_s, fit_i.t_to_s, 100)
    t_ii = np.linspace(fit_ii.t_from_s, fit_ii.t_to_s, 100)
    line_w = np.array([0.0, float(grid.max())])
    early_end = 0.5 * period_s + lag * 7.0 + DELAY_WINDOW_S
    early = start.time_s <= max(early_end, 4 * DELAY_WINDOW_S)
    t_line = np.array([delay, float(start.time_s[early].max())])
    return {
        "start_time_s": downsample(start.time_s),
        "start_speed_rad_s": downsample(start.speed_rad_s),
        "start_fit_time_s": downsample(t_i),
        "start_fit_speed_rad_s": downsample(fit_i.poly(t_i)),
        "stop_time_s": downsample(stop.time_s),
        "stop_speed_rad_s": downsample(stop.speed_rad_s),
        "stop_fit_time_s": downsample(t_ii),
        "stop_fit_speed_rad_s": downsample(fit_ii.poly(t_ii)),
        "friction_speed_rad_s": downsample(grid),
        "friction_torque_nm": downsample(friction),
        "friction_fit_speed_rad_s": downsample(line_w),
        "friction_fit_torque_nm": downsample(coulomb + viscous * line_w),
        "inertia_speed_rad_s": downsample(grid),
        "inertia_kgm2": downsample(inertia),
        "delay_time_s": downsample(start.time_s[early]),
        "delay_speed_rad_s": downsample(start.speed_rad_s[early]),
        "delay_fit_time_s": downsample(t_line),
        "delay_fit_speed_rad_s": downsample(slope * t_line + intercept),
    }


# --------------------------------------------------------------------------- loading curve


@dataclass(frozen=True)
class LoadingCurveFit:
    """The stiffness from a loading curve: force against carrier travel."""

    stiffness_n_per_m: float
    loading_stiffness_n_per_m: float
    unloading_stiffness_n_per_m: float
    residual_rms_n: float
    samples: int
    plot: dict[str, list[float]] = field(default_factory=dict)

    def figures(self) -> dict[str, float | int]:
        return {
            "effective_stiffness_n_per_m": self.stiffness_n_per_m,
            "loading_stiffness_n_per_m": self.loading_stiffness_n_per_m,
            "unloading_stiffness_n_per_m": self.unloading_stiffness_n_per_m,
            "fit_residual_rms_n": self.residual_rms_n,
            "fit_samples": self.samples,
        }


def fit_loading_curve(load_travel_m: Sequence[float], load_force_n: Sequence[float],
                      unload_travel_m: Sequence[float], unload_force_n: Sequence[float],
                      band_n: tuple[float, float]) -> LoadingCurveFit:
    """c = dF/dx over the force band, on the loading and on the unloading branch.

    A line F = c x + F0 per branch over the samples with the force within `band_n` (the
    upper part of the curve, where the contact has bedded in); c is the mean of the two
    slopes: at a constant carrier speed the damping force d dx/dt shifts the two branches
    by +-d v without tilting them. Raises ValueError when a branch has too few samples.
    """
    lo, hi = band_n
    slopes: list[float] = []
    residuals: list[np.ndarray] = []
    lines: list[tuple[float, float, np.ndarray]] = []
    for name, x, f in (("loading", load_travel_m, load_force_n),
                       ("unloading", unload_travel_m, unload_force_n)):
        xa, fa = np.asarray(x, dtype=float), np.asarray(f, dtype=float)
        keep = (fa >= lo) & (fa <= hi)
        if int(keep.sum()) < 10:
            raise ValueError(f"the {name} branch has {int(keep.sum())} samples between "
                             f"{lo:.4g} and {hi:.4g} N (at least 10 needed): lower speed_mm_s")
        c, f0 = np.polyfit(xa[keep], fa[keep], 1)
        slopes.append(float(c))
        residuals.append(fa[keep] - (c * xa[keep] + f0))
        lines.append((float(c), float(f0), xa[keep]))
    all_res = np.concatenate(residuals)
    x_load = np.asarray(load_travel_m, dtype=float)
    x_unload = np.asarray(unload_travel_m, dtype=float)
    (c_l, f0_l, xk_l), (c_u, f0_u, xk_u) = lines
    fit_x_l = np.array([xk_l.min(), xk_l.max()])
    fit_x_u = np.array([xk_u.min(), xk_u.max()])
    plot = {
        "loading_travel_mm": downsample(x_load * MM_PER_M),
        "loading_force_n": downsample(load_force_n),
        "unloading_travel_mm": downsample(x_unload * MM_PER_M),
        "unloading_force_n": downsample(unload_force_n),
        "loading_fit_travel_mm": downsample(fit_x_l * MM_PER_M),
        "loading_fit_force_n": downsample(c_l * fit_x_l + f0_l),
        "unloading_fit_travel_mm": downsample(fit_x_u * MM_PER_M),
        "unloading_fit_force_n": downsample(c_u * fit_x_u + f0_u),
    }
    return LoadingCurveFit(
        stiffness_n_per_m=float(np.mean(slopes)), loading_stiffness_n_per_m=slopes[0],
        unloading_stiffness_n_per_m=slopes[1],
        residual_rms_n=float(np.sqrt(np.mean(all_res**2))), samples=int(all_res.size),
        plot=plot)


# --------------------------------------------------------------------------- the model


IDENTIFICATION_STEP_TYPES = ("identify_drive", "loading_curve", "tare")
"""The step types whose figures measure the rig's parameters."""

COMMISSIONING_STEP_TYPES = ("identify_drive", "loading_curve")
"""The step types that measure the rig itself: a run with one of them completed is a
commissioning run and yields a model; a tare alone only zeroes its own run's load cell."""


def _completed(step: dict[str, Any], kind: str) -> dict[str, Any] | None:
    """The figures of a step of type `kind` that completed its identification."""
    if step.get("type") != kind or step.get("error"):
        return None
    figures = step.get("figures")
    if not isinstance(figures, dict) or figures.get("identified") is not True:
        return None
    return figures


def _finite(figures: dict[str, Any], *names: str) -> bool:
    return all(isinstance(figures.get(n), (int, float)) and not isinstance(figures.get(n), bool)
               and math.isfinite(figures[n]) for n in names)


_DRIVE_FIGURES = ("inertia_kgm2", "torque_lag_s", "coulomb_torque_nm", "viscous_nm_s_per_rad")


def _drive(figures: dict[str, Any]) -> dict[str, float]:
    """The drive's parameters from its figures, put inside `DriveParameters`' ranges: a
    viscous coefficient the fit puts slightly below zero (noise on a tiny value) is zero."""
    lim = DriveParameters.model_fields
    out: dict[str, float] = {}
    for name in _DRIVE_FIGURES:
        lo = next((m.ge for m in lim[name].metadata if hasattr(m, "ge")), None)
        value = float(figures[name])
        out[name] = max(value, lo) if lo is not None else value
    return out


def measured_from_steps(steps: Sequence[dict[str, Any]],
                        base: MeasuredParameters) -> MeasuredParameters | None:
    """A commissioning run's measurements as `MeasuredParameters(source="identified")`.

    `steps` are the run's step records (dicts with "type" and "figures", as `Engine`
    summaries hold them). The vertical drive, the disk drive, the stiffness (with the
    suspension state the loading curve was measured with) and the load-cell offsets each
    come from the last completed step that measured them; what the run did not measure is
    kept from `base`. None when no drive identification or loading curve completed (a tare
    alone commissions nothing: it zeroes its own run). Raises ValueError when a measured
    value is outside the model's ranges (a failed experiment, not a rig).
    """
    vertical = base.vertical.model_dump()
    disk = base.disk.model_dump()
    suspension = base.suspension.fitted
    load_cell = base.load_cell.model_dump()
    found = False
    for step in steps:
        if (fig := _completed(step, "identify_drive")) is not None and _finite(
                fig, *_DRIVE_FIGURES):
            if fig.get("axis") == "vertical":
                vertical.update(_drive(fig))
                found = True
            elif fig.get("axis") == "disk":
                disk.update(_drive(fig))
                found = True
        elif (fig := _completed(step, "loading_curve")) is not None and _finite(
                fig, "effective_stiffness_n_per_m"):
            vertical["effective_stiffness_n_per_m"] = float(fig["effective_stiffness_n_per_m"])
            if isinstance(fig.get("suspension_fitted"), bool):
                suspension = fig["suspension_fitted"]
            found = True
        elif (fig := _completed(step, "tare")) is not None and _finite(
                fig, "normal_offset_n", "tangential_offset_n"):
            load_cell = {"normal_offset_n": float(fig["normal_offset_n"]),
                         "tangential_offset_n": float(fig["tangential_offset_n"])}
    if not found:
        return None
    return MeasuredParameters(
        source="identified", vertical=VerticalParameters(**vertical),
        suspension=SuspensionState(fitted=suspension), disk=DriveParameters(**disk),
        load_cell=LoadCellParameters(**load_cell))

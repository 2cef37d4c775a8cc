"""The full-order force loop (16) for many tunings at once: its characteristic
polynomials, its poles (one batched eigenvalue call of the quartics' companion matrices),
what they say (the least damped pair, the slowest real pole, the stability margin) and
their JSON for the loci of `controller.robustness` (its docstring: the LOCUS and POINT
layouts).

Every polynomial is `tuning.force_loop_poles`'s: the tuning's gains on the axis of the TRUE
Omega0, so that a locus can put the gains tuned for one axis on another. Numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import permutations
from typing import Any

import numpy as np

from tribo.controller.tuning import Tuning, speed_loop_polynomials

__all__ = ["FIGURE_SERIES", "characteristic_polynomials", "force_loop_point", "json_number",
           "json_numbers", "locus_json", "loop_poles", "max_real_part", "point_json",
           "pole_figures"]

_PERMUTATIONS = np.array(list(permutations(range(4))))
FIGURE_SERIES = ("pair_damping_ratio", "pair_natural_frequency_rad_s",
                 "dominant_real_pole_rad_s", "max_real_part_rad_s")
"""The figures `pole_figures` gives per point, as a locus's series name them."""


def characteristic_polynomials(tunings: Sequence[Tuning | None], inertia_kgm2: float,
                               spindle_ratio_rad_per_m: float, omega0_true_rad_s: np.ndarray
                               ) -> np.ndarray:
    """Characteristic polynomials s den(s) + K num(s) of (16), one row per point, highest
    power first (NaN rows where there is no tuning): `tuning.force_loop_poles`'s, the
    tuning's gains on the axis of the TRUE Omega0."""
    out = np.full((len(tunings), 5), np.nan)
    j, i_v = inertia_kgm2, spindle_ratio_rad_per_m
    for row, (t, w) in enumerate(zip(tunings, omega0_true_rad_s.tolist(), strict=True)):
        if t is None:
            continue
        num, den = speed_loop_polynomials(t.k_rv, t.t_rv_s, j, w, t.t_sigma_s)
        out[row, :4] = den
        out[row, 4] = 0.0
        out[row, 3:] += t.k_rf * i_v * j * w * w * num  # K = K_RF i_v J W0^2 = K_RF c / i_v
    return out


def loop_poles(tunings: Sequence[Tuning | None], inertia_kgm2: float,
               spindle_ratio_rad_per_m: float, omega0_true_rad_s: np.ndarray) -> np.ndarray:
    """The four poles of (16) per point (NaN rows where there is no tuning), from one
    batched eigenvalue call of the quartics' companion matrices."""
    c = characteristic_polynomials(tunings, inertia_kgm2, spindle_ratio_rad_per_m,
                                   omega0_true_rad_s)
    ok = ~np.isnan(c[:, 0])
    poles = np.full((len(c), 4), np.nan, complex)
    if ok.any():
        comp = np.zeros((int(ok.sum()), 4, 4))
        comp[:, 0, :] = -c[ok, 1:] / c[ok, :1]
        comp[:, 1, 0] = comp[:, 2, 1] = comp[:, 3, 2] = 1.0
        poles[ok] = np.linalg.eigvals(comp)
    return poles


def max_real_part(poles: np.ndarray) -> np.ndarray:
    """The rightmost pole's real part per point; +inf where there is no tuning (counted
    as unstable: no loop to run)."""
    worst = poles.real.max(axis=1) if poles.size else np.zeros(0)
    return np.where(np.isnan(worst), np.inf, worst)


def pole_figures(poles: np.ndarray) -> dict[str, np.ndarray]:
    """Per point: the least damped complex pair (damping ratio -Re/|p|, |p|), the slowest
    real pole, the rightmost real part; NaN where there is none."""
    n = len(poles)
    if n == 0:
        empty = np.zeros(0)
        return {**{key: empty for key in FIGURE_SERIES}, "stable": np.zeros(0, dtype=bool)}
    mag = np.abs(poles)
    with np.errstate(invalid="ignore"):
        is_c = poles.imag > 1e-9 * mag
        is_r = np.abs(poles.imag) <= 1e-9 * mag
        zeta = np.where(is_c, -poles.real / np.where(mag > 0, mag, 1.0), np.inf)
    k = np.argmin(zeta, axis=1)
    rows = np.arange(n)
    has_pair = is_c.any(axis=1)
    has_real = is_r.any(axis=1)
    real = np.where(is_r, poles.real, -np.inf).max(axis=1)
    worst = max_real_part(poles)
    return {"pair_damping_ratio": np.where(has_pair, zeta[rows, k], np.nan),
            "pair_natural_frequency_rad_s": np.where(has_pair, mag[rows, k], np.nan),
            "dominant_real_pole_rad_s": np.where(has_real, real, np.nan),
            "max_real_part_rad_s": worst,
            "stable": worst < 0.0}


def _track(poles: np.ndarray) -> np.ndarray:
    """Reorder each row's poles to follow the previous row's (the nearest of the 24
    orders), so that a column is one branch of the locus, for a line plot."""
    out = poles.copy()
    prev = None
    for i in np.nonzero(~np.isnan(poles[:, 0]))[0] if len(poles) else ():
        if prev is None:
            out[i] = out[i][np.lexsort((out[i].imag, out[i].real))]
        else:
            cands = out[i][_PERMUTATIONS]
            out[i] = cands[int(np.argmin(np.abs(cands - prev).sum(axis=1)))]
        prev = out[i]
    return out


def json_number(x: float | None) -> float | None:
    """A JSON number: null for what is not a finite number (never NaN)."""
    return float(x) if x is not None and math.isfinite(x) else None


def json_numbers(values: np.ndarray) -> list[float | None]:
    """A JSON list of numbers: null for what is not a finite number."""
    return [json_number(x) for x in np.asarray(values, dtype=float).tolist()]


def locus_json(poles: np.ndarray) -> dict[str, Any]:
    """A locus's series for the API: branches of the poles and the figures per point."""
    tracked = _track(poles)
    fig = pole_figures(tracked)
    out: dict[str, Any] = {
        "feasible": (~np.isnan(poles[:, 0])).tolist() if len(poles) else [],
        "stable": fig["stable"].tolist(),
        "branches": [{"re_rad_s": json_numbers(tracked[:, b].real),
                      "im_rad_s": json_numbers(tracked[:, b].imag)} for b in range(4)],
    }
    out.update({key: json_numbers(fig[key]) for key in FIGURE_SERIES})
    return out


def point_json(poles: np.ndarray, omega0_rad_s: float | None) -> dict[str, Any]:
    """One axis's poles (lowest real part first) and figures; no poles when not feasible."""
    ok = bool(poles.size) and not np.isnan(poles).any()
    p = poles[np.lexsort((poles.imag, poles.real))] if ok else np.zeros(0, complex)
    fig = pole_figures(poles[None, :]) if ok else None
    return {"omega0_rad_s": json_number(omega0_rad_s), "feasible": ok,
            "stable": bool(fig["stable"][0]) if fig else False,
            "poles": [{"re_rad_s": float(v.real), "im_rad_s": float(v.imag)} for v in p],
            **{key: (json_numbers(fig[key])[0] if fig else None) for key in FIGURE_SERIES}}


def force_loop_point(tuning: Tuning, inertia_kgm2: float, spindle_ratio_rad_per_m: float,
                     omega0_true_rad_s: float) -> dict[str, Any]:
    """A POINT of the loci: the poles of (16) with `tuning`'s gains on the axis of the true
    Omega0, and what they predict (stability, the least damped pair, the slowest real
    pole): what the time-domain check holds its simulated steps against."""
    w = np.array([float(omega0_true_rad_s)])
    return point_json(loop_poles([tuning], inertia_kgm2, spindle_ratio_rad_per_m, w)[0], w[0])

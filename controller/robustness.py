"""Robustness of the vertical loop (paper Sec. 3.3, Figs. 6-7): the root loci of the
full-order force loop (16), from the rig model, JSON-ready for the API and the dashboard.

Why: the force controller is designed on a reduced loop (9)-(12) and on the model's
stiffness. The full-order loop (16) shows what that design really gives: (a) over the
natural frequency Omega0 for the damping optimum against the symmetrical optimum (Fig. 6),
(b) when the true axis's Omega0 differs from the one the tuning used (Fig. 7), and (c)
where the tuning stops being safe (`tuning_limits`: the refusal and the warnings).

Every gain comes from `controller.tuning.tune` (an axis of another stiffness is the model
with that stiffness); every pole is a root of the characteristic polynomial of
`tuning.force_loop_poles`, found for all the points of a locus in one batched eigenvalue
call (`controller.force_loop`, which also gives a locus's and a point's JSON). Pure
functions of a `RigModel` and the controller settings, numpy only, tens of ms;
`docs/robustness.md` says what the figures are on the reference rig. The step in time the
loci predict is `controller.force_step_response`'s.

The result of `robustness_analysis` (SI units in the names; never NaN or infinity: a value
that does not exist is null):

    {
      "model": {"source", "suspension_fitted", "omega0_rad_s", "stiffness_n_per_m",
                "inertia_kgm2", "spindle_ratio_rad_per_m", "t_sigma_s"},
      "controller": {"tuning", "d2_omega", "d3_omega", "d2_force"},
      "limits": LIMITS,                            # of the settings' tuning method
      "fig6": {                                    # each axis tuned for itself
        "omega0_rad_s": [N], "stiffness_n_per_m": [N],      # log-spaced sweep, eq. (5)
        "damping_optimum": LOCUS, "symmetrical_optimum": LOCUS,
        "crossover_omega0_rad_s": float | null,  # from here the SO pair is the better damped
      },
      "fig7": {                                    # Omega0 tuned for != the true Omega0
        "tuning", "tuned_omega0_rad_s", "refusal": str | null,
        # (i) the model's tuning on true axes of factor x its Omega0 (what the rig runs)
        "omega0_factor": [M],                      # true Omega0 / the model's
        "stiffness_factor": [M],                   # true c / the model's (= factor^2)
        "true_omega0_rad_s": [M], "true_stiffness_n_per_m": [M],
        "locus": LOCUS,
        "stability_lost_above_omega0_factor": float | null,  # null: none found up to 20
        "stability_lost_below_omega0_factor": float | null,  # null: none found down to 0.02
        "stable_stiffness_factor_range": [float | null, float | null] | null,
                                                   # null: unstable on the model's own axis
        # (ii) the paper's framing: the true axis is the model's, the tuning's Omega0 varies
        "mistuned": {"actual_omega0_rad_s", "tuned_over_actual": [K],
                     "tuned_omega0_rad_s": [K], "locus": LOCUS,
                     "stability_lost_below_tuned_over_actual": float | null,
                     "stability_lost_above_tuned_over_actual": float | null},
        "unstable_when_tuned": "below_true" | "above_true" | "both" | null,  # from (i)
      },
      "warnings": [str],                           # limits' warnings, then Figs. 6-7's
    }

    LIMITS = {"tuning", "omega0_rad_s", "stiffness_n_per_m",
              "stability_limit_omega0_rad_s", "stability_limit_stiffness_n_per_m",
              "feasibility_limit_omega0_rad_s", "feasibility_limit_stiffness_n_per_m",
              "margin_pct",                 # how far below the stability limit, % of it
              "refusal": str | null, "warnings": [str]}
    LOCUS = {
      "feasible": [bool],            # the tuning exists there (the DO's brackets positive)
      "stable": [bool],              # every pole of (16) in the left half plane
      "branches": [{"re_rad_s": [..], "im_rad_s": [..]}] * 4,   # poles tracked point to
                                     # point, for line plots; null where not feasible
      "pair_damping_ratio": [..],    # least damped complex pair, -Re/|p|; null: none
      "pair_natural_frequency_rad_s": [..],
      "dominant_real_pole_rad_s": [..],         # the slowest real pole; null: none
      "max_real_part_rad_s": [..],              # the stability margin, < 0 when stable
      "stability_limit_omega0_rad_s": float | null,   # fig6 only: (16) unstable beyond
      "stability_limit_stiffness_n_per_m": float | null,
      "feasibility_limit_omega0_rad_s": float | null, # fig6 DO only: the brackets of (7)-(8)
      "at_model": POINT,             # the same figures at the model's own Omega0
    }
    POINT = {"omega0_rad_s", "feasible", "stable", "poles": [{"re_rad_s", "im_rad_s"}],
             "pair_damping_ratio", "pair_natural_frequency_rad_s",
             "dominant_real_pole_rad_s", "max_real_part_rad_s"}
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from tribo.controller.config import ControllerConfig, TuningMethod
from tribo.controller.force_loop import (
    locus_json,
    loop_poles,
    max_real_part,
    point_json,
    pole_figures,
)
from tribo.controller.model import RigModel
from tribo.controller.tuning import Tuning, TuningInfeasibleError, natural_frequency_rad_s, tune

__all__ = [
    "FIG7_FACTORS",
    "NEAR_LIMIT_FRACTION",
    "fig6_loci",
    "fig7_loci",
    "robustness_analysis",
    "tuning_limits",
]

METHODS: tuple[TuningMethod, ...] = ("damping_optimum", "symmetrical_optimum")
SWEEP_POINTS = 61
SWEEP_SPAN = 100.0
"""Fig. 6 spans the damping optimum's bracket limit down this many times (or half the
model's Omega0, when lower): from a soft, suspended axis to the stiffest tunable one."""
SWEEP_TOP = 0.99
"""Fig. 6 ends at this fraction of the damping optimum's bracket limit: at the limit
itself T_Rv of (8) is infinite and the poles run off the plot."""
FIG7_FACTORS: tuple[float, ...] = tuple(
    sorted({*np.round(np.geomspace(0.25, 4.0, 41), 6).tolist(), 0.5, 1.0, 2.0}))
"""Fig. 7's Omega0 ratios: an axis 4x softer (in Omega0) to 4x stiffer than the model's."""
FIG7_SEARCH = (0.02, 20.0)
"""Fig. 7's stability boundaries are searched over these ratios."""
NEAR_LIMIT_FRACTION = 0.9
"""Warn when the model's Omega0 is above this fraction of the tuning's stability limit
(chosen: within 10 %, the stiffness a loading curve may well be off by)."""
STIFFNESS_MARGIN_WARNING = 2.0
"""Warn when the true stiffness may differ by less than this factor from the model's
before the force loop loses stability (chosen: a commissioning error of 2x is plausible)."""
HUGE_OMEGA0_RAD_S = 1e9
"""An Omega0 no axis has: asking the damping optimum for it makes it name its limit."""
_ROUNDS = 6  # of a batched bisection, 15 points each: 16^6 narrows a grid step to ~1e-8
_SEARCH_POINTS = 24  # a search grid over a decade or two, before the bisection

StableFn = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- the axis


class _Axis:
    """The model's vertical axis and its tuning at any Omega0 (the model with the stiffness
    of eq. 5 at that Omega0, tuned by `tune`: the one definition of every gain)."""

    def __init__(self, model: RigModel, controller: ControllerConfig) -> None:
        self.model = model
        self.controller = controller
        self.j = model.vertical.inertia_kgm2
        self.i_v = model.spindle_ratio_rad_per_m
        self.t_sigma_s = model.vertical.torque_lag_s + model.sampling.period_s
        self.omega0_rad_s = natural_frequency_rad_s(model.effective_stiffness_n_per_m,
                                                    self.i_v, self.j)
        self._settings = {m: controller if m == controller.tuning else
                          controller.model_copy(update={"tuning": m}) for m in METHODS}
        self._tunings: dict[tuple[TuningMethod, float], Tuning | None] = {}

    def stiffness_n_per_m(self, omega0_rad_s: float | np.ndarray) -> Any:
        """Eq. (5) solved for c."""
        return np.square(omega0_rad_s) * self.i_v * self.i_v * self.j

    def tune(self, method: TuningMethod, omega0_rad_s: float) -> Tuning:
        """`tune` on the axis of this Omega0 (raises TuningInfeasibleError as it does)."""
        v = self.model.vertical.model_copy(
            update={"effective_stiffness_n_per_m": float(self.stiffness_n_per_m(omega0_rad_s))})
        return tune(self.model.model_copy(update={"vertical": v}), self._settings[method])

    def tuning(self, method: TuningMethod, omega0_rad_s: float) -> Tuning | None:
        """`tune` on the axis of this Omega0; None where the method has no solution
        (remembered: the sweeps and their boundary searches revisit points)."""
        key = (method, omega0_rad_s)
        if key not in self._tunings:
            try:
                self._tunings[key] = self.tune(method, omega0_rad_s)
            except TuningInfeasibleError:
                self._tunings[key] = None
        return self._tunings[key]

    def feasibility_limit_rad_s(self, method: TuningMethod) -> float | None:
        """The largest Omega0 the method can tune (an open bound), as the tuning names it
        when it refuses; None for the symmetrical optimum, which has no bracket."""
        if method != "damping_optimum":
            return None
        try:
            self.tune(method, HUGE_OMEGA0_RAD_S)
        except TuningInfeasibleError as exc:
            return exc.omega0_max_rad_s
        return None

    def poles(self, tunings: Sequence[Tuning | None], omega0_true_rad_s: np.ndarray
              ) -> np.ndarray:
        """The four poles of (16) per point, NaN rows where there is no tuning."""
        return loop_poles(tunings, self.j, self.i_v, np.asarray(omega0_true_rad_s, dtype=float))

    def own_poles(self, method: TuningMethod, omega0_rad_s: np.ndarray) -> np.ndarray:
        """Fig. 6: each axis tuned for itself."""
        w = np.asarray(omega0_rad_s, dtype=float)
        return self.poles([self.tuning(method, x) for x in w.tolist()], w)

    def stability_limit_rad_s(self, method: TuningMethod) -> float | None:
        """The Omega0 above which the method, tuned for the axis itself, leaves (16) unstable
        (searched from a soft axis up to the brackets' limit, or 100x it for the SO); None
        when no such Omega0 was found."""
        w_do = self.feasibility_limit_rad_s("damping_optimum")
        top = w_do if method == "damping_optimum" else 100.0 * w_do
        grid = np.geomspace(1e-3 * w_do, top, 2 * _SEARCH_POINTS)

        def stable(x: np.ndarray) -> np.ndarray:
            return max_real_part(self.own_poles(method, x)) < 0.0

        return _first_loss(stable, grid)


# --------------------------------------------------------------------------- search


def _boundary(stable: StableFn, a: float, b: float) -> float:
    """Where (16) loses stability between a stable x = a and an unstable x = b (either
    order): batched geometric bisection, 15 points a round; the stable side's end."""
    for _ in range(_ROUNDS):
        xs = np.geomspace(a, b, 17)[1:-1]
        bad = np.nonzero(~stable(xs))[0]
        if bad.size:
            b = float(xs[bad[0]])
            a = float(xs[bad[0] - 1]) if bad[0] > 0 else a
        else:
            a = float(xs[-1])
        if abs(math.log(b / a)) < 1e-10:
            break
    return a


def _first_loss(stable: StableFn, grid: np.ndarray) -> float | None:
    """Along `grid`, the value at which (16) first loses stability; None when it stays
    stable over the whole grid or is not stable at its first value."""
    s = stable(grid)
    if not s[0]:
        return None
    bad = np.nonzero(~s)[0]
    if not bad.size:
        return None
    return _boundary(stable, float(grid[bad[0] - 1]), float(grid[bad[0]]))


# --------------------------------------------------------------------------- the limits


def tuning_limits(model: RigModel, controller: ControllerConfig | None = None
                  ) -> dict[str, Any]:
    """Where the settings' tuning method stops being safe on this axis: its stability limit
    of (16) and the damping optimum's bracket limit, in Omega0 and in stiffness; the
    refusal when the model is beyond them; a warning within 10 % below the stability limit.
    Cheap (a few ms): `GET /api/tuning` shows the warnings too."""
    ctrl = controller or ControllerConfig()
    return _limits(_Axis(model, ctrl))


def _limits(axis: _Axis) -> dict[str, Any]:
    method = axis.controller.tuning
    w = axis.omega0_rad_s
    stab = axis.stability_limit_rad_s(method)
    feas = axis.feasibility_limit_rad_s(method)
    c = axis.model.effective_stiffness_n_per_m

    def stiffness(x: float | None) -> float | None:
        return None if x is None else float(axis.stiffness_n_per_m(x))

    refusal = None
    warnings: list[str] = []
    tuning = axis.tuning(method, w)
    if tuning is None:
        refusal = (f"no {method} tuning: Omega0 = {w:.4g} rad/s (vertical stiffness c = "
                   f"{c:.4g} N/m) is not below the brackets' limit Omega0 = {_fmt(feas, 4)} "
                   f"rad/s (c = {_fmt(stiffness(feas), 4)} N/m) of eqs. (7)-(8)")
    else:
        worst = float(max_real_part(axis.poles([tuning], np.array([w])))[0])
        if not worst < 0.0:
            refusal = (f"no stable {method} tuning: Omega0 = {w:.4g} rad/s (vertical stiffness "
                       f"c = {c:.4g} N/m) is not below the stability limit Omega0 = "
                       f"{_fmt(stab, 4)} rad/s (c = {_fmt(stiffness(stab), 4)} N/m) of the "
                       f"full-order force loop (16): a pole at Re(s) = {worst:.4g} rad/s")
    if refusal is None and stab is not None and w > NEAR_LIMIT_FRACTION * stab:
        warnings.append(
            f"Omega0 = {w:.4g} rad/s (vertical stiffness c = {c:.4g} N/m) is within "
            f"{(1 - NEAR_LIMIT_FRACTION) * 100:.0f} % of the {method} tuning's stability limit "
            f"Omega0 = {stab:.4g} rad/s (c = {stiffness(stab):.4g} N/m): a stiffer true axis "
            f"leaves the full-order force loop (16) unstable")
    return {"tuning": method, "omega0_rad_s": w, "stiffness_n_per_m": c,
            "stability_limit_omega0_rad_s": stab,
            "stability_limit_stiffness_n_per_m": stiffness(stab),
            "feasibility_limit_omega0_rad_s": feas,
            "feasibility_limit_stiffness_n_per_m": stiffness(feas),
            "margin_pct": None if stab is None else (stab - w) / stab * 100.0,
            "refusal": refusal, "warnings": warnings}


# --------------------------------------------------------------------------- Fig. 6


def fig6_loci(model: RigModel, controller: ControllerConfig | None = None,
              points: int = SWEEP_POINTS) -> dict[str, Any]:
    """Fig. 6: each axis of a log-spaced Omega0 sweep (a stiffness by eq. 5) tuned for
    itself by the damping optimum and by the symmetrical optimum, and the poles of (16)."""
    return _fig6(_Axis(model, controller or ControllerConfig()), points)


def _fig6(axis: _Axis, points: int = SWEEP_POINTS,
          limits: dict[str, Any] | None = None) -> dict[str, Any]:
    w_model = axis.omega0_rad_s
    w_do = axis.feasibility_limit_rad_s("damping_optimum")
    top = max(SWEEP_TOP * w_do, 1.2 * w_model)
    w = np.geomspace(min(top / SWEEP_SPAN, 0.5 * w_model), top, points)
    out: dict[str, Any] = {"omega0_rad_s": w.tolist(),
                           "stiffness_n_per_m": axis.stiffness_n_per_m(w).tolist()}
    for method in METHODS:
        locus = locus_json(axis.own_poles(method, w))
        known = limits if limits is not None and limits["tuning"] == method else None
        limit = known["stability_limit_omega0_rad_s"] if known else \
            axis.stability_limit_rad_s(method)
        locus["stability_limit_omega0_rad_s"] = limit
        locus["stability_limit_stiffness_n_per_m"] = (
            None if limit is None else float(axis.stiffness_n_per_m(limit)))
        locus["feasibility_limit_omega0_rad_s"] = axis.feasibility_limit_rad_s(method)
        locus["at_model"] = point_json(axis.own_poles(method, np.array([w_model]))[0], w_model)
        out[method] = locus
    out["crossover_omega0_rad_s"] = _crossover(axis, w)
    return out


def _crossover(axis: _Axis, w: np.ndarray) -> float | None:
    """The Omega0 from which the symmetrical optimum's pair is better damped than the
    damping optimum's (or the damping optimum is unstable): the first change along the
    sweep, refined by bisection; None when the damping optimum stays the better."""

    def do_better(x: np.ndarray) -> np.ndarray:
        do = pole_figures(axis.own_poles("damping_optimum", x))
        so = pole_figures(axis.own_poles("symmetrical_optimum", x))
        zd, zs = do["pair_damping_ratio"], so["pair_damping_ratio"]
        with np.errstate(invalid="ignore"):
            return do["stable"] & ~(zs > zd)  # a missing pair (NaN) compares False

    if not do_better(w[:1])[0]:
        return float(w[0])
    return _first_loss(do_better, w)


# --------------------------------------------------------------------------- Fig. 7


def fig7_loci(model: RigModel, controller: ControllerConfig | None = None,
              factors: Sequence[float] = FIG7_FACTORS) -> dict[str, Any]:
    """Fig. 7: (i) the model's tuning (`controller.tuning`) on true axes whose Omega0 is
    `factor` x the model's, and (ii) the paper's framing, the model's axis tuned for
    `factor` x its Omega0; the poles of (16) and where it loses stability."""
    return _fig7(_Axis(model, controller or ControllerConfig()), factors)


def _fig7(axis: _Axis, factors: Sequence[float] = FIG7_FACTORS,
          refusal: str | None = None) -> dict[str, Any]:
    method = axis.controller.tuning
    f = np.asarray(factors, dtype=float)
    if f.ndim != 1 or not f.size or not np.all(np.isfinite(f)) or not np.all(f > 0.0):
        raise ValueError("the Omega0 factors must be positive finite numbers")
    w0 = axis.omega0_rad_s
    out: dict[str, Any] = {"tuning": method, "tuned_omega0_rad_s": w0, "refusal": refusal,
                           "omega0_factor": f.tolist(), "stiffness_factor": (f * f).tolist(),
                           "true_omega0_rad_s": (f * w0).tolist(),
                           "true_stiffness_n_per_m": axis.stiffness_n_per_m(f * w0).tolist()}
    out["mistuned"] = _mistuned(axis, f)
    tuning = axis.tuning(method, w0)
    if tuning is None:  # refused: no gains to run on any axis
        out["locus"] = locus_json(np.full((len(f), 4), np.nan, complex))
        out["locus"]["at_model"] = point_json(np.full(4, np.nan, complex), w0)
        out.update({"stability_lost_above_omega0_factor": None,
                    "stability_lost_below_omega0_factor": None,
                    "stable_stiffness_factor_range": None, "unstable_when_tuned": None})
        return out

    def poles_at(factor: np.ndarray) -> np.ndarray:
        return axis.poles([tuning] * len(factor), factor * w0)

    def stable(factor: np.ndarray) -> np.ndarray:
        return max_real_part(poles_at(factor)) < 0.0

    out["locus"] = locus_json(poles_at(f))
    out["locus"]["at_model"] = point_json(poles_at(np.array([1.0]))[0], w0)
    bounds = _losses_around_one(stable)  # None: no stable interval around the model's axis
    lo, hi = bounds or (None, None)
    out["stability_lost_above_omega0_factor"] = hi
    out["stability_lost_below_omega0_factor"] = lo
    out["stable_stiffness_factor_range"] = None if bounds is None else [
        None if lo is None else lo * lo, None if hi is None else hi * hi]
    # a true axis stiffer than the model's (factor > 1) means a tuning for a lower Omega0
    sides = [name for name, bound in (("below_true", hi), ("above_true", lo))
             if bound is not None]
    out["unstable_when_tuned"] = ("both" if len(sides) == 2 else sides[0] if sides else None)
    return out


def _mistuned(axis: _Axis, ratios: np.ndarray) -> dict[str, Any]:
    """The paper's Fig. 7 as its text frames it: the true axis is the model's (Omega0n), the
    tuning's Omega0 is `ratio` x it (infeasible where the damping optimum has no solution)."""
    method = axis.controller.tuning
    w0 = axis.omega0_rad_s

    def poles_at(r: np.ndarray) -> np.ndarray:
        return axis.poles([axis.tuning(method, x) for x in (r * w0).tolist()],
                          np.full(len(r), w0))

    def stable(r: np.ndarray) -> np.ndarray:
        return max_real_part(poles_at(r)) < 0.0

    lo, hi = _losses_around_one(stable) or (None, None)
    return {"actual_omega0_rad_s": w0, "tuned_over_actual": ratios.tolist(),
            "tuned_omega0_rad_s": (ratios * w0).tolist(), "locus": locus_json(poles_at(ratios)),
            "stability_lost_below_tuned_over_actual": lo,
            "stability_lost_above_tuned_over_actual": hi}


def _losses_around_one(stable: StableFn) -> tuple[float | None, float | None] | None:
    """(below, above): the ratios, searched over FIG7_SEARCH from 1, at which (16) loses
    stability (None: stable all the way); None when it is not stable at the ratio 1."""
    if not stable(np.array([1.0]))[0]:
        return None
    return (_first_loss(stable, np.geomspace(1.0, FIG7_SEARCH[0], _SEARCH_POINTS)),
            _first_loss(stable, np.geomspace(1.0, FIG7_SEARCH[1], _SEARCH_POINTS)))


# --------------------------------------------------------------------------- the whole


def robustness_analysis(model: RigModel, controller: ControllerConfig | None = None
                        ) -> dict[str, Any]:
    """Figs. 6 and 7 and the tuning's limits from the rig model, with warnings for the
    operator (the module docstring: the result's shape)."""
    axis = _Axis(model, controller or ControllerConfig())
    ctrl = axis.controller
    limits = _limits(axis)
    fig6 = _fig6(axis, limits=limits)
    fig7 = _fig7(axis, refusal=limits["refusal"])
    return {
        "model": {"source": model.source, "suspension_fitted": model.suspension_fitted,
                  "omega0_rad_s": axis.omega0_rad_s,
                  "stiffness_n_per_m": model.effective_stiffness_n_per_m,
                  "inertia_kgm2": axis.j, "spindle_ratio_rad_per_m": axis.i_v,
                  "t_sigma_s": axis.t_sigma_s},
        "controller": {"tuning": ctrl.tuning, "d2_omega": ctrl.d2_omega,
                       "d3_omega": ctrl.d3_omega, "d2_force": ctrl.d2_force},
        "limits": limits,
        "fig6": fig6,
        "fig7": fig7,
        "warnings": _warnings(axis, limits, fig6, fig7),
    }


def _warnings(axis: _Axis, limits: dict[str, Any], fig6: dict[str, Any],
              fig7: dict[str, Any]) -> list[str]:
    """What the operator should know before running on this model."""
    method = axis.controller.tuning
    w_model = axis.omega0_rad_s
    refused = limits["refusal"] is not None
    out = [limits["refusal"]] if refused else list(limits["warnings"])
    cross = fig6["crossover_omega0_rad_s"]
    if method == "damping_optimum" and cross is not None and w_model > cross and not refused:
        zd = fig6["damping_optimum"]["at_model"]["pair_damping_ratio"]
        zs = fig6["symmetrical_optimum"]["at_model"]["pair_damping_ratio"]
        out.append(f"above Omega0 = {cross:.4g} rad/s the symmetrical optimum damps the force "
                   f"loop better than the damping optimum (pair damping ratio "
                   f"{_fmt(zs, 3)} against {_fmt(zd, 3)} at this model's {w_model:.4g} rad/s)")
    rng = fig7["stable_stiffness_factor_range"]
    if not refused and rng is not None:
        lo, hi = rng
        if hi is not None and hi < STIFFNESS_MARGIN_WARNING:
            out.append(f"the force loop loses stability if the true stiffness is {hi:.3g} x "
                       f"the model's or more: check the model's stiffness")
        if lo is not None and lo > 1.0 / STIFFNESS_MARGIN_WARNING:
            out.append(f"the force loop loses stability if the true stiffness is {lo:.3g} x "
                       f"the model's or less: check the model's stiffness")
    return out


def _fmt(x: float | None, digits: int) -> str:
    return "none" if x is None else f"{x:.{digits}g}"

"""`tribo robustness`: the force loop's robustness analysis (and its time-domain check)
of a rig, as a few lines for the operator and optionally the whole JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tribo.controller.config import ControllerConfig, TuningMethod
from tribo.controller.model import RigModel
from tribo.controller.robustness import robustness_analysis
from tribo.controller.sim.rig_file import RigConfig


def _g(x: float | None, digits: int = 4, unit: str = "") -> str:
    return "none" if x is None else f"{x:.{digits}g}{unit}"


def report_lines(analysis: dict[str, Any], checks: dict[str, dict[str, Any]] | None
                 ) -> list[str]:
    """The key figures: the limits, the crossover, Fig. 7's range, the warnings, the check."""
    m, lim, f6, f7 = analysis["model"], analysis["limits"], analysis["fig6"], analysis["fig7"]
    do, so = f6["damping_optimum"], f6["symmetrical_optimum"]
    lines = [
        f"model ({m['source']}): Omega0 = {_g(m['omega0_rad_s'])} rad/s, c = "
        f"{_g(m['stiffness_n_per_m'])} N/m, T_sigma = {_g(m['t_sigma_s'] * 1e3)} ms",
        f"damping optimum: force loop (16) stable below Omega0 = "
        f"{_g(do['stability_limit_omega0_rad_s'])} rad/s (c = "
        f"{_g(do['stability_limit_stiffness_n_per_m'])} N/m); gains exist below "
        f"{_g(do['feasibility_limit_omega0_rad_s'])} rad/s",
        f"symmetrical optimum: stable below Omega0 = {_g(so['stability_limit_omega0_rad_s'])} "
        f"rad/s (c = {_g(so['stability_limit_stiffness_n_per_m'])} N/m)",
        f"crossover: from Omega0 = {_g(f6['crossover_omega0_rad_s'])} rad/s the symmetrical "
        f"optimum's pair is the better damped; pair damping at this model: DO "
        f"{_g(do['at_model']['pair_damping_ratio'], 3)}, SO "
        f"{_g(so['at_model']['pair_damping_ratio'], 3)}",
    ]
    rng = f7["stable_stiffness_factor_range"]
    if rng is None:
        lines.append(f"Fig. 7 ({f7['tuning']}): no stable loop on the model's own axis")
    else:
        lo, hi = rng
        side = (f7["unstable_when_tuned"] or "neither").replace("_", " ")
        lines.append(f"Fig. 7 ({f7['tuning']} tuning of this model): stable for a true "
                     f"stiffness from {_g(lo)} to {_g(hi)} x the model's (none: no bound); "
                     f"unstable when tuned {side}")
        mt = f7["mistuned"]
        lines.append(f"Fig. 7 (the model's axis, tuned for another Omega0): stable for "
                     f"tuned/actual Omega0 from {_g(mt['stability_lost_below_tuned_over_actual'])}"
                     f" to {_g(mt['stability_lost_above_tuned_over_actual'])}")
    if lim["refusal"]:
        lines.append(f"refused: {lim['refusal']}")
    lines += [f"warning: {w}" for w in analysis["warnings"]] or ["warnings: none"]
    for check in (checks or {}).values():
        lines += _check_lines(check)
    return lines


def _check_lines(check: dict[str, Any]) -> list[str]:
    plant = check["plant"]
    if check["refusal"]:
        return [f"check ({plant} plant): not run: {check['refusal']}"]
    out = []
    for c in check["cases"]:
        p, s = c["predicted"], c["simulated"]
        status = s["status"] + (f" ({s['reason']})" if s["reason"] else "")
        out.append(
            f"check ({plant} plant) c x {c['stiffness_factor']:g}: predicted "
            f"{'stable' if p['stable'] else 'UNSTABLE'}, pair damping "
            f"{_g(p['pair_damping_ratio'], 3)}, rise {_g(p['rise_time_90_s'], 3, ' s')}; "
            f"simulated {status}, overshoot {_g(s['overshoot_pct'], 3, ' %')}, rise "
            f"{_g(s['rise_time_90_s'], 3, ' s')}, settling {_g(s['settling_time_s'], 3, ' s')}, "
            f"rebound {_g(s['speed_rebound_pct'], 3, ' %')}: "
            f"{'agrees' if c['agrees'] else 'DISAGREES'}")
    order = check["less_damped_rings_more"]
    out.append(f"check ({plant} plant): "
               f"{'consistent' if check['consistent'] else 'NOT consistent'} with the loci"
               f" (the less damped pair rings more: {'n/a' if order is None else order})")
    return out


def run_robustness(rig: RigConfig, method: TuningMethod, with_check: bool,
                   out: str | None, model: RigModel | None = None
                   ) -> tuple[list[str], bool, str | None]:
    """(the lines, whether all is well: not refused and the checks consistent, the JSON
    text when `out` asks for it). The model is `model` (None: the rig file's nominal one),
    as `tribo tune` tunes; the checks' plant is the rig file's, and its ideal version."""
    model = model or RigModel.build(rig)
    ctrl = ControllerConfig(tuning=method)
    analysis = robustness_analysis(model, ctrl)
    checks: dict[str, dict[str, Any]] | None = None
    if with_check:
        # lazy: the simulation (numba's kernels) only when --check asks for it
        from tribo.controller.sim.robustness_check import force_step_check

        checks = {plant: force_step_check(rig, model, ctrl, plant=plant)
                  for plant in ("rig", "ideal")}
    ok = analysis["limits"]["refusal"] is None and (
        checks is None or all(c["consistent"] for c in checks.values()))
    text = None
    if out is not None:
        text = json.dumps({"analysis": analysis, "check": checks}, indent=2, allow_nan=False)
    return report_lines(analysis, checks), ok, text


def write(path: str, text: str) -> None:
    """Raises OSError as `Path.write_text` does."""
    Path(path).write_text(text + "\n", encoding="utf-8")

"""The report's layout: the content dict as sections of printed text, made once for the
HTML page and the PDF, so both print every value with the same digits.

A section is ``{"id", "title", "kind", ...}``: kind "pairs" has `rows` of [label, value];
"table" has `header` and `rows`; "note" has `text` and, when the text was shortened,
`detail` (the whole of it). Every value is a string; an absent one prints as DASH.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any

from tribo.controller.steps.contact import SAFE_STOP
from tribo.controller.steps.registry import step_label
from tribo.controller.units import MM_PER_M, unit_of

DASH = "—"
REASON_CHARS = 160
"""A reason longer than this is shortened, the whole of it shown on demand (chosen: two
lines of the page)."""
TEMPERATURE_LABELS = {"specimen_temp_c": "specimen (pin)", "disk_temp_c": "disk",
                      "load_cell_temp_c": "load cell"}



def step_number(step: dict[str, Any]) -> str:
    """A step's number as people read it (from 1), "safe stop" for the one after the last."""
    return step_label(SAFE_STOP) if step.get("number") is None else str(step["number"])

def fixed(value: Any, decimals: int) -> str:
    """A number with `decimals` decimals; DASH for None, nan or anything not a number."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            value):
        return DASH
    return f"{value:.{decimals}f}"


def general(value: Any) -> str:
    """A figure of any size with 4 significant digits (1.234e-05, 0.3127, 1234)."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            value):
        return DASH
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


def text(value: Any) -> str:
    return DASH if value is None or value == "" else str(value)


def when(iso: Any) -> str:
    """An ISO 8601 time as date, time and zone: 2025-03-01 14:05:09 UTC."""
    if not isinstance(iso, str):
        return DASH
    try:
        t = datetime.fromisoformat(iso)
    except ValueError:
        return iso
    zone = "UTC" if t.utcoffset() is not None and not t.utcoffset() else t.strftime("%z")
    return f"{t:%Y-%m-%d %H:%M:%S} {zone}".strip()


def mu(value: Any) -> str:
    """A friction coefficient, as every table of the report prints it."""
    return fixed(value, 4)


def force(value: Any) -> str:
    return fixed(value, 1)


def shortened(message: str, limit: int = REASON_CHARS) -> tuple[str, str | None]:
    """(the message cut at a word before `limit` characters with an ellipsis, the whole
    message) when it is longer, else (message, None)."""
    if len(message) <= limit:
        return message, None
    cut = message.rfind(" ", 0, limit)
    return message[:cut if cut > limit // 2 else limit].rstrip() + " …", message


def _joined(values: list[str]) -> str:
    return ", ".join(values) if values else DASH


def _run_section(c: dict[str, Any]) -> dict[str, Any]:
    r = c["run"]
    rows = [
        ["Run", text(r["id"]) if r["id"] is not None else c["origin"]],
        ["Status", text(r["status"])],
        ["Recipe", text(r["recipe_name"])],
        ["Rig", text(r["rig_name"])],
        ["Queued", when(r["created_at"])],
        ["Started", when(r["started_at"])],
        ["Ended", when(r["ended_at"])],
        ["Duration (s)", fixed(r["duration_s"], 1)],
        ["Samples", text(r["samples"])],
        ["Seed", text(r["seed"])],
        ["Queued by", text(r["queued_by"])],
        ["Stopped by", text(r["stopped_by"])],
    ]
    if r.get("samples_lost"):
        rows.append(["Samples not stored", text(r["samples_lost"])])
    return {"id": "run", "title": "Run", "kind": "pairs", "rows": rows}


def _timing_section(c: dict[str, Any]) -> dict[str, Any] | None:
    """The control loop's timing over the run: a run on a starved machine says so."""
    t = c.get("loop_timing")
    if not t:
        return None
    rows = [["Pace", "real time or a factor of it" if t["paced"] else "fast (unpaced)"],
            ["Period (ms)", fixed(t["period_ms"], 3)],
            ["Missed deadlines", text(t["missed_deadlines"])],
            ["Skipped periods", text(t["skipped_periods"])],
            ["Period p50 (ms)", fixed(t["p50_period_ms"], 2)],
            ["Period p99 (ms)", fixed(t["p99_period_ms"], 2)],
            ["Worst period (ms)", fixed(t["worst_period_ms"], 2)]]
    return {"id": "loop_timing", "title": "Loop timing", "kind": "pairs", "rows": rows}


def _reason_section(c: dict[str, Any]) -> dict[str, Any] | None:
    r = c["run"]
    if c["failed_before_start"]:
        lead = ("The run was cancelled before it started" if r["status"] == "aborted"
                else f"The run {r['status']} before it started")
        short, detail = shortened(f"{lead}: {r['reason']}" if r["reason"] else f"{lead}.")
        return {"id": "reason", "title": "No data", "kind": "note", "text": short,
                "detail": detail}
    if r["reason"]:
        short, detail = shortened(str(r["reason"]))
        return {"id": "reason", "title": "Why it ended", "kind": "note", "text": short,
                "detail": detail}
    return None


def _test_section(c: dict[str, Any]) -> dict[str, Any]:
    t = c["test"]
    amb = t["ambient"]
    return {"id": "test", "title": "Specimens and environment", "kind": "pairs", "rows": [
        ["Specimen (pin) material", text(t["specimen"]["material"])],
        ["Specimen (pin) id", text(t["specimen"]["id"])],
        ["Counterface (disk) material", text(t["counterface"]["material"])],
        ["Counterface (disk) id", text(t["counterface"]["id"])],
        ["Lubricant", text(t["lubricant"])],
        ["Ambient temperature (°C)", fixed(amb["temperature_c"], 1)],
        ["Relative humidity (%)", fixed(amb["humidity_pct"], 0)],
        ["Operator", text(t["operator"])],
        ["Tags", _joined(t["tags"])],
        ["Notes", text(t["notes"])],
    ]}


def _conditions_section(c: dict[str, Any]) -> dict[str, Any]:
    k = c["conditions"]
    radius = k["track_radius_m"]
    speeds = [fixed(v, 1) for v in k["disk_speed_rpm"]]
    speeds += [f"{fixed(h['mean_rpm'], 1)} ± {fixed(h['amplitude_rpm'], 1)} (harmonic)"
               for h in k["harmonic_speeds"]]
    return {"id": "conditions", "title": "Test conditions", "kind": "pairs", "rows": [
        ["Normal load (N)", _joined([force(v) for v in k["normal_force_n"]])],
        ["Disk speed (rpm)", _joined(speeds)],
        ["Sliding speed (m/s)", _joined([fixed(v, 3) for v in k["sliding_speed_m_s"]])],
        ["Track radius (mm)", fixed(radius * MM_PER_M if radius is not None else None, 1)],
        ["Sliding distance (m)", fixed(k["sliding_distance_m"], 2)],
        ["Duration (s)", fixed(k["duration_s"], 1)],
    ]}


def _friction_section(c: dict[str, Any]) -> dict[str, Any]:
    rows = [[step_number(s), text(s["type"]), force(s["normal_force_mean_n"]),
             fixed(s["sliding_speed_mean_m_s"], 3), fixed(s["sliding_distance_m"], 2),
             mu(s["mu_mean"]), mu(s["mu_std"]), text(s["mu_basis"])]
            for s in c["steps"] if s["mu_mean"] is not None]
    return {"id": "friction", "title": "Friction coefficient per step", "kind": "table",
            "header": ["Step", "Type", "Normal force (N)", "Sliding speed (m/s)",
                       "Sliding distance (m)", "μ mean", "μ std", "Over"],
            "rows": rows, "empty": "No step pressed the specimen on a turning disk."}


def _wear_section(c: dict[str, Any]) -> dict[str, Any] | None:
    if not c["wear"]:
        return None
    return {"id": "wear", "title": "Wear", "kind": "table",
            "header": ["Step", "Normal load (N)", "Sliding distance (m)", "Wear depth (µm)",
                       "Wear volume (mm³)", "Specific wear rate (mm³/(N m))"],
            "rows": [[step_number(w), force(w["force_n"]), fixed(w["sliding_distance_m"], 2),
                      fixed(w["wear_depth_um"], 2), general(w["wear_volume_mm3"]),
                      general(w["specific_wear_rate_mm3_per_n_m"])] for w in c["wear"]]}


def _temperature_section(c: dict[str, Any]) -> dict[str, Any]:
    rows = [[label, fixed(c["temperatures"][name]["start_c"], 1),
             fixed(c["temperatures"][name]["max_c"], 1),
             fixed(c["temperatures"][name]["end_c"], 1)]
            for name, label in TEMPERATURE_LABELS.items()]
    return {"id": "temperatures", "title": "Temperatures (thermocouples)", "kind": "table",
            "header": ["Thermocouple", "Start (°C)", "Highest (°C)", "End (°C)"],
            "rows": rows}


FIT_LABELS = {"mu_static": "μ static", "mu_coulomb": "μ Coulomb",
              "stribeck_speed_m_s": "Stribeck speed (m/s)", "exponent": "exponent δ",
              "mu_viscous_s_per_m": "μ viscous (s/m)", "rms_residual": "RMS residual"}


def _stribeck_section(c: dict[str, Any]) -> dict[str, Any] | None:
    s = c["stribeck"]
    if s is None:
        return None
    fit = s["fit"] or {}
    rows = [["Recorded in step", text(s["step_number"])],
            ["Normal load (N)", force(s["normal_force_n"])],
            ["Points", str(len(s["points"]["sliding_speed_m_s"]))]]
    rows += [[label, general(fit.get(key))] for key, label in FIT_LABELS.items()]
    return {"id": "stribeck", "title": "Stribeck curve fit", "kind": "pairs", "rows": rows}


def _figures_section(c: dict[str, Any]) -> dict[str, Any]:
    rows = []
    for s in c["steps"]:
        for name, value in s["figures"].items():
            rows.append([step_number(s), text(s["type"]), name, general(value),
                         unit_of(name)])
        if s["error"]:
            rows.append([step_number(s), text(s["type"]), "error", str(s["error"]), ""])
    return {"id": "figures", "title": "Step figures", "kind": "table",
            "header": ["Step", "Type", "Figure", "Value", "Unit"], "rows": rows,
            "empty": "No step recorded figures."}


def _parameters(params: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {general(v) if not isinstance(v, bool) else str(v).lower()}"
                     for k, v in params.items() if v is not None) or DASH


def _recipe_sections(c: dict[str, Any]) -> list[dict[str, Any]]:
    recipe = c["recipe"]
    return [
        {"id": "recipe", "title": f"Recipe {text(recipe['name'])}", "kind": "table",
         "header": ["Step", "Type", "Parameters"],
         "rows": [[step_number(s), text(s["type"]), _parameters(s["parameters"])]
                  for s in recipe["steps"]], "empty": "The run keeps no recipe steps."},
        {"id": "controller", "title": "Controller settings", "kind": "pairs",
         "rows": [[k, general(v) if not isinstance(v, bool) else str(v).lower()]
                  for k, v in recipe["controller"].items()]
         or [["settings", "the recipe's defaults"]]},
    ]


def _versions_section(c: dict[str, Any]) -> dict[str, Any]:
    m = c["model"]
    version = ("nominal (no commissioned version)" if m["version_id"] is None
               else str(m["version_id"]))
    return {"id": "versions", "title": "Tuning, rig model and software", "kind": "pairs",
            "rows": [["Rig-model version", version],
                     ["Rig-model version created", when(m["created_at"])],
                     ["Rig-model source", text(m["source"])],
                     ["Software", f"{c['software']['name']} {c['software']['version']}"],
                     ["Report made", when(c["generated_at"])],
                     *[[f"tuning: {k}", general(v)] for k, v in c["tuning"].items()]]}


def sections(content: dict[str, Any]) -> list[dict[str, Any]]:
    """The report's sections in reading order; the renderers draw the plots
    (`server.report.plots`) where the section of kind "plots" stands."""
    out = [_run_section(content), _reason_section(content), _timing_section(content),
           _test_section(content), _conditions_section(content)]
    if content["started"]:
        out += [_friction_section(content), _wear_section(content),
                _temperature_section(content), _stribeck_section(content),
                {"id": "plots", "title": "Plots", "kind": "plots"}]
    out += [*_recipe_sections(content), _versions_section(content)]
    if content["started"]:
        out.append(_figures_section(content))
    return [s for s in out if s is not None]


def title(content: dict[str, Any]) -> str:
    """The report's title: the run and its recipe."""
    r = content["run"]
    run = f"run {r['id']}" if r["id"] is not None else "headless run"
    return f"Pin-on-disk test report: {run}, recipe {text(r['recipe_name'])}"

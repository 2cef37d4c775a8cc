"""A stored run's download bundle: one zip with everything needed to file the test or
analyse it elsewhere.

- trace.csv: the trace, the same text as `GET /api/runs/{id}/trace.csv`;
- metadata.json: the test section, the recipe, the rig snapshot, the tuning, the rig-model
  version, the software version and every trace column's unit and meaning;
- results.json: the figures of every step, the run's summary, the Stribeck points and fit,
  and the unit of every figure;
- stribeck.csv (when the run recorded a curve): the CSV of `GET /api/runs/{id}/stribeck.csv`
  with the fit evaluated at each point, the load and the fit's parameters as columns;
- report.html and report.pdf (`server.report.html`, `server.report.pdf`).

The zip is written to a file (`write_bundle`), not held in memory: an hour's trace is
about 230 MB of CSV.
"""

from __future__ import annotations

import json
import zipfile
from typing import IO, Any

from tribo.controller.stribeck import stribeck_mu
from tribo.controller.trace import COLUMNS
from tribo.controller.units import unit_of
from tribo.server.report.content import build_content, from_store
from tribo.server.report.html import render_html
from tribo.server.report.pdf import render_pdf
from tribo.server.report.plots import plots
from tribo.server.results.csv_writer import HEADER, format_rows, stribeck_lines
from tribo.server.storage import Store
from tribo.server.values.json_ready import json_ready

COMPRESSLEVEL = 1
"""Deflate's fastest level: CSV still shrinks about four times, and an hour's trace is
zipped in seconds rather than tens of seconds (chosen)."""
FIT_KEYS = ("mu_static", "mu_coulomb", "stribeck_speed_m_s", "exponent",
            "mu_viscous_s_per_m", "rms_residual")


def units() -> dict[str, str]:
    """Every trace column's unit ('' for a plain number), by name."""
    return {c.name: c.unit for c in COLUMNS}


def _number(value: Any, decimals: int) -> str:
    return "nan" if not isinstance(value, int | float) else f"{value:.{decimals}g}"


def stribeck_table_lines(stribeck: dict[str, Any]) -> list[str]:
    """The Stribeck CSV (`server.results.csv_writer.stribeck_lines`: speed, mu and its
    branches) with, on
    every line, the fit's mu at that speed, the normal load the curve was recorded at and
    the fit's parameters: one file a spreadsheet or pandas reads without a side file."""
    points = stribeck["points"]
    fit = stribeck["fit"] or {}
    lines = stribeck_lines(points)
    extra_header = ["fit_friction_coefficient", "normal_force_n",
                    *(f"fit_{k}" for k in FIT_KEYS)]
    constants = [_number(stribeck["normal_force_n"], 6),
                 *(_number(fit.get(k), 8) for k in FIT_KEYS)]
    can_fit = all(isinstance(fit.get(k), int | float) for k in FIT_KEYS[:5])
    out = [lines[0].rstrip("\n") + "," + ",".join(extra_header) + "\n"]
    for line, speed in zip(lines[1:], points["sliding_speed_m_s"], strict=True):
        fitted = "nan"
        if can_fit and speed is not None:
            fitted = f"{stribeck_mu(float(speed), *(fit[k] for k in FIT_KEYS[:5])):.6f}"
        out.append(line.rstrip("\n") + "," + ",".join([fitted, *constants]) + "\n")
    return out


def metadata(run: dict[str, Any], content: dict[str, Any],
             model_version: dict[str, Any] | None) -> dict[str, Any]:
    """metadata.json: what was tested, how, and with which versions."""
    summary = run.get("summary") or {}
    return {
        "run": {k: run.get(k) for k in (
            "id", "rig_name", "status", "reason", "seed", "created_at", "started_at",
            "ended_at", "queued_by", "stopped_by", "samples_lost", "estimated_duration_s")},
        "test": run.get("test"),
        "recipe": run.get("recipe_snapshot"),
        "rig": run.get("rig_snapshot"),
        "tuning": summary.get("tuning") or run.get("tuning_snapshot"),
        "model": {"version_id": run.get("model_version_id"),
                  "source": summary.get("model_source"),
                  "version": model_version},
        "software": content["software"],
        "units": units(),
        "columns": [c.as_dict() for c in COLUMNS],
    }


def results_document(run: dict[str, Any], results: dict[str, Any] | None) -> dict[str, Any]:
    """results.json: per-step figures, the summary, the Stribeck points and fit."""
    results = results or {}
    steps = results.get("figures") or (run.get("summary") or {}).get("steps") or []
    names = sorted({k for s in steps if isinstance(s, dict)
                    for k in (s.get("figures") or {})})
    return {"run_id": run.get("id"), "steps": steps, "summary": run.get("summary"),
            "stribeck_points": results.get("stribeck_points"),
            "stribeck_fit": results.get("stribeck_fit"),
            "figure_units": {name: unit_of(name) for name in names}}


def _json(data: Any) -> str:
    return json.dumps(json_ready(data), indent=2, ensure_ascii=False) + "\n"


def write_bundle(store: Store, run_id: int, out: IO[bytes]) -> None:
    """Write run `run_id`'s bundle as a zip to `out` (NotFound for an unknown run)."""
    source = from_store(store, run_id)
    content = build_content(source)
    drawn = plots(content)
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=COMPRESSLEVEL) as zf:
        with zf.open("trace.csv", "w", force_zip64=True) as f:
            f.write(HEADER.encode())
            for block in store.iter_trace_rows(run_id):
                f.write(format_rows(block))
        zf.writestr("metadata.json", _json(metadata(source.run, content,
                                                    source.model_version)))
        zf.writestr("results.json", _json(results_document(source.run, source.results)))
        if content["stribeck"] is not None:
            zf.writestr("stribeck.csv", "".join(stribeck_table_lines(content["stribeck"])))
        zf.writestr("report.html", render_html(content, drawn))
        zf.writestr("report.pdf", render_pdf(content, drawn))

"""A run's report content: one plain, JSON-ready dict, whatever the run was read from.

Two loaders make a `RunSource` (the run's record, its results, its trace as blocks of
rows): `from_store` (a run the console stored) and `from_folder` (a `tribo run --out DIR`
folder). `build_content` turns either into the same dict, so the console's report and
`tribo report DIR` state the same things the same way. What it holds is what a
pin-on-disk test report states (ASTM G99's list): the friction pair and the environment,
the load, speed, track radius, sliding distance and duration, the friction coefficient's
statistics, the wear, the recipe, the tuning, the rig-model and software versions, and the
plot series, decimated (`server.report.scan`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from tribo.controller.lifecycle import RunStatus
from tribo.controller.steps.contact import SAFE_STOP
from tribo.controller.steps.registry import types_with
from tribo.controller.trace import TEMPERATURE_COLUMNS, TRACE_COLUMNS
from tribo.controller.units import RPM_TO_RAD_S
from tribo.server.report.scan import NEEDED, Columns, TraceScan, columns_of
from tribo.server.results.csv_writer import STRIBECK_COLUMNS, stribeck_column
from tribo.server.results.series import column_pages
from tribo.server.storage import Store
from tribo.server.storage.errors import NotFound

SOFTWARE = "tribo"
CSV_BLOCK_BYTES = 8 << 20
"""Bytes of trace.csv parsed at a time (about 60 000 rows): flat memory for a long run."""
WEAR_FIGURES = ("wear_depth_um", "wear_volume_mm3", "specific_wear_rate_mm3_per_n_m")
FORCE_STEP_TYPES = types_with("sets_force")
"""Recipe steps whose `force_n` is a normal load the specimen is pressed with."""
SPEED_STEP_TYPES = types_with("holds_disk_speed")
"""Recipe steps whose `rpm` is a constant disk speed of the test."""
MIN_SLIDING_SPEED_M_S = 1e-3
"""A step slower than this on average did not slide (the pair sticks, or the disk stood):
its mu is static friction or noise, not a sliding friction coefficient (chosen: 1 mm/s,
below the slowest disk speed a recipe uses, 1.6 rpm at the track, 17 mm/s)."""


def software_version() -> str:
    """The installed package's version (what made this report), or "unknown" when the
    sources run without being installed."""
    try:
        return version(SOFTWARE)
    except PackageNotFoundError:
        return "unknown"


@dataclass
class RunSource:
    """What a report is made from, however it was read.

    `run` has the store's run keys (`server.storage.Store.get_run`): id, status, reason,
    rig_name, recipe_snapshot, rig_snapshot, tuning_snapshot, seed, created_at,
    started_at, ended_at, summary, model_version_id, queued_by, stopped_by, samples_lost,
    test (any of them may be missing or None); `results` the store's results (figures,
    stribeck_points, stribeck_fit) or None; `blocks()` yields the trace in time order as
    columns (`server.report.scan.Columns`, the NEEDED ones; None for a column the run's
    trace lacks); `expected_rows` sizes the decimation."""

    run: dict[str, Any]
    results: dict[str, Any] | None
    expected_rows: int
    blocks: Callable[[], Iterable[Columns]]
    model_version: dict[str, Any] | None = None
    origin: str = ""


def from_store(store: Store, run_id: int) -> RunSource:
    """A stored run; NotFound for an unknown id."""
    run = store.get_run(run_id)
    if run is None:
        raise NotFound(f"no run {run_id}")
    version_id = run.get("model_version_id")
    model = store.get_model_version(version_id) if version_id is not None else None
    return RunSource(run=run, results=store.get_results(run_id),
                     expected_rows=store.trace_row_count(run_id),
                     blocks=lambda: _stored_columns(store, run_id), model_version=model,
                     origin=f"the console's database, rig {run.get('rig_name')}")


def _stored_columns(store: Store, run_id: int) -> Iterator[Columns]:
    """The NEEDED columns of a stored trace, only those read from the database (a page of
    blocks at a time, `server.results.series`): a report reads 11 of the 19 columns."""
    indexes = [TRACE_COLUMNS.index(name) for name in NEEDED]
    for _, values in column_pages(store, run_id, indexes):
        yield dict(zip(NEEDED, values, strict=True))


def _csv_blocks(path: Path) -> Iterator[Columns]:
    """trace.csv's rows, a block at a time, as the scan's columns (those the file lacks,
    written before they existed, as nan)."""
    with open(path, "rb") as f:
        header = f.readline().decode().strip().split(",")
        unknown = [name for name in header if name not in TRACE_COLUMNS]
        if not header or header[0] != "t_s" or unknown:
            raise ValueError(f"{path}: not a trace: its header names "
                             f"{', '.join(unknown) or header[0]!s}")
        where = [TRACE_COLUMNS.index(name) for name in header]
        while lines := f.readlines(CSV_BLOCK_BYTES):
            values = np.loadtxt(lines, delimiter=",", dtype=np.float64, ndmin=2)
            if values.shape[1] != len(header):
                raise ValueError(f"{path}: rows of {values.shape[1]} values under a header "
                                 f"of {len(header)}")
            rows = np.full((values.shape[0], max(where) + 1), np.nan)
            rows[:, where] = values
            yield columns_of(rows)


def _read_json(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a JSON object")
    return data


def _stribeck_points(path: Path) -> dict[str, list[float | None]] | None:
    """A headless run's stribeck.csv, its columns by their header (a file written before
    the branches were kept has speed and mu only: its branches are null)."""
    if not path.is_file():
        return None
    reader = csv.reader(io.StringIO(path.read_text()))
    header = next(reader, None) or []
    position = {name: header.index(name) for name in STRIBECK_COLUMNS if name in header}
    out: dict[str, list[float | None]] = {name: [] for name in STRIBECK_COLUMNS}
    for row in reader:
        if len(row) < 2:
            continue
        for i, name in enumerate(STRIBECK_COLUMNS):
            at = position.get(name, i if i < 2 else None)
            value = _float_or_none(row[at]) if at is not None and at < len(row) else None
            out[name].append(value)
    return out


def _float_or_none(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return None if math.isnan(value) else value


def _iso_mtime(path: Path) -> str:
    return datetime.fromtimestamp(path.stat().st_mtime, UTC).isoformat(timespec="seconds")


def from_folder(folder: Path) -> RunSource:
    """A headless run's output folder (`tribo run --out DIR`): its summary.json, trace.csv
    and stribeck.csv, and the run's recipe, rig and test section where its summary keeps
    them (a folder written before it did has the recipe's name only). FileNotFoundError
    without a summary.json."""
    folder = Path(folder)
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise FileNotFoundError(f"{folder}: no summary.json (not a `tribo run --out` folder)")
    summary = _read_json(summary_path) or {}
    recipe = summary.get("recipe_snapshot")
    if not isinstance(recipe, dict):
        named = summary.get("recipe")
        recipe = named if isinstance(named, dict) else {"name": named}
    trace_path = folder / "trace.csv"
    samples = summary.get("samples")
    run = {
        "id": None, "status": summary.get("status"), "reason": summary.get("reason"),
        "rig_name": None, "recipe_snapshot": recipe,
        "rig_snapshot": summary.get("rig") if isinstance(summary.get("rig"), dict) else None,
        "tuning_snapshot": summary.get("tuning"), "seed": summary.get("seed"),
        "created_at": summary.get("created_at"),
        "started_at": summary.get("started_at"),
        "ended_at": summary.get("ended_at") or _iso_mtime(summary_path),
        "summary": summary, "model_version_id": None,
        "test": summary.get("test"),
    }
    points = _stribeck_points(folder / "stribeck.csv")
    results = {"figures": None, "stribeck_points": points,
               "stribeck_fit": summary.get("stribeck_fit")}
    return RunSource(run=run, results=results,
                     expected_rows=int(samples) if isinstance(samples, int) else 0,
                     blocks=lambda: _csv_blocks(trace_path) if trace_path.is_file() else [],
                     origin=str(folder))


def _finite(value: Any) -> float | None:
    """A number as a float, None for anything else (null, nan, a string)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _test_section(test: Any) -> dict[str, Any]:
    """The run's `test` section with every field present (None: not recorded)."""
    test = test if isinstance(test, dict) else {}

    def part(name: str) -> dict[str, Any]:
        p = test.get(name) if isinstance(test.get(name), dict) else {}
        return {"material": p.get("material"), "id": p.get("id")}

    ambient = test.get("ambient") if isinstance(test.get("ambient"), dict) else {}
    return {"specimen": part("specimen"), "counterface": part("counterface"),
            "lubricant": test.get("lubricant"),
            "ambient": {"temperature_c": _finite(ambient.get("temperature_c")),
                        "humidity_pct": _finite(ambient.get("humidity_pct"))},
            "operator": test.get("operator"), "notes": test.get("notes"),
            "tags": [str(t) for t in tags] if isinstance(tags := test.get("tags"), list)
            else []}


def _track_radius_m(rig: dict[str, Any], steps: dict[int, dict[str, Any]]) -> float | None:
    """The rig snapshot's track radius; for a folder that keeps no rig, the trace's own
    ratio of sliding speed to disk speed (the sliding speed is the encoder's speed times
    the track radius) over the step that turned the disk fastest."""
    disk = rig.get("disk") if isinstance(rig.get("disk"), dict) else {}
    radius = _finite(disk.get("track_radius_m"))
    if radius is not None:
        return radius
    best = max((s for s in steps.values() if s["disk_speed_mean_rpm"]
                and s["sliding_speed_mean_m_s"] is not None),
               key=lambda s: abs(s["disk_speed_mean_rpm"]), default=None)
    if best is None or abs(best["disk_speed_mean_rpm"]) < 1.0:
        return None
    return abs(best["sliding_speed_mean_m_s"] / (best["disk_speed_mean_rpm"] * RPM_TO_RAD_S))


def _recorded_steps(summary: dict[str, Any], results: dict[str, Any] | None
                    ) -> list[dict[str, Any]]:
    steps = summary.get("steps")
    if not isinstance(steps, list) and results:
        steps = results.get("figures")
    return [s for s in steps or [] if isinstance(s, dict) and isinstance(s.get("index"), int)]


def _scalar_figures(figures: Any) -> dict[str, Any]:
    """A step's figures that print as one value (numbers, text, None)."""
    if not isinstance(figures, dict):
        return {}
    return {k: v for k, v in figures.items()
            if v is None or isinstance(v, str | int | float) and not isinstance(v, bool)}


def _step_entry(rec: dict[str, Any], spec: dict[str, Any], stats: dict[str, Any] | None,
                radius: float | None) -> dict[str, Any]:
    """One recorded step: its recipe settings, what its trace rows show and its figures;
    mu from its figures (the steady part) where the step computed them, else from its
    loaded rows, and only for a step that slid."""
    figures = rec.get("figures") if isinstance(rec.get("figures"), dict) else {}
    mu_mean, mu_std = _finite(figures.get("mu_mean")), _finite(figures.get("mu_std"))
    basis = None
    if mu_mean is not None and mu_std is not None:
        basis = "steady part"
    elif stats and stats["mu_samples"]:
        mu_mean, mu_std, basis = stats["mu_mean"], stats["mu_std"], "whole step"
    distance = _finite(figures.get("sliding_distance_m"))
    if distance is None and stats:
        distance = stats["sliding_distance_m"]
    speed = stats["sliding_speed_mean_m_s"] if stats else None
    if speed is None and stats and stats["disk_speed_mean_rpm"] is not None and radius:
        speed = stats["disk_speed_mean_rpm"] * RPM_TO_RAD_S * radius  # a run stored before
    sliding = speed is not None and abs(speed) >= MIN_SLIDING_SPEED_M_S
    return {
        # people count steps from 1; the safe stop after the last has no number
        "number": None if rec.get("type") == SAFE_STOP else rec["index"] + 1,
        "index": rec["index"], "type": rec.get("type"),
        "start_s": _finite(rec.get("start_s")), "end_s": _finite(rec.get("end_s")),
        "error": rec.get("error"), "force_n": _finite(spec.get("force_n")),
        "rpm": _finite(spec.get("rpm")),
        "normal_force_mean_n": stats["normal_force_mean_n"] if stats else None,
        "sliding_speed_mean_m_s": speed, "sliding": sliding,
        "sliding_distance_m": distance, "mu_mean": mu_mean if sliding else None,
        "mu_std": mu_std if sliding else None, "mu_basis": basis if sliding else None,
        "figures": _scalar_figures(figures),
    }


def _settings_of(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Recipe-like settings from the steps' figures, for a folder that keeps no recipe:
    the force reference of force steps and touchdowns, the disk speed reference of disk
    speed steps."""
    out = []
    for rec in records:
        f = rec.get("figures") if isinstance(rec.get("figures"), dict) else {}
        kind = rec.get("type")
        if kind in FORCE_STEP_TYPES and _finite(f.get("force_ref_n")) is not None:
            out.append({"type": kind, "force_n": f["force_ref_n"]})
        if kind in SPEED_STEP_TYPES and _finite(f.get("disk_speed_ref_rpm")) is not None:
            out.append({"type": kind, "rpm": f["disk_speed_ref_rpm"]})
    return out


def _conditions(recipe_steps: list[dict[str, Any]], radius: float | None,
                scan: dict[str, Any], summary: dict[str, Any]) -> dict[str, Any]:
    loads = sorted({float(s["force_n"]) for s in recipe_steps
                    if s.get("type") in FORCE_STEP_TYPES and _finite(s.get("force_n"))})
    speeds = sorted({float(s["rpm"]) for s in recipe_steps
                     if s.get("type") in SPEED_STEP_TYPES and _finite(s.get("rpm"))})
    harmonic = [{"mean_rpm": s.get("mean_rpm"), "amplitude_rpm": s.get("amplitude_rpm")}
                for s in recipe_steps if s.get("type") == "harmonic_speed"]
    duration = scan["last_t_s"]
    if duration is None:
        duration = _finite(summary.get("duration_s"))
    return {
        "normal_force_n": loads, "disk_speed_rpm": speeds,
        "sliding_speed_m_s": [rpm * RPM_TO_RAD_S * radius for rpm in speeds]
        if radius is not None else [],
        "harmonic_speeds": harmonic, "track_radius_m": radius,
        "sliding_distance_m": scan["last_sliding_distance_m"], "duration_s": duration,
    }


def _stribeck(results: dict[str, Any] | None, summary: dict[str, Any],
              steps: list[dict[str, Any]], recipe_steps: list[dict[str, Any]]
              ) -> dict[str, Any] | None:
    results = results or {}
    points = results.get("stribeck_points")
    if not isinstance(points, dict) or not isinstance(points.get("sliding_speed_m_s"), list) \
            or not points["sliding_speed_m_s"]:
        return None
    fit = results.get("stribeck_fit") or summary.get("stribeck_fit")
    recording = [s for s in steps if s["type"] == "harmonic_speed" and (
        not recipe_steps  # a folder without its recipe: any harmonic step may have recorded
        or s["index"] < len(recipe_steps) and recipe_steps[s["index"]].get("stribeck"))]
    source = recording[-1] if recording else None  # the curve kept is the last recorded
    return {"step_number": source["number"] if source else None,
            "normal_force_n": source["normal_force_mean_n"] if source else None,
            "fit": fit if isinstance(fit, dict) else None,
            "points": {name: stribeck_column(points, name) for name in STRIBECK_COLUMNS}}


LOOP_TIMING_KEYS = ("paced", "period_ms", "periods_timed", "missed_deadlines",
                    "skipped_periods", "p50_period_ms", "p99_period_ms", "worst_period_ms")
"""What the control loop keeps of its timing over a run (`server.control.timing.RunTiming`)."""


def _loop_timing(summary: dict[str, Any]) -> dict[str, Any] | None:
    """The loop's timing over the run as its summary keeps it (None: not kept, e.g. a run
    of `tribo run`, unpaced in process, or of a console before it was kept)."""
    timing = summary.get("loop_timing")
    if not isinstance(timing, dict):
        return None
    return {k: timing.get(k) for k in LOOP_TIMING_KEYS}


def build_content(source: RunSource) -> dict[str, Any]:
    """The report's content of `source` (see the module docstring), JSON-ready."""
    run = source.run
    summary = run.get("summary") if isinstance(run.get("summary"), dict) else {}
    scan = TraceScan(source.expected_rows).add_all(source.blocks()).result()
    recipe = run.get("recipe_snapshot") if isinstance(run.get("recipe_snapshot"), dict) else {}
    recipe_steps = [s for s in recipe.get("steps") or [] if isinstance(s, dict)]
    rig = run.get("rig_snapshot") if isinstance(run.get("rig_snapshot"), dict) else {}
    radius = _track_radius_m(rig, scan["steps"])
    records = _recorded_steps(summary, source.results)
    steps = []
    for rec in records:
        i = rec["index"]
        spec = recipe_steps[i] if 0 <= i < len(recipe_steps) else {}
        steps.append(_step_entry(rec, spec, scan["steps"].get(i), radius))
    wear = [{"number": s["number"], "force_n": s["force_n"],
             "sliding_distance_m": s["sliding_distance_m"],
             **{k: _finite(s["figures"].get(k)) for k in WEAR_FIGURES}}
            for s in steps if s["type"] == "wear_test"]
    status = run.get("status")
    started = scan["rows"] > 0
    model = source.model_version or {}
    return {
        "origin": source.origin,
        "generated_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "run": {
            "id": run.get("id"), "status": getattr(status, "value", status),
            "reason": run.get("reason") or summary.get("reason"),
            "rig_name": run.get("rig_name"), "recipe_name": recipe.get("name"),
            "created_at": run.get("created_at"), "started_at": run.get("started_at"),
            "ended_at": run.get("ended_at"), "seed": run.get("seed"),
            "queued_by": run.get("queued_by"), "stopped_by": run.get("stopped_by"),
            "samples": scan["rows"], "samples_lost": run.get("samples_lost"),
            "duration_s": scan["last_t_s"] if started else None,
        },
        "loop_timing": _loop_timing(summary),
        "started": started,
        "failed_before_start": not started and status in (RunStatus.FAILED,
                                                          RunStatus.ABORTED,
                                                          RunStatus.INTERRUPTED),
        "test": _test_section(run.get("test")),
        "conditions": _conditions(recipe_steps or _settings_of(records), radius, scan,
                                  summary),
        "steps": steps,
        "wear": wear,
        "temperatures": {name: scan["temperatures"][name] for name in TEMPERATURE_COLUMNS},
        "stribeck": _stribeck(source.results, summary, steps, recipe_steps),
        "recipe": {"name": recipe.get("name"), "controller": recipe.get("controller") or {},
                   "steps": [{"number": i + 1, "type": s.get("type"),
                              "parameters": {k: v for k, v in s.items() if k != "type"}}
                             for i, s in enumerate(recipe_steps)]},
        "tuning": summary.get("tuning") or run.get("tuning_snapshot") or {},
        "model": {"version_id": run.get("model_version_id"),
                  "source": summary.get("model_source"),
                  "created_at": model.get("created_at")},
        "software": {"name": SOFTWARE, "version": software_version()},
        "series": scan["series"] if started else {},
    }

"""The report of a one-hour run: HTML and PDF, each from the stored run (content built
from the trace, plots drawn, page or PDF rendered), as `GET /api/runs/{id}/report.html`
and `.pdf` make them.

A synthetic one-hour run (1.8 million rows at 2 ms, every trace column; a wear test of an
hour with its figures and a Stribeck curve) is stored in a SQLite database once; each
report is then made `--repeat` times after a warm-up (matplotlib, reportlab and the fonts
loaded, as in a console that has made one report). Prints the best and median seconds of
each, and how many rows the content scan read per second.

Target (issue 12): each of the HTML and the PDF of a one-hour run ready in < 3 s.

    .venv/bin/python benchmarks/bench_report.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from tribo.controller.sim.rig_file import load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.report.content import build_content, from_store
from tribo.server.report.html import render_html
from tribo.server.report.pdf import render_pdf
from tribo.server.storage import Store

HOUR_ROWS = 1_800_000
BLOCK_ROWS = 500  # the recorder's block
COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}
RECIPE = {"name": "wear-1h", "steps": [
    {"type": "touchdown", "force_n": 100},
    {"type": "wear_test", "force_n": 100, "rpm": 60, "duration_s": 3590},
    {"type": "lift_off"}]}


def _rows(start: int, n: int, rng: np.random.Generator) -> np.ndarray:
    k = np.arange(start, start + n)
    t = k * 0.002
    rows = np.zeros((n, len(TRACE_COLUMNS)))
    rows[:, COL["t_s"]] = t
    rows[:, COL["step"]] = np.where(t < 5.0, 0, np.where(t < 3595.0, 1, 2))
    rows[:, COL["normal_force_n"]] = 100 + rng.normal(0, 0.5, n)
    rows[:, COL["normal_force_ref_n"]] = 100
    rows[:, COL["tangential_force_n"]] = 35 + rng.normal(0, 0.5, n)
    rows[:, COL["friction_coefficient"]] = rows[:, COL["tangential_force_n"]] / 100
    rows[:, COL["disk_speed_rpm"]] = 60 + rng.normal(0, 0.1, n)
    rows[:, COL["disk_angle_deg"]] = (t * 360) % 360
    rows[:, COL["sliding_speed_m_s"]] = 0.6283
    rows[:, COL["sliding_distance_m"]] = 0.6283 * t
    rows[:, COL["specimen_temp_c"]] = 23 + 20 * (1 - np.exp(-t / 120))
    rows[:, COL["disk_temp_c"]] = 23 + 5 * (1 - np.exp(-t / 900))
    rows[:, COL["load_cell_temp_c"]] = 23 + 4 * (1 - np.exp(-t / 600))
    return rows


def make_run(store: Store) -> int:
    rig = load_rig(None).model_dump(mode="json")
    run = store.create_run(RECIPE, rig, seed=0)
    store.set_status(run["id"], "running")
    rng = np.random.default_rng(1)
    batch = 100 * BLOCK_ROWS
    for start in range(0, HOUR_ROWS, batch):
        rows = _rows(start, min(batch, HOUR_ROWS - start), rng)
        store.append_trace_blocks(run["id"], [
            (start // BLOCK_ROWS + i, rows[i * BLOCK_ROWS:(i + 1) * BLOCK_ROWS])
            for i in range(rows.shape[0] // BLOCK_ROWS)])
    steps = [{"index": 0, "type": "touchdown", "start_s": 0.0, "end_s": 5.0, "figures": {}},
             {"index": 1, "type": "wear_test", "start_s": 5.0, "end_s": 3595.0, "figures": {
                 "wear_depth_um": 8.0, "wear_volume_mm3": 0.226,
                 "specific_wear_rate_mm3_per_n_m": 1e-5, "mu_mean": 0.35, "mu_std": 0.005,
                 "sliding_distance_m": 2255.6}},
             {"index": 2, "type": "lift_off", "start_s": 3595.0, "end_s": 3600.0,
              "figures": {}}]
    speed = np.linspace(0.005, 1.0, 200)
    points = {"sliding_speed_m_s": speed.tolist(),
              "friction_coefficient": (0.35 + 0.1 * np.exp(-speed / 0.05)).tolist()}
    fit = {"mu_static": 0.45, "mu_coulomb": 0.35, "stribeck_speed_m_s": 0.05,
           "exponent": 1.0, "mu_viscous_s_per_m": 0.0, "rms_residual": 1e-4}
    store.set_results(run["id"], steps, points, fit)
    store.set_status(run["id"], "completed", summary={"steps": steps, "samples": HOUR_ROWS,
                                                      "duration_s": 3600.0})
    return run["id"]


def _time(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"machine: {os.cpu_count()} CPUs, load average {load} (1, 5, 15 min)")
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(f"sqlite:///{Path(tmp) / 'tribo.db'}", rig_name="bench")
        store.upgrade()
        t0 = time.perf_counter()
        run_id = make_run(store)
        print(f"stored a one-hour run ({HOUR_ROWS} rows) in {time.perf_counter() - t0:.1f} s")

        def content() -> dict:
            return build_content(from_store(store, run_id))

        render_pdf(render_html(content()) and content())  # warm-up: imports, fonts
        scans = _time(content, args.repeat)
        html = _time(lambda: render_html(content()), args.repeat)
        pdf = _time(lambda: render_pdf(content()), args.repeat)
        for name, times in (("content (scan)", scans), ("report.html", html),
                            ("report.pdf", pdf)):
            print(f"{name:15s} best {min(times):.2f} s, median {statistics.median(times):.2f} s"
                  + (" (target < 3 s)" if name != "content (scan)" else
                     f", {HOUR_ROWS / min(times) / 1e6:.1f} M rows/s"))
        store.close()


if __name__ == "__main__":
    main()

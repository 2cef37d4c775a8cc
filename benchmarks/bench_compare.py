"""Comparing ten one-hour runs (issue 12's figure: drawn in under 1 s in the browser,
decimated on the server).

Ten completed runs of an hour each (1.8 million rows at 2 ms, every trace column, a
Stribeck curve of 300 points with its fit, a test section) are written straight into a
fresh SQLite store with synthetic traces (fast: no simulation), then `tribo serve` is
started on it and:
- GET /api/compare of the ten runs is timed cold (the first look reads each run's
  columns from the store: what a run written by another program costs once) and warm (the
  series is then kept with the run, as the console keeps it for every run that ends on
  it), with the response's size;
- the dashboard's comparison view (#/runs/compare/...) is opened in Debian's Chromium:
  the page's own record (`window.tribo.compare`) gives the fetch time and the draw time
  (from the data's arrival until two animation frames after the charts and the table
  were built, i.e. painted), cold and warm.

    .venv/bin/python benchmarks/bench_compare.py [--runs 10] [--hours 1] [--screenshot FILE]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_server import Server  # a sibling script: `tribo serve` on a free port

from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.storage import Store

FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-quic", "--no-first-run"]
PERIOD_S = 0.002
BLOCK_ROWS = 500
BATCH_BLOCKS = 200
COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}
MATERIALS = ["AISI 52100", "PTFE", "brass CuZn39Pb3", "PA66", "Al2O3", "grey cast iron",
             "bronze CuSn8", "UHMWPE", "WC-Co", "PEEK"]


def synthetic(block: int, rng: np.random.Generator, mu0: float) -> np.ndarray:
    """One block of plausible rows: 200 N, 100 rpm on a 25 mm track, μ settling from
    0.5 to mu0 with noise, temperatures rising towards a plateau."""
    t = (block * BLOCK_ROWS + np.arange(BLOCK_ROWS)) * PERIOD_S
    rows = np.zeros((BLOCK_ROWS, len(TRACE_COLUMNS)))
    rows[:, COL["t_s"]] = t
    rows[:, COL["step"]] = 1
    rows[:, COL["normal_force_n"]] = 200 + rng.normal(0, 0.5, BLOCK_ROWS)
    rows[:, COL["normal_force_ref_n"]] = 200
    mu = mu0 + (0.5 - mu0) * np.exp(-t / 120) + rng.normal(0, 0.01, BLOCK_ROWS)
    rows[:, COL["friction_coefficient"]] = mu
    rows[:, COL["tangential_force_n"]] = mu * 200
    rows[:, COL["disk_speed_rpm"]] = 100
    rows[:, COL["disk_speed_ref_rpm"]] = 100
    rows[:, COL["sliding_speed_m_s"]] = 0.2618
    rows[:, COL["sliding_distance_m"]] = 0.2618 * t
    for k, name in enumerate(("specimen_temp_c", "disk_temp_c", "load_cell_temp_c")):
        rise = (40, 25, 3)[k] * (1 - np.exp(-t / 600))
        rows[:, COL[name]] = 22 + rise + rng.normal(0, 0.05, BLOCK_ROWS)
    return rows


def make_runs(url: str, n_runs: int, hours: float) -> list[int]:
    store = Store(url)
    store.upgrade()
    blocks = round(hours * 3600 / (BLOCK_ROWS * PERIOD_S))
    ids = []
    for i in range(n_runs):
        rng = np.random.default_rng(i)
        mu0 = 0.3 + 0.03 * i
        test = {"specimen": {"material": MATERIALS[i % len(MATERIALS)], "id": f"P-{i + 1}"},
                "counterface": {"material": "AISI 52100", "id": f"D-{i + 1}"},
                "lubricant": "dry", "tags": ["bench"]}
        recipe = {"name": f"hour-{i + 1}", "steps": [
            {"type": "touchdown", "force_n": 200},
            {"type": "disk_speed", "rpm": 100, "duration_s": hours * 3600}]}
        run_id = store.create_run(recipe, {}, seed=i, test=test)["id"]
        store.set_status(run_id, "running")
        batch = []
        for b in range(blocks):
            batch.append((b, synthetic(b, rng, mu0)))
            if len(batch) == BATCH_BLOCKS:
                store.append_trace_blocks(run_id, batch)
                batch = []
        if batch:
            store.append_trace_blocks(run_id, batch)
        v = np.linspace(0.001, 0.5, 300)
        fit = {"mu_static": 0.5, "mu_coulomb": mu0, "stribeck_speed_m_s": 0.05,
               "exponent": 1.5, "mu_viscous_s_per_m": 0.02, "rms_residual": 0.01}
        mu = fit["mu_coulomb"] + (fit["mu_static"] - fit["mu_coulomb"]) * np.exp(
            -((v / 0.05) ** 1.5)) + 0.02 * v + rng.normal(0, 0.005, v.size)
        figures = [{"index": 1, "type": "disk_speed", "start_s": 0.0, "end_s": hours * 3600,
                    "figures": {"mu_mean": mu0, "mu_std": 0.01}, "error": None}]
        store.set_results(run_id, figures, {"sliding_speed_m_s": v.tolist(),
                                            "friction_coefficient": mu.tolist()}, fit)
        store.set_status(run_id, "completed", summary={
            "status": "completed", "duration_s": blocks * BLOCK_ROWS * PERIOD_S,
            "samples": blocks * BLOCK_ROWS, "steps": figures})
        ids.append(run_id)
        print(f"  run {run_id}: {blocks * BLOCK_ROWS} rows stored", flush=True)
    store.close()
    return ids


def time_api(server: Server, ids: list[int], repeat: int) -> None:
    path = f"/api/compare?ids={','.join(map(str, ids))}"
    t0 = time.perf_counter()
    r = server.get(path, timeout=600)
    cold = time.perf_counter() - t0
    r.raise_for_status()
    warm = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        server.get(path).raise_for_status()
        warm.append(time.perf_counter() - t0)
    body = r.json()
    points = max(len(run["series"]["temperatures"]["t_s"]) for run in body["runs"])
    print(f"GET /api/compare, {len(ids)} runs: cold {cold:.2f} s, warm median "
          f"{statistics.median(warm) * 1000:.0f} ms (of {repeat}); response "
          f"{len(r.content) / 1e6:.2f} MB, at most {points} points a series and run")


def time_page(server: Server, ids: list[int], repeat: int, screenshot: Path | None) -> None:
    from playwright.sync_api import sync_playwright

    route = f"#/runs/compare/{','.join(map(str, ids))}"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"{server.base}/?view3d=0#/runs", wait_until="commit")
        page.wait_for_function("() => window.tribo && window.tribo.ready === true",
                               timeout=60_000)
        runs = []
        for _ in range(repeat):
            page.evaluate("location.hash = '#/runs'")
            page.wait_for_function("() => !document.querySelector('#view-runs').hidden")
            page.evaluate(f"location.hash = '{route}'")
            page.wait_for_function("() => document.querySelector('#view-compare')"
                                   ".dataset.loaded === 'true'", timeout=600_000)
            runs.append(page.evaluate("() => ({fetch: window.tribo.compare.fetchMs, "
                                      "draw: window.tribo.compare.drawMs})"))
        drawn = page.evaluate("() => ['#cmp-stribeck', '#cmp-mu', '#cmp-temp-specimen']"
                              ".map(s => Number(document.querySelector(s).dataset.points))")
        if screenshot:
            page.screenshot(path=str(screenshot), full_page=True)
        browser.close()
    draws = [r["draw"] for r in runs]
    print(f"comparison view, {len(ids)} runs: draw {draws[0]:.0f} ms cold, median "
          f"{statistics.median(draws):.0f} ms, max {max(draws):.0f} ms (of {repeat}); fetch "
          f"{runs[0]['fetch']:.0f} ms cold, {statistics.median(r['fetch'] for r in runs):.0f} "
          f"ms median; points drawn: Stribeck {drawn[0]}, μ-distance {drawn[1]}, "
          f"specimen temperature {drawn[2]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--screenshot", type=Path, default=None)
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'tribo.db'}"
        t0 = time.perf_counter()
        ids = make_runs(url, args.runs, args.hours)
        print(f"{args.runs} runs of {args.hours:g} h stored in {time.perf_counter() - t0:.0f} s")
        server = Server(url, "fast")
        try:
            time_api(server, ids, args.repeat)
            if not args.no_browser:
                time_page(server, ids, args.repeat, args.screenshot)
        finally:
            server.proc.terminate()
            server.proc.wait(timeout=30)


if __name__ == "__main__":
    main()

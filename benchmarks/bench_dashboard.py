"""The dashboard open in headless Chromium during a real-time run (issue 4's figures).

Two runs of the same recipe on one server in real-time pace, first with no page open,
then with the dashboard (live charts and the embedded 3D view) open in Debian's Chromium:
- latency from a sample's time to its arrival in the page (p50/p95/max over every sample),
  from the page's own record (`tribo.stats.arrivals`): each frame is dated by its
  `newest_wall_s` (the ring's wall time of its newest row, read before the rows) and
  taken on arrival by the page's stream worker; its row i is (rows - 1 - i) wall periods
  older. Also: the same when the main thread took the rows into the charts' buffers
  ("handed"), and the age of the newest sample at each redraw ("drawn"), with the
  redraw rate;
- the server process's CPU (streaming, 3D view, recorder; the control loop is its own
  process), in % of one core, from /proc;
- the control loop's timing figures in both runs (over the run only: the page is opened
  between the two, and its loading is not part of the comparison).

    .venv/bin/python benchmarks/bench_dashboard.py [--seconds 30] [--no-3d]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bench_server import Server, recipe  # a sibling script: the same server and recipe

FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-quic", "--no-first-run"]
# the page's records after the given seqs (frames and redraws are numbered 1, 2, ...)
NEW_RECORDS = """([frame, redraw]) => ({
  arrivals: window.tribo.stats.arrivals.filter((a) => a.seq > frame),
  drawn: window.tribo.stats.drawn.filter((d) => d.seq > redraw),
})"""
WINDOW_S = 10.0  # the loop's rolling statistics window (STATS_WINDOW periods)


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def loop_timing(server: Server) -> dict:
    return server.get("/api/rig").json()["loop_timing"]


def run_once(server: Server, seconds: float,
             during: Callable[[], None] = lambda: None) -> tuple[float, dict]:
    """Queue a run, wait for it (calling `during` every 0.5 s). Returns the server's CPU %
    of one core over the run and the loop's timing over the run: deadlines missed and
    periods run from the start to the end of the run (to a second: the loop reports once a
    second), the worst p99 and max of the loop's rolling 10 s window, read every 5 s from
    10 s into the run (so that the window holds nothing from before the run; a run shorter
    than that gets the end's figures only)."""
    while "missed" not in (first := loop_timing(server)):  # the loop's first report
        time.sleep(0.2)
    run = server.post("/api/runs", {"recipe": recipe(seconds)}).json()
    while server.get(f"/api/runs/{run['id']}").json()["status"] == "queued":
        time.sleep(0.05)
    pid = server.proc.pid
    c0, t0 = cpu_seconds(pid), time.monotonic()
    snapshots = []
    while server.get(f"/api/runs/{run['id']}").json()["status"] == "running":
        during()
        if time.monotonic() - t0 >= WINDOW_S + 5.0 * len(snapshots):
            snapshots.append(loop_timing(server))
        time.sleep(0.5)
    cpu = (cpu_seconds(pid) - c0) / (time.monotonic() - t0) * 100
    during()
    last = loop_timing(server)
    snapshots.append(last)
    timing = {key: max(t[key] for t in snapshots)
              for key in ("p50_ms", "p99_ms", "max_ms", "work_p99_ms", "work_max_ms")}
    timing |= {"missed": last["missed"] - first["missed"],
               "periods": last["periods"] - first["periods"], "fifo": last["fifo"]}
    return cpu, timing


class PageRecord:
    """The page's frames and redraws, fetched in pieces (the page keeps only the last 2000):
    by their seq numbers, so none is missed or counted twice; `lost` counts those the page
    had dropped before they were fetched."""

    def __init__(self, page) -> None:
        self.page = page
        self.arrivals: list[dict] = []
        self.drawn: list[dict] = []
        self.lost = 0
        self.seqs = page.evaluate("[window.tribo.stats.frames, window.tribo.stats.redraws]")

    def fetch(self) -> None:
        new = self.page.evaluate(NEW_RECORDS, self.seqs)
        for i, (key, records) in enumerate((("arrivals", self.arrivals),
                                            ("drawn", self.drawn))):
            got = new[key]
            if got:
                self.lost += got[0]["seq"] - self.seqs[i] - 1
                self.seqs[i] = got[-1]["seq"]
                records += got

    def per_sample(self, key: str, wall_period_s: float) -> np.ndarray:
        """Latency (ms) of every sample: a frame's row i is (rows - 1 - i) periods older."""
        out = [a[key] + k * wall_period_s * 1e3 for a in self.arrivals
               if a[key] is not None for k in range(a["rows"])]
        return np.array(out)


def quantiles(ms: np.ndarray) -> str:
    if not len(ms):
        return "no samples"
    return (f"p50 {np.percentile(ms, 50):.1f} ms, p95 {np.percentile(ms, 95):.1f} ms, "
            f"max {ms.max():.1f} ms")


def verdict(ms: np.ndarray, target_ms: float = 150.0) -> str:
    return "met" if len(ms) and np.percentile(ms, 95) < target_ms else "NOT met"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--no-3d", action="store_true", help="open the page with the 3D view "
                        "hidden (?view3d=0), to tell its cost from the charts'")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        server = Server(f"sqlite:///{tmp}/b.db", "realtime")
        try:
            cpu_without, timing_without = run_once(server, args.seconds)
            missed_idle = loop_timing(server)["missed"]
            # the browser may use both cores: SCHED_FIFO keeps the loop ahead of it, and
            # confining it to the server's core doubled its latency (measured)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
                page = browser.new_page(viewport={"width": 1920, "height": 1080})
                page.goto(server.base + ("/?view3d=0" if args.no_3d else "/"))
                page.wait_for_function("() => window.tribo && window.tribo.stats.wall_period_s")
                time.sleep(3.0)  # page, charts and the 3D view up
                missed_loading = loop_timing(server)["missed"] - missed_idle
                record = PageRecord(page)
                cpu_with, timing_with = run_once(server, args.seconds, record.fetch)
                wall_period_s = page.evaluate("window.tribo.stats.wall_period_s")
                clients = server.get("/api/rig-view").json().get("clients")
                browser.close()
        finally:
            server.close()
    arrival = record.per_sample("newest_ms", wall_period_s)
    handed = record.per_sample("handed_ms", wall_period_s)
    drawn = np.array([d["age_ms"] for d in record.drawn])
    span_s = (record.drawn[-1]["perf_ms"] - record.drawn[0]["perf_ms"]) / 1e3 if len(
        record.drawn) > 1 else float("nan")
    print(f"dashboard open (1920x1080, 3D view clients: {clients}), {args.seconds:g} s "
          "real-time run:")
    print(f"  latency sample -> page (its stream worker): {len(arrival)} samples in "
          f"{len(record.arrivals)} frames ({record.lost} records lost), {quantiles(arrival)}"
          f" (target p95 < 150 ms: {verdict(arrival)})")
    print(f"  latency sample -> charts' buffers (main thread): {quantiles(handed)} "
          f"(against the same target: {verdict(handed)})")
    print(f"  newest sample's age at each redraw: {len(drawn)} redraws "
          f"({len(drawn) / span_s:.1f}/s), {quantiles(drawn)}")
    print(f"  server process CPU: {cpu_without:.1f} % of a core without the page, "
          f"{cpu_with:.1f} % with it (target < 25 %)")
    print(f"  deadlines missed while the page loaded (between the runs): {missed_loading}")
    for name, t in (("without page", timing_without), ("with page", timing_with)):
        print(f"  loop timing {name:12s}: p50 {t.get('p50_ms', float('nan')):.3f} ms, p99 "
              f"{t.get('p99_ms', float('nan')):.3f} ms, max {t.get('max_ms', float('nan')):.3f}"
              f" ms, missed {t.get('missed')} of {t.get('periods')}, fifo {t.get('fifo')}; "
              f"work per period p99 {t['work_p99_ms']:.3f} ms, max {t['work_max_ms']:.3f} ms")


if __name__ == "__main__":
    main()

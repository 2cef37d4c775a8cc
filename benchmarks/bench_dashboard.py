"""The dashboard open in headless Chromium during a real-time run (issue 4's figures).

Two runs of the same recipe on one server in real-time pace, first with no page open,
then with the dashboard (live charts and the embedded 3D view) open in Debian's Chromium:
- latency from a sample's time to its arrival in the page (p50/p95/max), measured by a
  WebSocket wrapper injected into the page: every row is dated from the frame's
  `newest_wall_s` (the ring's wall time of its newest row) and its seq;
- the server process's CPU (streaming, 3D view, recorder; the control loop is its own
  process), in % of one core, from /proc;
- the control loop's timing figures in both runs.

    .venv/bin/python benchmarks/bench_dashboard.py [--seconds 30]
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRIBO = Path(sys.executable).with_name("tribo")
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-quic", "--no-first-run"]
LATENCY_PROBE = """
(() => {
  const Native = window.WebSocket;
  window.__latency = [];
  window.WebSocket = function (url, protocols) {
    const ws = protocols === undefined ? new Native(url) : new Native(url, protocols);
    if (String(url).includes('/ws/live')) {
      let wallPeriod = null;
      ws.addEventListener('message', (ev) => {
        const now = Date.now() / 1000;
        const msg = JSON.parse(ev.data);
        if (msg.type === 'hello') wallPeriod = msg.wall_period_s;
        if (msg.type !== 'samples' || !wallPeriod) return;
        const n = msg.rows.length;
        for (let i = 0; i < n; i++) {
          const age = (n - 1 - i) * wallPeriod;  // rows of a frame are consecutive
          window.__latency.push(now - (msg.newest_wall_s - age));
        }
      });
    }
    return ws;
  };
  window.WebSocket.prototype = Native.prototype;
  Object.assign(window.WebSocket, Native);
})();
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def recipe(seconds: float) -> dict:
    return {"name": f"dash-{seconds:g}s", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "disk_speed", "rpm": 100, "duration_s": seconds - 1.5},
        {"type": "lift_off"}]}


def run_once(base: str, pid: int, seconds: float) -> tuple[float, dict]:
    """Queue a run, wait for it; the server's CPU % of one core over the run, loop timing."""
    run = httpx.post(f"{base}/api/runs", json={"recipe": recipe(seconds)}, timeout=10).json()
    while httpx.get(f"{base}/api/runs/{run['id']}", timeout=10).json()["status"] == "queued":
        time.sleep(0.05)
    c0, t0 = cpu_seconds(pid), time.monotonic()
    while httpx.get(f"{base}/api/runs/{run['id']}", timeout=10).json()["status"] == "running":
        time.sleep(0.5)
    cpu = (cpu_seconds(pid) - c0) / (time.monotonic() - t0) * 100
    return cpu, httpx.get(f"{base}/api/rig", timeout=10).json()["loop_timing"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--no-3d", action="store_true", help="open the page with the 3D view "
                        "hidden (?view3d=0), to tell its cost from the charts'")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        base = f"http://127.0.0.1:{port}"
        server = subprocess.Popen([str(TRIBO), "serve", "--db", f"sqlite:///{tmp}/b.db",
                                   "--port", str(port)], stdout=subprocess.DEVNULL)
        try:
            for _ in range(600):
                try:
                    httpx.get(f"{base}/api/health", timeout=1)
                    break
                except httpx.HTTPError:
                    time.sleep(0.1)
            cpu_without, timing_without = run_once(base, server.pid, args.seconds)
            # the browser may use both cores: SCHED_FIFO keeps the loop ahead of it, and
            # confining it to the server's core doubled its latency (measured)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
                page = browser.new_page(viewport={"width": 1920, "height": 1080})
                page.add_init_script(LATENCY_PROBE)
                page.goto(base + ("/?view3d=0" if args.no_3d else "/"))
                time.sleep(3.0)  # page, charts and the 3D view up
                page.evaluate("window.__latency.length = 0")
                cpu_with, timing_with = run_once(base, server.pid, args.seconds)
                latency = np.array(page.evaluate("window.__latency"))
                clients = httpx.get(f"{base}/api/rig-view", timeout=10).json().get("clients")
                browser.close()
        finally:
            server.terminate()
            server.wait(timeout=30)
    ms = latency * 1e3
    print(f"dashboard open (1920x1080, 3D view clients: {clients}), {args.seconds:g} s "
          "real-time run:")
    print(f"  latency sample -> page: {len(ms)} samples, p50 {np.percentile(ms, 50):.1f} ms, "
          f"p95 {np.percentile(ms, 95):.1f} ms, max {ms.max():.1f} ms (target p95 < 150 ms)")
    print(f"  server process CPU: {cpu_without:.1f} % of a core without the page, "
          f"{cpu_with:.1f} % with it (target < 25 %)")
    for name, t in (("without page", timing_without), ("with page", timing_with)):
        print(f"  loop timing {name:12s}: p50 {t.get('p50_ms', float('nan')):.3f} ms, p99 "
              f"{t.get('p99_ms', float('nan')):.3f} ms, max {t.get('max_ms', float('nan')):.3f}"
              f" ms, missed {t.get('missed')} of {t.get('periods')}, fifo {t.get('fifo')}")


if __name__ == "__main__":
    main()

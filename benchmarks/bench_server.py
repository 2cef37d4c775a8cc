"""The console server end to end (issue 3's performance figures), all in one run:

1. real-time pace, a 60 s run with a live WebSocket client attached and the recorder
   writing: loop period p50/p99/max, missed deadlines, SCHED_FIFO or not, samples lost
   (recorder: stored rows against the run's samples; live client: rows received, skipped);
2. `fast` pace end to end (loop + recorder + database): simulated s per wall s;
3. trace.csv of a one-hour run (1.8 M rows) streamed by the server, against
   pandas.DataFrame.to_csv writing the same rows, and the server's memory while streaming.

Needs pandas for part 3 only (`.venv/bin/pip install pandas`; not a project dependency).

    .venv/bin/python benchmarks/bench_server.py [--seconds 60] [--skip-realtime]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from websockets.sync.client import connect

from controller.engine import TRACE_COLUMNS
from server.storage import Store

TRIBO = Path(sys.executable).with_name("tribo")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, db: str, pace: str) -> None:
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.proc = subprocess.Popen([str(TRIBO), "serve", "--db", db, "--port", str(self.port),
                                      "--pace", pace], stdout=subprocess.DEVNULL)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            try:
                httpx.get(f"{self.base}/api/health", timeout=1)
                return
            except httpx.HTTPError:
                time.sleep(0.1)
        raise RuntimeError("server did not start")

    def get(self, path: str, **kw):
        return httpx.get(self.base + path, timeout=30, **kw)

    def post(self, path: str, body: dict):
        return httpx.post(self.base + path, json=body, timeout=30)

    def wait_done(self, run_id: int) -> dict:
        while True:
            run = self.get(f"/api/runs/{run_id}").json()
            if run["status"] not in ("queued", "running"):
                return run
            time.sleep(0.05)

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=30)


def recipe(seconds: float) -> dict:
    return {"name": f"bench-{seconds:g}s", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "disk_speed", "rpm": 100, "duration_s": seconds - 1.5},
        {"type": "lift_off"}]}


def realtime(tmp: Path, seconds: float) -> None:
    server = Server(f"sqlite:///{tmp / 'rt.db'}", "realtime")
    try:
        received = {"rows": 0, "skipped": 0}
        stop = threading.Event()
        ws_url = f"ws://127.0.0.1:{server.port}/ws/live"
        run_id_box: list[int] = []

        def client() -> None:
            with connect(ws_url, max_size=None) as ws:
                while not stop.is_set():
                    try:
                        msg = json.loads(ws.recv(timeout=0.5))
                    except TimeoutError:
                        continue
                    if msg["type"] == "samples" and run_id_box:
                        received["rows"] += sum(1 for r in msg["rows"] if r[0] == run_id_box[0])
                        received["skipped"] += msg["skipped"]

        t = threading.Thread(target=client, daemon=True)
        t.start()
        time.sleep(1.0)
        run = server.post("/api/runs", {"recipe": recipe(seconds)}).json()
        run_id_box.append(run["id"])
        worst: dict = {}
        while True:
            state = server.get(f"/api/runs/{run['id']}").json()["status"]
            timing = server.get("/api/rig").json()["loop_timing"]
            if timing and timing.get("p99_ms", 0) >= worst.get("p99_ms", 0):
                worst = timing
            if state not in ("queued", "running"):
                break
            time.sleep(1.0)
        time.sleep(0.5)
        stop.set()
        t.join(timeout=5)
        final = server.get("/api/rig").json()["loop_timing"]
        done = server.get(f"/api/runs/{run['id']}").json()
        rows = len(server.get(f"/api/runs/{run['id']}/trace.csv").text.splitlines()) - 1
        samples = done["summary"]["samples"] if done.get("summary") else None
        print(f"1. real time, {seconds:g} s run, live client attached, recorder writing")
        print(f"   loop period (worst rolling window): p50 {worst.get('p50_ms', float('nan')):.3f}"
              f" ms, p99 {worst.get('p99_ms', float('nan')):.3f} ms, max "
              f"{worst.get('max_ms', float('nan')):.3f} ms")
        print(f"   missed deadlines {final.get('missed')} of {final.get('periods')} periods; "
              f"SCHED_FIFO {'on' if final.get('fifo') else 'off'}")
        print(f"   recorder: {rows} rows stored of {samples} samples "
              f"({(samples or 0) - rows} lost); live client: {received['rows']} rows, "
              f"{received['skipped']} skipped")
    finally:
        server.close()


def fast(tmp: Path, seconds: float) -> None:
    server = Server(f"sqlite:///{tmp / 'fast.db'}", "fast")
    try:
        t0 = time.perf_counter()
        run = server.post("/api/runs", {"recipe": recipe(seconds)}).json()
        done = server.wait_done(run["id"])
        wall = time.perf_counter() - t0
        sim = done["summary"]["duration_s"]
        rows = len(server.get(f"/api/runs/{run['id']}/trace.csv").text.splitlines()) - 1
        print(f"2. fast pace end to end: {sim:.1f} s simulated in {wall:.2f} s wall = "
              f"{sim / wall:.0f}x real time ({rows} rows stored, {done['summary']['samples']} "
              "samples)")
    finally:
        server.close()


def stream_hour(tmp: Path) -> None:
    db = f"sqlite:///{tmp / 'hour.db'}"
    store = Store(db)
    store.upgrade()
    run = store.create_run({"name": "hour", "steps": []}, {}, 0)
    rng = np.random.default_rng(0)
    n_cols = len(TRACE_COLUMNS)
    block = rng.standard_normal((500, n_cols)) * 100
    for i in range(3600):
        block[:, 0] = (np.arange(500) + 500 * i) * 0.002
        block[:, 1] = 1
        store.append_trace_block(run["id"], i, float(block[0, 0]), block)
    store.set_status(run["id"], "running")
    store.set_status(run["id"], "completed")
    store.close()
    server = Server(db, "realtime")
    try:
        rss = [server.rss_mb()]
        done = threading.Event()

        def sample_rss() -> None:
            while not done.is_set():
                rss.append(server.rss_mb())
                time.sleep(0.1)

        threading.Thread(target=sample_rss, daemon=True).start()
        t0 = time.perf_counter()
        n_bytes = 0
        lines = 0
        with httpx.stream("GET", f"{server.base}/api/runs/{run['id']}/trace.csv",
                          timeout=600) as r:
            for chunk in r.iter_bytes():
                n_bytes += len(chunk)
                lines += chunk.count(b"\n")
        server_s = time.perf_counter() - t0
        done.set()
        rows = lines - 1
    finally:
        server.close()
    import pandas as pd

    data = np.concatenate([block] * 1)  # shape only; rebuild the same 1.8 M rows
    data = np.tile(block, (3600, 1))
    data[:, 0] = np.arange(len(data)) * 0.002
    frame = pd.DataFrame(data.astype(np.float32).astype(np.float64), columns=TRACE_COLUMNS)
    t0 = time.perf_counter()
    frame.to_csv(tmp / "pandas.csv", index=False, float_format="%.6g")
    pandas_s = time.perf_counter() - t0
    print(f"3. trace.csv of a one-hour run: {rows} rows, {n_bytes / 1e6:.0f} MB")
    print(f"   server streamed it in {server_s:.2f} s ({rows / server_s / 1e3:.0f} k rows/s); "
          f"pandas.DataFrame.to_csv wrote it in {pandas_s:.2f} s; ratio pandas/server "
          f"{pandas_s / server_s:.2f} (>= 1 means the server is as fast or faster)")
    print(f"   server memory: {rss[0]:.0f} MB before, {max(rss):.0f} MB peak while streaming")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--skip-realtime", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_realtime:
            realtime(Path(tmp), args.seconds)
        fast(Path(tmp), args.seconds)
        stream_hour(Path(tmp))
    os.sync()


if __name__ == "__main__":
    main()

"""The console server end to end (issue 3's performance figures), all in one run:

1. real-time pace, a 60 s run with a live WebSocket client attached and the recorder
   writing: loop period p50/p99/max, missed deadlines, SCHED_FIFO or not, samples lost
   (recorder: stored rows against the run's samples; live client: rows received, skipped);
2. `fast` pace end to end (loop + recorder + database), a 1000 s recipe queued through the
   REST API and run to completion, repeated: simulated s per wall s from the POST to the
   run's "completed", trace.csv rows against the run's samples, samples_lost (target:
   every sample stored, >= 50x real time);
3. trace.csv of a one-hour run (1.8 M rows) streamed by the server, against
   pandas.DataFrame.to_csv writing the same rows, and the server's memory while streaming.

Part 3 compares with pandas when it is installed (`.venv/bin/pip install pandas`; not a
project dependency).

    .venv/bin/python benchmarks/bench_server.py [--seconds 60] [--fast-seconds 1000]
        [--repeat 3] [--skip-realtime] [--skip-fast] [--skip-stream]

The machine may be loaded by other work: each figure is given as the median and range of
the repeats, with the load average and the other tribo processes seen at the start.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from websockets.sync.client import connect

from tribo.controller.engine import TRACE_COLUMNS
from tribo.controller.model import RigModel
from tribo.controller.sim import SimulatedRigIO
from tribo.server.storage import Store

TRIBO = Path(sys.executable).with_name("tribo")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def machine_load(exclude: set[int] = frozenset()) -> str:
    """The load average, the other tribo processes running (the machine is shared), and the
    real-time (SCHED_FIFO/RR) tasks not in `exclude`, with their CPU: another console's
    control loop spinning on the CPU our loop claims delays every period of ours."""
    load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    others = 0
    rt = []
    me = os.getpid()
    for proc in Path("/proc").glob("[0-9]*"):
        pid = int(proc.name)
        if pid == me or pid in exclude:
            continue
        try:
            cmd = (proc / "cmdline").read_bytes()
            fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if b"tribo" in cmd or b"spawn_main" in cmd:
            others += 1
        if cmd and int(fields[38]) in (1, 2):  # a process (not a kernel thread) SCHED_FIFO/RR
            rt.append(f"pid {pid} on cpu {fields[36]}")
    return (f"load average {load}, {others} other tribo/worker processes running; "
            f"real-time tasks: {', '.join(rt) if rt else 'none'}")


class ProcStats:
    """CPU time and time spent runnable but waiting for a CPU (/proc/PID/task/*/schedstat:
    the scheduler's own figures, all threads) of some processes, and the CPU time the VM's
    host stole, between creation and `stop`: tells a server that is slow from a server
    that is starved by other work."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self.t0 = time.monotonic()
        self.s0 = {name: self._read(pid) for name, pid in pids.items()}
        self.steal0 = self._steal()
        self.figures: dict[str, tuple[float, float]] = {}
        self.steal = float("nan")
        self.wall = float("nan")

    @staticmethod
    def _steal() -> float:
        """CPU seconds the VM's host took from this machine's CPUs (/proc/stat), all CPUs."""
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0

    @staticmethod
    def _read(pid: int) -> tuple[int, int]:
        cpu = wait = 0
        for stat in Path(f"/proc/{pid}/task").glob("*/schedstat"):
            try:
                run_ns, wait_ns, _ = stat.read_text().split()
            except (OSError, ValueError):
                continue
            cpu += int(run_ns)
            wait += int(wait_ns)
        return cpu, wait

    def stop(self) -> ProcStats:
        self.wall = time.monotonic() - self.t0
        self.steal = self._steal() - self.steal0
        for name, pid in self.pids.items():
            c1, w1 = self._read(pid)
            c0, w0 = self.s0[name]
            self.figures[name] = ((c1 - c0) * 1e-9, (w1 - w0) * 1e-9)
        return self

    def text(self) -> str:
        """'name CPU x % of a core, waited for a CPU y %' (of the wall time), each."""
        return "; ".join([f"{name} CPU {cpu / self.wall * 100:.0f} %, waited for a CPU "
                          f"{wait / self.wall * 100:.0f} %"
                          for name, (cpu, wait) in self.figures.items()]
                         + [f"host steal {self.steal / self.wall * 100:.0f} % of a CPU"])


def median_range(values: list[float], fmt: str = "{:.1f}") -> str:
    """'median (min to max, n=N)' of repeated measurements."""
    if not values:
        return "no values"
    med = statistics.median(values)
    if len(values) == 1:
        return fmt.format(med)
    return (f"{fmt.format(med)} (range {fmt.format(min(values))} to {fmt.format(max(values))},"
            f" n={len(values)})")


class Server:
    def __init__(self, db: str, pace: str, log: Path | None = None) -> None:
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.log = log
        stderr = open(log, "wb") if log is not None else None  # noqa: SIM115
        self.proc = subprocess.Popen([str(TRIBO), "serve", "--db", db, "--port", str(self.port),
                                      "--pace", pace], stdout=subprocess.DEVNULL, stderr=stderr)
        if stderr is not None:
            stderr.close()
        self.http = httpx.Client(base_url=self.base, timeout=60)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}")
            try:
                self.http.get("/api/health", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        else:
            raise RuntimeError("server did not start")
        while "missed" not in self.get("/api/rig").json()["loop_timing"]:  # loop reporting
            time.sleep(0.1)

    def get(self, path: str, **kw):
        return self.http.get(path, **kw)

    def post(self, path: str, body: dict | None = None):
        return self.http.post(path, json=body)

    def trace_rows(self, run_id: int) -> int:
        """Data rows of the run's trace.csv (streamed, the header line not counted)."""
        lines = 0
        with self.http.stream("GET", f"/api/runs/{run_id}/trace.csv", timeout=600) as r:
            r.raise_for_status()
            for chunk in r.iter_bytes():
                lines += chunk.count(b"\n")
        return lines - 1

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
        self.http.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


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


FAST_TARGET_X = 50.0
REFERENCE_S = 100.0  # simulated seconds of the engine-alone reference


def engine_alone_x(seconds: float = REFERENCE_S) -> float:
    """The engine alone on the same recipe in this process (no loop, ring, recorder or
    database), as fast as it goes: simulated s per wall s at this moment of the machine's
    load. The server's end-to-end speed over this one is the server's own share."""
    from tribo.controller.engine import Engine
    from tribo.controller.recipe import validate_recipe
    from tribo.controller.sim.rig_file import load_rig
    from tribo.server.headless.run import run_to_completion

    rig = load_rig(None)
    engine = Engine(SimulatedRigIO(rig), RigModel.build(rig))
    t0 = time.perf_counter()
    run_to_completion(engine, validate_recipe(recipe(seconds), rig))
    return engine.k * engine.period_s / (time.perf_counter() - t0)


def fast(tmp: Path, seconds: float, repeat: int) -> bool:
    """Target 1: a `seconds` recipe in fast pace, queued through the API, run to completion,
    `repeat` times on one server (the first run compiles nothing: the control process warms
    its kernels before its first period). Returns whether the target was met every time."""
    server = Server(f"sqlite:///{tmp / 'fast.db'}", "fast", tmp / "fast-server.log")
    xs: list[float] = []
    walls: list[float] = []
    ratios: list[float] = []
    ok = True
    lines = []
    engine_alone_x(5.0)  # imports and kernels loaded
    try:
        control_pid = server.get("/api/health").json()["control_process_pid"]
        for i in range(repeat):
            reference = engine_alone_x()
            before = server.get("/api/rig").json()["loop_timing"]
            stats = ProcStats({"server": server.proc.pid, "control process": control_pid})
            t0 = time.perf_counter()
            r = server.post("/api/runs", {"recipe": recipe(seconds), "seed": i})
            r.raise_for_status()
            run = r.json()
            done = server.wait_done(run["id"])
            wall = time.perf_counter() - t0
            stats.stop()
            after = server.get("/api/rig").json()["loop_timing"]
            summary = done.get("summary") or {}
            sim = summary.get("duration_s") or float("nan")
            samples = summary.get("samples")
            rows = server.trace_rows(run["id"])
            x = sim / wall
            met = (done["status"] == "completed" and rows == samples
                   and done.get("samples_lost") == 0 and x >= FAST_TARGET_X)
            ok &= met
            xs.append(x)
            walls.append(wall)
            lines.append(f"   run {i + 1}: {done['status']}, {sim:.1f} s simulated in {wall:.2f} s"
                         f" wall = {x:.1f}x real time; trace.csv {rows} rows, summary samples "
                         f"{samples}, samples_lost {done.get('samples_lost')} "
                         f"({'met' if met else 'NOT met'})")
            ratios.append(x / reference)
            lines.append(f"          the engine alone just before, in the benchmark's process: "
                         f"{reference:.0f}x real time; end to end / engine alone "
                         f"{x / reference:.2f}")
            ctl_cpu = stats.figures["control process"][0]
            lines.append(f"          {stats.text()}; the loop waited for the recorder "
                         f"{after['waited'] - before['waited']} times; control CPU per "
                         f"simulated s {ctl_cpu / sim * 1e3:.1f} ms (= {sim / ctl_cpu:.0f}x "
                         "if it had a core of its own)")
    finally:
        server.close()
    print(f"2. fast pace end to end, {seconds:g} s recipe queued via POST /api/runs, to "
          "completed:")
    for line in lines:
        print(line)
    print(f"   speed: {median_range(xs)} x real time, wall {median_range(walls, '{:.2f}')} s, "
          f"end to end / engine alone {median_range(ratios, '{:.2f}')}; "
          f"target every sample stored and >= {FAST_TARGET_X:g}x: "
          f"{'met' if ok else 'NOT met'}")
    return ok


def stream_hour(tmp: Path) -> None:
    db = f"sqlite:///{tmp / 'hour.db'}"
    store = Store(db)
    store.upgrade()
    run = store.create_run({"name": "hour", "steps": []}, {}, 0)
    rng = np.random.default_rng(0)
    n_cols = len(TRACE_COLUMNS)
    block = rng.standard_normal((500, n_cols)) * 100
    for first in range(0, 3600, 60):  # a minute of 1 s blocks per transaction
        blocks = []
        for i in range(first, first + 60):
            block[:, 0] = (np.arange(500) + 500 * i) * 0.002
            block[:, 1] = 1
            blocks.append((i, block.copy()))
        store.append_trace_blocks(run["id"], blocks)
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
    print(f"3. trace.csv of a one-hour run: {rows} rows, {n_bytes / 1e6:.0f} MB")
    print(f"   server streamed it in {server_s:.2f} s ({rows / server_s / 1e3:.0f} k rows/s)")
    print(f"   server memory: {rss[0]:.0f} MB before, {max(rss):.0f} MB peak while streaming")
    try:
        import pandas as pd
    except ImportError:
        print("   (pandas not installed: no pandas.DataFrame.to_csv comparison)")
        return
    data = np.tile(block, (3600, 1))
    data[:, 0] = np.arange(len(data)) * 0.002
    frame = pd.DataFrame(data.astype(np.float32).astype(np.float64), columns=TRACE_COLUMNS)
    t0 = time.perf_counter()
    frame.to_csv(tmp / "pandas.csv", index=False, float_format="%.6g")
    pandas_s = time.perf_counter() - t0
    print(f"   pandas.DataFrame.to_csv wrote it in {pandas_s:.2f} s; ratio pandas/server "
          f"{pandas_s / server_s:.2f} (>= 1 means the server is as fast or faster)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--fast-seconds", type=float, default=1000.0,
                        help="the fast-pace recipe's simulated length, s")
    parser.add_argument("--repeat", type=int, default=3, help="fast-pace runs")
    parser.add_argument("--skip-realtime", action="store_true")
    parser.add_argument("--skip-fast", action="store_true")
    parser.add_argument("--skip-stream", action="store_true")
    args = parser.parse_args()
    print(machine_load())
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_realtime:
            realtime(Path(tmp), args.seconds)
        if not args.skip_fast:
            fast(Path(tmp), args.fast_seconds, args.repeat)
        if not args.skip_stream:
            stream_hour(Path(tmp))
    os.sync()


if __name__ == "__main__":
    main()

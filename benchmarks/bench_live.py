"""Many live clients on `WS /ws/live` during a run (the issue's target 2), in one run:

1. `fast` pace, 30 clients, a 1000 s recipe;
2. real time, 50 clients, a 60 s recipe.

The clients run in separate processes (asyncio + websockets: `--worker`, started by this
script; --client-procs of them), so that the server's figures are the server's; this process polls
`GET /api/health` 10 times a second during the run and reads `GET /api/rig` -> loop_timing.
Printed, over the run only (from the run's "running" to its end):
- `/api/health` latency p50/p95/max (target p95 < 100 ms);
- each client's live samples frames per second (min/median/max over the clients; target
  every client >= 20/s), the rows it was told it skipped, the gaps in its seq numbers
  (real time: 0 expected, every row is sent), the age of a frame's newest row on arrival;
- at real time, the loop's period: p50/p99/max of the rolling 10 s windows that hold
  only periods of the run (the worst of them bounds the run's p99 from above: they cover
  it), missed deadlines and periods counted over the run (target p99 within 0.2 ms of
  2 ms);
- the CPU and the time spent waiting for a CPU of the server, the control process and
  the clients' process (the machine has 2 cores and may be loaded by other work), and the
  load average at the start.

    .venv/bin/python benchmarks/bench_live.py [--fast-clients 30] [--fast-seconds 1000]
        [--rt-clients 50] [--rt-seconds 60] [--repeat 1] [--client-procs 2]
        [--skip-fast] [--skip-realtime]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from bench_server import ProcStats, Server, machine_load, median_range, recipe

HEALTH_HZ = 10.0
HEALTH_TARGET_MS = 100.0
FPS_TARGET = 20.0
P99_TOLERANCE_MS = 0.2
WINDOW_S = 10.0  # the loop's rolling statistics window (STATS_WINDOW periods at 500 Hz)
SNAPSHOT_S = 5.0


# --- the clients' process -------------------------------------------------------------------
def frame_header(text: str) -> dict:
    """A samples frame's members before its rows (parsing the rows would cost the clients'
    process more than it needs to)."""
    cut = text.find(',"rows":')
    return json.loads(text[:cut] + "}") if cut > 0 else json.loads(text)


async def one_client(url: str, record: dict, ready: asyncio.Event, stop: asyncio.Event,
                     hellos: list[int], n: int) -> None:
    from websockets.asyncio.client import connect

    frames = record["frames"]  # [arrival monotonic s, first_seq, newest_seq, skipped, every,
    #                              age of the newest row ms, newest_wall_s]
    async with connect(url, max_size=None, compression=None, open_timeout=60) as ws:
        while not stop.is_set():
            try:
                text = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            now = time.monotonic()
            if text.startswith('{"type":"samples"'):
                h = frame_header(text)
                if h["backlog"]:
                    record["backlog_frames"] += 1
                    continue
                wall = h["newest_wall_s"]
                age = (time.time() - wall) * 1e3 if wall else None
                frames.append((now, h["first_seq"], h["newest_seq"], h["skipped"], h["every"],
                               age, wall))
            else:
                kind = json.loads(text)["type"]
                record["other"][kind] = record["other"].get(kind, 0) + 1
                if kind == "hello":
                    hellos.append(1)
                    if len(hellos) == n:
                        ready.set()


async def worker_main(url: str, n: int, out: Path) -> None:
    records = [{"frames": [], "backlog_frames": 0, "other": {}, "error": None}
               for _ in range(n)]
    ready, stop = asyncio.Event(), asyncio.Event()
    hellos: list[int] = []

    async def guarded(record: dict) -> None:
        try:
            await one_client(url, record, ready, stop, hellos, n)
        except Exception as exc:  # counted: a client that failed shows as such
            record["error"] = repr(exc)

    tasks = [asyncio.create_task(guarded(r)) for r in records]
    await asyncio.wait_for(ready.wait(), 120)
    print("ready", flush=True)
    loop = asyncio.get_running_loop()
    await loop.run_in_executor(None, sys.stdin.readline)  # "stop" (or EOF)
    stop.set()
    await asyncio.gather(*tasks)
    out.write_text(json.dumps(records))
    print("done", flush=True)


class Clients:
    """The clients' processes (`procs` of them, the clients shared out), seen from the
    benchmark."""

    def __init__(self, port: int, n: int, procs: int, out: Path) -> None:
        self.outs = [out.with_suffix(f".{i}.json") for i in range(procs)]
        shares = [n // procs + (i < n % procs) for i in range(procs)]
        self.procs = [subprocess.Popen(
            [sys.executable, __file__, "--worker", f"ws://127.0.0.1:{port}/ws/live", str(k),
             str(o)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            for k, o in zip(shares, self.outs, strict=True) if k]
        for proc in self.procs:
            line = proc.stdout.readline().strip()
            if line != "ready":
                raise RuntimeError(f"the clients did not connect ({line!r})")

    @property
    def pids(self) -> dict[str, int]:
        return {f"clients {i + 1}": p.pid for i, p in enumerate(self.procs)}

    def finish(self) -> list[dict]:
        for proc in self.procs:
            proc.stdin.write("stop\n")
            proc.stdin.flush()
        records = []
        for proc, out in zip(self.procs, self.outs, strict=False):
            proc.stdout.readline()
            proc.wait(timeout=60)
            records += json.loads(out.read_text())
        return records


# --- the benchmark ------------------------------------------------------------------------
class HealthPoller(threading.Thread):
    """GET /api/health at HEALTH_HZ on its own connection: (monotonic s, latency ms); and
    right after each, on the same connection, GET /docs: FastAPI's own page, an `async def`
    route served on the event loop itself, where /api/health (a plain `def`) goes through
    the threadpool: the two side by side tell the thread hop's share of the latency."""

    REFERENCE = "/docs"

    def __init__(self, base: str) -> None:
        super().__init__(daemon=True)
        self.base = base
        self.samples: list[tuple[float, float]] = []
        self.reference: list[tuple[float, float]] = []
        self.errors = 0
        self.halt = threading.Event()

    def run(self) -> None:
        with httpx.Client(base_url=self.base, timeout=30) as http:
            next_t = time.monotonic()
            while not self.halt.is_set():
                for path, out in (("/api/health", self.samples),
                                  (self.REFERENCE, self.reference)):
                    t0 = time.monotonic()
                    try:
                        http.get(path).raise_for_status()
                        out.append((t0, (time.monotonic() - t0) * 1e3))
                    except httpx.HTTPError:
                        self.errors += 1
                next_t += 1.0 / HEALTH_HZ
                self.halt.wait(max(0.0, next_t - time.monotonic()))


def client_figures(records: list[dict], t_a: float, t_b: float, wall_a: float, wall_b: float,
                   paced: bool) -> dict:
    """Per client over the run: frames received per second (by arrival time), frames the
    server sent per second (by the frames' own date, newest_wall_s: what the server
    produced, however late the client read it), rows skipped, seq gaps, ages."""
    rates, sent, skipped, gaps, ages, worst_bins = [], [], 0, 0, [], []
    failed = sum(1 for r in records if r["error"])
    span = t_b - t_a
    for r in records:
        frames = [f for f in r["frames"] if t_a <= f[0] <= t_b]
        rates.append(len(frames) / span)
        sent.append(sum(1 for f in r["frames"] if f[6] and wall_a <= f[6] <= wall_b)
                    / (wall_b - wall_a))
        skipped += sum(f[3] for f in frames)
        ages += [f[5] for f in frames if f[5] is not None]
        prev = None
        for f in frames:
            if paced and prev is not None and f[1] != prev + 1:
                gaps += 1
            prev = f[2]
        times = np.array([f[0] for f in frames])
        if span >= 2 and len(times):
            bins = np.histogram(times, bins=int(span), range=(t_a, t_a + int(span)))[0]
            worst_bins.append(int(bins.min()))
    return {"rates": rates, "sent": sent, "skipped": skipped, "gaps": gaps,
            "ages": np.array(ages or [float("nan")]),
            "worst_bin": min(worst_bins) if worst_bins else None, "failed": failed}


def one(tmp: Path, pace: str, n_clients: int, seconds: float, index: int, procs: int) -> dict:
    server = Server(f"sqlite:///{tmp / f'live-{pace}-{index}.db'}", pace,
                    tmp / f"live-{pace}-{index}.log")
    try:
        clients = Clients(server.port, n_clients, procs, tmp / f"clients-{pace}-{index}.json")
        control_pid = server.get("/api/health").json()["control_process_pid"]
        time.sleep(2.0)  # the backlog frames sent, every client on live frames
        first = server.get("/api/rig").json()["loop_timing"]
        poller = HealthPoller(server.base)
        poller.start()
        run = server.post("/api/runs", {"recipe": recipe(seconds), "seed": index}).json()
        while (status := server.get(f"/api/runs/{run['id']}").json()["status"]) == "queued":
            time.sleep(0.02)
        t_a, wall_a = time.monotonic(), time.time()
        stats = ProcStats({"server": server.proc.pid, "control process": control_pid,
                           **clients.pids})
        snapshots = []
        while status == "running":
            if time.monotonic() - t_a >= WINDOW_S + 1.0 + SNAPSHOT_S * len(snapshots):
                snapshots.append(server.get("/api/rig").json()["loop_timing"])
            time.sleep(0.1)
            status = server.get(f"/api/runs/{run['id']}").json()["status"]
        t_b, wall_b = time.monotonic(), time.time()
        stats.stop()
        load_end = machine_load({server.proc.pid, control_pid})
        poller.halt.set()
        poller.join()
        end = time.monotonic() + 15
        while "missed" not in (last := server.get("/api/rig").json()["loop_timing"]):
            if time.monotonic() > end:  # a control process that exited: no figures
                last = {}
                break
            time.sleep(0.2)
        health_end = server.get("/api/health").json()
        done = server.get(f"/api/runs/{run['id']}").json()
        records = clients.finish()
        rows = server.trace_rows(run["id"])
    finally:
        server.close()
    log_tail = server.log.read_text(errors="replace").strip().splitlines()[-8:]
    health = np.array([ms for t, ms in poller.samples if t_a <= t <= t_b])
    reference = np.array([ms for t, ms in poller.reference if t_a <= t <= t_b])
    # the loop's windows that hold only the run's periods (and, for a short run, the end's)
    windows = [w for w in snapshots or [last] if w.get("p99_ms") is not None] or [
        {"p50_ms": float("nan"), "p99_ms": float("nan"), "max_ms": float("nan")}]
    restarts = health_end["control_process_restarts"]
    return {
        "reason": done.get("reason"), "restarts": restarts,
        "last_exit": health_end["control_process_last_exit"],
        "log_tail": log_tail if restarts or done["status"] != "completed" else [],
        "pace": pace, "clients": n_clients, "status": done["status"], "wall": t_b - t_a,
        "sim": (done.get("summary") or {}).get("duration_s") or float("nan"),
        "samples": (done.get("summary") or {}).get("samples"), "rows": rows,
        "samples_lost": done.get("samples_lost"), "health": health, "reference": reference,
        "health_errors": poller.errors,
        "clients_fig": client_figures(records, t_a, t_b, wall_a, wall_b, pace != "fast"),
        "p50": statistics.median(w["p50_ms"] for w in windows),
        "p99_worst": max(w["p99_ms"] for w in windows),
        "p99_median": statistics.median(w["p99_ms"] for w in windows),
        "max": max(w["max_ms"] for w in windows), "n_windows": len(snapshots),
        "missed": last["missed"] - first["missed"] if last else None,
        "periods": last["periods"] - first["periods"] if last else None,
        "fifo": last.get("fifo"), "stats": stats.text(),
        "load": load_end,
    }


def report(results: list[dict]) -> bool:
    r0 = results[0]
    pace, n = r0["pace"], r0["clients"]
    print(f"{'1. fast pace' if pace == 'fast' else '2. real time'}, {n} live clients "
          f"(another process), {len(results)} run(s):")
    ok = True
    for i, r in enumerate(results):
        h, c = r["health"], r["clients_fig"]
        health_p95 = float(np.percentile(h, 95)) if len(h) else float("nan")
        fps_ok = min(c["rates"]) >= FPS_TARGET and not c["failed"]
        health_ok = health_p95 < HEALTH_TARGET_MS and not r["health_errors"]
        line_ok = health_ok and fps_ok and r["status"] == "completed" and not r["restarts"]
        print(f"   run {i + 1}: {r['status']}, {r['sim']:.1f} s simulated in {r['wall']:.1f} s "
              f"wall ({r['sim'] / r['wall']:.1f}x); trace.csv {r['rows']} rows of "
              f"{r['samples']} samples, samples_lost {r['samples_lost']}"
              + (f"; reason {r['reason']!r}" if r["reason"] else "")
              + (f"; control process restarted {r['restarts']} times (last exit: "
                 f"{r['last_exit']})" if r["restarts"] else ""))
        for line in r["log_tail"]:
            print(f"      server log: {line}")
        print(f"      /api/health: {len(h)} polls, p50 {np.percentile(h, 50):.1f} ms, p95 "
              f"{health_p95:.1f} ms, max {h.max():.1f} ms, {r['health_errors']} errors "
              f"(p95 < {HEALTH_TARGET_MS:g} ms: {'met' if health_ok else 'NOT met'})")
        ref = r["reference"]
        print(f"      reference GET {HealthPoller.REFERENCE} (async route, no thread hop) polled "
              f"alongside: p50 {np.percentile(ref, 50):.1f} ms, p95 "
              f"{np.percentile(ref, 95):.1f} ms; ratio health/reference p95 "
              f"{health_p95 / np.percentile(ref, 95):.2f}")
        ages = c["ages"]
        print(f"      clients: frames/s received min {min(c['rates']):.1f}, median "
              f"{statistics.median(c['rates']):.1f}, max {max(c['rates']):.1f} (sent by the "
              f"server, by the frames' dates: min {min(c['sent']):.1f}, max "
              f"{max(c['sent']):.1f}); worst 1 s of "
              f"any client {c['worst_bin']} frames; {c['failed']} clients failed; rows "
              f"skipped {c['skipped']}; seq gaps {c['gaps'] if pace != 'fast' else 'n/a'}; "
              f"newest row's age on arrival p50 {np.percentile(ages, 50):.0f} ms, p95 "
              f"{np.percentile(ages, 95):.0f} ms (every client >= {FPS_TARGET:g}/s: "
              f"{'met' if fps_ok else 'NOT met'})")
        if pace != "fast":
            p99_ok = abs(r["p99_worst"] - 2.0) <= P99_TOLERANCE_MS
            line_ok &= p99_ok
            print(f"      loop period over the run ({r['n_windows']} windows of 10 s): p50 "
                  f"{r['p50']:.3f} ms, p99 worst window {r['p99_worst']:.3f} ms (median window "
                  f"{r['p99_median']:.3f} ms), max {r['max']:.3f} ms; missed {r['missed']} of "
                  f"{r['periods']} periods; SCHED_FIFO {'on' if r['fifo'] else 'off'} "
                  f"(p99 within {P99_TOLERANCE_MS} ms of 2 ms: {'met' if p99_ok else 'NOT met'})")
        print(f"      {r['stats']}")
        print(f"      at the end: {r['load']}")
        ok &= line_ok
    if len(results) > 1:
        p95s = [float(np.percentile(r["health"], 95)) for r in results]
        mins = [min(r["clients_fig"]["rates"]) for r in results]
        print(f"   over the runs: health p95 {median_range(p95s)} ms; slowest client "
              f"{median_range(mins)} frames/s" + (
                  f"; p99 worst window {median_range([r['p99_worst'] for r in results], '{:.3f}')}"
                  " ms" if pace != "fast" else ""))
    print(f"   target {'met' if ok else 'NOT met'}")
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fast-clients", type=int, default=30)
    parser.add_argument("--fast-seconds", type=float, default=1000.0)
    parser.add_argument("--rt-clients", type=int, default=50)
    parser.add_argument("--rt-seconds", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--client-procs", type=int, default=2,
                        help="processes the clients are shared out to")
    parser.add_argument("--skip-fast", action="store_true")
    parser.add_argument("--skip-realtime", action="store_true")
    parser.add_argument("--worker", nargs=3, metavar=("URL", "N", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        url, n, out = args.worker
        asyncio.run(worker_main(url, int(n), Path(out)))
        return
    print(machine_load())
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_fast:
            report([one(Path(tmp), "fast", args.fast_clients, args.fast_seconds, i,
                        args.client_procs)
                    for i in range(args.repeat)])
        if not args.skip_realtime:
            report([one(Path(tmp), "realtime", args.rt_clients, args.rt_seconds, i,
                        args.client_procs)
                    for i in range(args.repeat)])


if __name__ == "__main__":
    main()

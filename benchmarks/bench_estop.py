"""The emergency stop (issues 3 and 18), two parts in one run:

1. Under the hostile load (issue 18; tests/estop_load.py): a real-time server with a stored
   one-hour run; `--presses` presses of `POST /api/estop` by a viewer, first with nothing
   else going on (the baseline), then with 3 parallel senders of 1.8 MB worst-case JSON to
   the public login, 6 parallel downloads of the run's bundle and a 20-thread API storm.
   Printed for each: the presses' p50, p99 and max, split into the way to the console's
   send and from the send to the answer, and when the control loop took each stop against
   the answer (its receipt, CLOCK_MONOTONIC); the load's counts, the server's CPU. Target:
   p99 < 100 ms under the load, every stop taken by the loop within 10 ms of its answer.
2. With a long queue (issue 3): `POST /api/estop` answered in < 50 ms with 2000 runs queued.
   Each repeat: queue 1 + 2000 small runs through `POST /api/runs` (the first becomes the
   active run, 2000 stay queued), check the queue, then `POST /api/estop` on a kept-alive
   connection, timed; then wait until the rig is safe and `POST /api/estop/reset`. Printed
   per repeat with its median and range, next to a `GET /api/health` on the same
   connection just before, the time from the E-STOP to a safe rig, how long queueing took,
   and the server's CPU and waiting-for-a-CPU figures (the machine has 2 cores and may be
   loaded by other work).

    .venv/bin/python benchmarks/bench_estop.py [--presses 200] [--skip-load]
        [--queued 2000] [--repeat 5] [--pace realtime] [--threads 4] [--skip-queue]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
from bench_server import ProcStats, Server, machine_load, median_range

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tests.estop_load: the load and the presses

from tests.estop_load import Load, prepare, press, serve  # noqa: E402

TARGET_MS = 50.0
LOADED_P99_MS = 100.0
TO_LOOP_MS = 10.0

ACTIVE = {"name": "estop-active", "steps": [
    {"type": "touchdown", "force_n": 100},
    {"type": "disk_speed", "rpm": 100, "duration_s": 600},
    {"type": "lift_off"}]}
SMALL = {"name": "estop-small", "steps": [
    {"type": "touchdown", "force_n": 50},
    {"type": "disk_speed", "rpm": 60, "duration_s": 5},
    {"type": "lift_off"}]}


def queue_many(base: str, n: int, threads: int) -> tuple[float, list[float]]:
    """Queue `n` SMALL runs from `threads` connections: (wall s, each POST's ms)."""
    lat: list[float] = []
    lock = threading.Lock()
    counter = iter(range(n))
    errors: list[str] = []

    def work() -> None:
        with httpx.Client(base_url=base, timeout=60) as http:
            while True:
                with lock:
                    i = next(counter, None)
                if i is None:
                    return
                t0 = time.perf_counter()
                r = http.post("/api/runs", json={"recipe": SMALL, "seed": i})
                ms = (time.perf_counter() - t0) * 1e3
                if r.status_code != 201:
                    errors.append(f"{r.status_code} {r.text[:200]}")
                    return
                with lock:
                    lat.append(ms)

    t0 = time.perf_counter()
    pool = [threading.Thread(target=work) for _ in range(threads)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    if errors:
        raise RuntimeError(f"queueing failed: {errors[0]}")
    return time.perf_counter() - t0, lat


def one(server: Server, n: int, threads: int) -> dict:
    http = server.http
    active = http.post("/api/runs", json={"recipe": ACTIVE, "seed": 0}).json()
    while http.get(f"/api/runs/{active['id']}").json()["status"] == "queued":
        time.sleep(0.02)
    queue_s, post_ms = queue_many(server.base, n, threads)
    queued = http.get("/api/runs", params={"status": "queued", "limit": 1}).json()["total"]
    time.sleep(1.0)  # the queueing's aftermath (live status frames...) settled
    control_pid = http.get("/api/health").json()["control_process_pid"]
    stats = ProcStats({"server": server.proc.pid, "control process": control_pid})
    t0 = time.perf_counter()
    http.get("/api/health")
    health_ms = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    r = http.post("/api/estop")
    estop_ms = (time.perf_counter() - t0) * 1e3
    stats.stop()
    r.raise_for_status()
    body = r.json()
    t_stop = time.perf_counter()
    while not http.get("/api/estop").json()["resettable"]:
        time.sleep(0.02)
    safe_s = time.perf_counter() - t_stop
    t0 = time.perf_counter()
    reset = http.post("/api/estop/reset")
    reset_ms = (time.perf_counter() - t0) * 1e3
    reset.raise_for_status()
    left = http.get("/api/runs", params={"status": "queued", "limit": 1}).json()["total"]
    run = http.get(f"/api/runs/{active['id']}").json()
    return {"queued": queued, "queue_s": queue_s, "post_ms": post_ms, "estop_ms": estop_ms,
            "health_ms": health_ms, "cleared": len(body["cleared_runs"]),
            "stopping": body["stopping_run_id"], "active": active["id"], "safe_s": safe_s,
            "reset_ms": reset_ms, "left": left, "active_status": run["status"],
            "active_reason": run["reason"], "stats": stats.text()}


def under_load(presses: int) -> None:
    """Part 1 (see the module docstring)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_id, tokens = prepare(Path(tmp))
        print(f"stored a one-hour run in {time.perf_counter() - t0:.1f} s")
        server = serve(Path(tmp))
        try:
            base = press(server.url, tokens["viewer"], n=presses)
            load = Load(server.url, run_id, tokens)
            try:
                if not load.wait_running():
                    raise RuntimeError(f"the load did not start: {load.stop()}")
                stats = ProcStats({"server": server.proc.pid})
                loaded = press(server.url, tokens["viewer"], n=presses)
                stats.stop()
            finally:
                counts = load.stop()
        finally:
            server.stop()
    print(f"   without load: {base.summary()}")
    print(f"   under load:   {loaded.summary()}")
    print(f"      the load meanwhile: {counts['logins']} worst-case logins refused, "
          f"{counts['storm']} storm requests answered ({counts['storm_errors']} failed), "
          f"{counts['bundles_asked']} bundle downloads asked, {counts['bundles']} finished "
          f"({counts['bundle_bytes'] / 1e6:.0f} MB), {counts['refused_429']} refused 429")
    print(f"      during the loaded presses: {stats.text()}")
    to_loop = loaded.to_loop_ms()
    ok = loaded.p99_ms() < LOADED_P99_MS and max(to_loop) <= TO_LOOP_MS
    print(f"   target p99 < {LOADED_P99_MS:g} ms under load, every stop taken by the loop "
          f"within {TO_LOOP_MS:g} ms of its answer: {'met' if ok else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=200, help="presses without and with "
                        "the load (part 1)")
    parser.add_argument("--skip-load", action="store_true", help="skip part 1")
    parser.add_argument("--skip-queue", action="store_true", help="skip part 2")
    parser.add_argument("--queued", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--pace", default="realtime")
    parser.add_argument("--threads", type=int, default=4, help="connections queueing runs")
    args = parser.parse_args()
    print(machine_load())
    if not args.skip_load:
        print(f"emergency stop under the hostile load, {args.presses} presses each:")
        under_load(args.presses)
    if args.skip_queue:
        return
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        server = Server(f"sqlite:///{Path(tmp) / 'estop.db'}", args.pace,
                        Path(tmp) / "server.log")
        try:
            for _ in range(args.repeat):
                results.append(one(server, args.queued, args.threads))
        finally:
            server.close()
    print(f"emergency stop, pace {args.pace}, {args.queued} runs queued behind an active run:")
    for i, r in enumerate(results):
        post = sorted(r["post_ms"])
        print(f"   {i + 1}: {r['queued']} queued (POST /api/runs x{len(post)} in "
              f"{r['queue_s']:.1f} s, p50 {statistics.median(post):.1f} ms, p95 "
              f"{post[int(0.95 * (len(post) - 1))]:.1f} ms); POST /api/estop {r['estop_ms']:.1f}"
              f" ms (GET /api/health just before {r['health_ms']:.1f} ms); stopped run "
              f"{r['stopping']} (active {r['active']}: {r['active_status']}, "
              f"{r['active_reason']!r}), cleared {r['cleared']}; safe after {r['safe_s']:.2f} "
              f"s, reset {r['reset_ms']:.1f} ms, {r['left']} left queued")
        print(f"      during the E-STOP: {r['stats']}")
    estops = [r["estop_ms"] for r in results]
    ok = (all(ms < TARGET_MS for ms in estops)
          and all(r["queued"] >= args.queued and r["cleared"] == r["queued"] and not r["left"]
                  and r["stopping"] == r["active"] for r in results))
    print(f"   POST /api/estop: {median_range(estops)} ms, worst {max(estops):.1f} ms; target "
          f"< {TARGET_MS:g} ms with {args.queued} queued, every time: "
          f"{'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()

"""Real time over UDP on loopback: the console's control process drives `tribo plant` through
the bridge protocol (docs/udp-protocol.md) while it runs the example recipe
(examples/stribeck-200N.json, 70 s), again and again until --duration-s has passed.

Prints the loop period p50/p99/max and the request/reply round trip p50/p99/max (ms; the
control process reports both over its last 5000 periods about once a second: p99 is given
as the worst and the median of those windows), the replies missed and late, the loop's
missed deadlines; then, for the first run of the example that completed, its per-step
figures against the same recipe in process with the same seed (they should be equal: the
plant is the in-process simulation, and what crosses the wire is lossless).

Target: period p99 within 0.2 ms of 2 ms, round trip p99 under 0.5 ms over 60 s, zero
lost replies.

    .venv/bin/python benchmarks/bench_udp.py [--duration-s 60] [--seed 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

from tribo.controller.engine import Engine
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig
from tribo.server.control.commands import Abort, StartRun
from tribo.server.control.messages import Refused, RunEnded, RunStarted, Timing
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import SampleRing
from tribo.server.headless.run import run_to_completion

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = json.loads((ROOT / "examples" / "stribeck-200N.json").read_text())
PERIOD_MS = 2.0
TARGET_PERIOD_P99_MS = 0.2  # within this of the period
TARGET_RTT_P99_MS = 0.5


def start_plant() -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "tribo.server.cli", "plant", "--listen",
                             "127.0.0.1:0"], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    found = re.search(r"udp://\S+:\d+", line)
    if found is None:
        proc.kill()
        raise SystemExit(f"tribo plant did not start: {line!r}")
    print(line.strip())
    return proc, found.group(0)


def in_process(seed: int) -> dict:
    rig = load_rig(None)
    engine = Engine(SimulatedRigIO(rig, seed), RigModel.build(rig))
    run_to_completion(engine, validate_recipe(EXAMPLE, rig))
    return json.loads(json.dumps(engine.summary(), default=str))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=75.0, help="measured wall time, s "
                        "(default 75: over 60 s, and one whole 70 s run of the example to compare)")
    parser.add_argument("--seed", type=int, default=3, help="the runs' noise seed")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    plant, url = start_plant()
    timings: list[dict] = []
    ended: list[RunEnded] = []
    refused: list[Refused] = []
    ring = SampleRing()
    handle = ControlProcess(ring.name, {}, "realtime", io=url)
    handle.start()
    try:
        if not handle.wait_ready(60):
            print("the control process did not come up")
            return 1
        seq = ring.count
        run_id = 0
        active = False
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.duration_s:
            if not active:
                run_id += 1
                handle.send(StartRun(run_id, EXAMPLE, {}, args.seed))
                active = True
            handle.wait_readable(0.05)
            _, seq, _ = ring.read_since(seq)
            for msg in handle.poll_messages():
                if isinstance(msg, Timing):
                    timings.append(dataclasses.asdict(msg))
                elif isinstance(msg, RunEnded):
                    ended.append(msg)
                    active = False
                elif isinstance(msg, Refused):
                    refused.append(msg)
                    active = False
                elif isinstance(msg, RunStarted):
                    pass
        wall = time.monotonic() - t0
        if active:
            handle.send(Abort(run_id, "benchmark over"))
            end = time.monotonic() + 30
            while not any(e.run_id == run_id for e in ended) and time.monotonic() < end:
                handle.wait_readable(0.05)
                _, seq, _ = ring.read_since(seq)
                for msg in handle.poll_messages():
                    if isinstance(msg, RunEnded):
                        ended.append(msg)
                    elif isinstance(msg, Timing):
                        timings.append(dataclasses.asdict(msg))
    finally:
        handle.stop()
        plant.terminate()
        print(plant.communicate(timeout=30)[0].strip())
        ring.close()
        ring.unlink()

    full = [t for t in timings if t["window"] >= 5000 and t["io"]["rtt_window"] >= 5000]
    full = full or timings
    if not full:
        print("no timing message arrived")
        return 1
    last = timings[-1]
    # a window without a round trip yet (a session just opened) has no figures (null)
    full = [t for t in full if t["p99_ms"] is not None and t["io"]["rtt_p50_ms"] is not None]
    if not full:
        print("no timing message with round trips arrived")
        return 1
    p99s = [t["p99_ms"] for t in full]
    rtt99 = [t["io"]["rtt_p99_ms"] for t in full]
    missed = sum(e.summary["io"]["missed_replies"] for e in ended)
    late = sum(e.summary["io"]["late_replies"] for e in ended)
    replies = sum(e.summary["io"]["replies"] for e in ended)
    print(f"{wall:.1f} s wall at real time, {len(ended)} run(s) of {EXAMPLE['name']} "
          f"({', '.join(str(e.status) for e in ended)}); SCHED_FIFO "
          f"{'active' if last['fifo'] else 'not active'} (cpu {last['cpu']})")
    print(f"period p50          : {statistics.median(t['p50_ms'] for t in full):.4f} ms")
    print(f"period p99          : worst 10 s window {max(p99s):.4f} ms, median window "
          f"{statistics.median(p99s):.4f} ms (target {PERIOD_MS:g} +- "
          f"{TARGET_PERIOD_P99_MS:g} ms)")
    print(f"period max          : {max(t['max_ms'] for t in full):.4f} ms")
    print(f"round trip p50      : {statistics.median(t['io']['rtt_p50_ms'] for t in full):.4f} ms")
    print(f"round trip p99      : worst 10 s window {max(rtt99):.4f} ms, median window "
          f"{statistics.median(rtt99):.4f} ms (target < {TARGET_RTT_P99_MS:g} ms)")
    print(f"round trip max      : {max(t['io']['rtt_max_ms'] for t in full):.4f} ms")
    print(f"replies             : {replies} taken, {missed} missed, {late} late (runs' "
          "sessions)")
    print(f"loop deadlines      : {last['missed']} missed, {last['skipped']} skipped")
    for e in ended:
        if e.reason:
            print(f"run {e.run_id} {e.status}: {e.reason} (at {e.summary['duration_s']:.3f} s)")
    for r in refused:
        print(f"refused: {r.message}")
    completed = [e for e in ended if e.status == "completed"]
    same = None
    if completed:
        reference = in_process(args.seed)
        udp = completed[0].summary
        same = ([s["figures"] for s in udp["steps"]] ==
                json.loads(json.dumps([s["figures"] for s in reference["steps"]])))
        print(f"figures vs in process (seed {args.seed}): "
              f"{'equal, every step' if same else 'DIFFERENT'}")
        if not same:
            for a, b in zip(udp["steps"], reference["steps"], strict=False):
                if a["figures"] != b["figures"]:
                    print(f"  {a['type']}: udp {a['figures']} / in process {b['figures']}")
    else:
        print("figures vs in process: no run of the example completed (--duration-s below "
              "its 70 s)")
    ok = (max(p99s) - PERIOD_MS <= TARGET_PERIOD_P99_MS and rtt99
          and max(rtt99) < TARGET_RTT_P99_MS and missed == 0 and not refused
          and same is not False)
    print("targets met" if ok else "targets NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

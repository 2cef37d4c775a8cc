"""`tribo identify` on the reference rig, as whole processes: the commissioning's rig time
and the wall time of the process (start-up, engine, the files written).

Targets (issue 9): the whole commissioning in at most 15 s of rig time and under 5 s wall.
The first run compiles the numba kernels into a fresh cache folder (as on a new machine);
the warm runs load them, as every later run does, and the target is judged on them. Each
run is timed by its wall time and its CPU time (user + sys, which a loaded machine
inflates much less); the best and the median are printed with the load average.

    .venv/bin/python benchmarks/bench_identify.py [--runs 5]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TRIBO = Path(sys.executable).with_name("tribo")
RIG_TIME_TARGET_S = 15.0
WALL_TARGET_S = 5.0


def run_once(out: Path, env: dict[str, str]) -> tuple[float, float, float]:
    """(wall s, CPU s, rig time s) of one `tribo identify --out out`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([str(TRIBO), "identify", "--out", str(out)], check=True, env=env,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed", summary
    assert (out / "model.json").exists()
    return wall, cpu, summary["duration_s"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="warm runs (default 5)")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba-cache")}
        wall, cpu, rig_s = run_once(Path(tmp) / "cold", env)
        print(f"cold (compiling the kernels): {wall:.2f} s wall, {cpu:.2f} s CPU")
        warm = [run_once(Path(tmp) / f"warm{i}", env) for i in range(args.runs)]
    walls = [w for w, _, _ in warm]
    cpus = [c for _, c, _ in warm]
    print(f"rig time of the commissioning: {rig_s:.3f} s (target <= {RIG_TIME_TARGET_S:g} s)")
    print(f"warm, {args.runs} runs: wall best {min(walls):.2f} s, median "
          f"{statistics.median(walls):.2f} s (target < {WALL_TARGET_S:g} s); CPU best "
          f"{min(cpus):.2f} s, median {statistics.median(cpus):.2f} s")
    print(f"real-time factor (rig time / best wall): {rig_s / min(walls):.1f}x")
    met = rig_s <= RIG_TIME_TARGET_S and statistics.median(walls) < WALL_TARGET_S
    print("targets met" if met else "targets NOT met")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())

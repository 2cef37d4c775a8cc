"""How long a control process takes to start: from `ControlProcess.start()` to its first state
message (`wait_ready`), and the CPU the child spent until then. The console starts one at
boot, after a crash or an emergency-stop restart, and each test's console starts one.

Two ways in one run, alternated so that a change of the machine's load hits both:
`forkserver` (what `ControlProcess` uses: forked from a server-side process that loaded the
loop's modules and kernels once, `server.control.preload`) and `spawn` (a fresh interpreter
that imports numpy, scipy, numba and the controller and loads the kernels each time, as
before). The first forkserver start also starts the forkserver: it is printed apart.
Printed: median and range of each, and the ratio of the medians.

    .venv/bin/python benchmarks/bench_control_start.py [--starts 6]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import time

from bench_server import machine_load, median_range

from tribo.server.control import process
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import SampleRing


def _cpu_s(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


FORKSERVER = process._context
SECONDS = "{:.2f} s"


def start_once(ring: SampleRing, method: str) -> tuple[float, float]:
    """(seconds to ready, the child's CPU seconds by then) of one control process."""
    if method == "spawn":
        process._context = lambda: multiprocessing.get_context("spawn")
    else:
        process._context = FORKSERVER
    handle = ControlProcess(ring.name, None, "fast")
    t0 = time.perf_counter()
    handle.start()
    if not handle.wait_ready(120):
        raise SystemExit(f"a control process ({method}) did not start within 120 s")
    ready_s = time.perf_counter() - t0
    cpu_s = _cpu_s(handle.pid)
    handle.stop()
    return ready_s, cpu_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--starts", type=int, default=6, help="starts of each way")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} CPUs, load {machine_load()}")
    ring = SampleRing()
    try:
        first, first_cpu = start_once(ring, "forkserver")
        print(f"first forkserver start (starts the forkserver too): {first:.2f} s "
              f"(child CPU {first_cpu:.2f} s)")
        got: dict[str, list[tuple[float, float]]] = {"forkserver": [], "spawn": []}
        for _ in range(args.starts):
            for method in ("spawn", "forkserver"):
                got[method].append(start_once(ring, method))
        for method, runs in got.items():
            print(f"{method:>10}: ready {median_range([r for r, _ in runs], SECONDS)}, "
                  f"child CPU {median_range([c for _, c in runs], SECONDS)}")
        ratio = (statistics.median(r for r, _ in got["spawn"])
                 / statistics.median(r for r, _ in got["forkserver"]))
        print(f"forkserver starts {ratio:.1f}x faster than spawn (medians, same run); "
              f"load now {machine_load()}")
    finally:
        ring.close()
        ring.unlink()


if __name__ == "__main__":
    main()

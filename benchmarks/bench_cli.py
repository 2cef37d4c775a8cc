"""Whole `tribo run` processes, pinned to one core: start-up, engine and trace.csv included.

Targets (issue 8): (a) a one-hour recipe at >= 400x real time; (b) the 70 s example
(examples/stribeck-200N.json) in under 0.7 s wall. The numba kernels are first compiled
into a fresh cache folder (the cold run, as on a new machine), then the warm runs load
them from it, as every later run does; the targets are judged on the warm runs.

Each run is timed twice: wall time, which is what the targets say, and the process's CPU
time (user + sys), which a machine loaded by other work inflates much less. The best run
is the closest to an idle machine; the median is given too, with the load average.

--baseline DIR runs another checkout of the project through its own venv (DIR/.venv, as
`python3 -m venv .venv && .venv/bin/pip install -e .` makes it: any version, whatever its
import layout), its runs interleaved with these so both see the same load, and prints the
ratios of the two.

    .venv/bin/python benchmarks/bench_cli.py [--runs 5] [--hour-runs 3] [--cpu 0]
        [--skip-hour] [--baseline DIR]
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
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRIBO = Path(sys.executable).with_name("tribo")
EXAMPLE = ROOT / "examples" / "stribeck-200N.json"
HOUR_TARGET_X = 400.0
EXAMPLE_TARGET_S = 0.7

HOUR_RECIPE = {
    "name": "one-hour",
    "controller": {"feedforward": True},
    "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "record_profile", "rpm": 6, "revolutions": 1},
        {"type": "disk_speed", "rpm": 330, "duration_s": 3514},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 0.2,
         "periods": 15, "stribeck": True},
        {"type": "lift_off"},
    ],
}
"""3600.6 s simulated (1.8 M periods): touchdown, profile, an hour at 330 rpm with the
feedforward on, a Stribeck recording, lift-off."""


@dataclass(frozen=True)
class Timing:
    wall_s: float
    cpu_s: float
    simulated_s: float

    @property
    def x_real_time(self) -> float:
        return self.simulated_s / self.wall_s

    @property
    def x_real_time_cpu(self) -> float:
        return self.simulated_s / self.cpu_s


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


@dataclass(frozen=True)
class Variant:
    """A version of tribo to time: its `tribo` command and the environment it runs in."""

    tribo: Path
    env: dict[str, str]


def run_once(recipe: Path, out: Path, variant: Variant, cpu: int | None) -> Timing:
    """One `tribo run` process; raises if it does not complete."""
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    cpu0 = _children_cpu_s()
    t0 = time.perf_counter()
    done = subprocess.run([str(variant.tribo), "run", str(recipe), "--out", str(out)],
                          env=variant.env, preexec_fn=pin, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu_s = _children_cpu_s() - cpu0
    if done.returncode != 0:
        raise RuntimeError(f"tribo run {recipe.name} failed: {done.stderr or done.stdout}")
    summary = json.loads((out / "summary.json").read_text())
    return Timing(wall, cpu_s, summary["duration_s"])


def _line(label: str, timings: list[Timing]) -> str:
    walls = [t.wall_s for t in timings]
    cpus = [t.cpu_s for t in timings]
    sim = timings[0].simulated_s
    return (f"{label:22s} wall best {min(walls):7.2f} s median {statistics.median(walls):7.2f} s"
            f" ({sim / min(walls):6.0f}x / {sim / statistics.median(walls):6.0f}x real time)"
            f" | cpu best {min(cpus):6.2f} s ({sim / min(cpus):6.0f}x)")


def _verdict(met: bool) -> str:
    return "met" if met else "NOT met"


def _runs(recipe: Path, variants: dict[str, Variant], out: Path, n: int,
          cpu: int | None) -> dict[str, list[Timing]]:
    """n runs of each variant, interleaved so that both see the same load."""
    timings: dict[str, list[Timing]] = {name: [] for name in variants}
    for i in range(n):
        for name, variant in variants.items():
            timings[name].append(run_once(recipe, out / f"{recipe.stem}-{name}-{i}", variant,
                                          cpu))
    return timings


def _ratios(label: str, timings: dict[str, list[Timing]]) -> None:
    if "baseline" in timings:
        new, old = timings["this tree"], timings["baseline"]
        print(f"{label:22s} baseline / this tree: wall "
              f"{min(t.wall_s for t in old) / min(t.wall_s for t in new):.2f}x, cpu "
              f"{min(t.cpu_s for t in old) / min(t.cpu_s for t in new):.2f}x (best runs)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="warm runs of the example")
    parser.add_argument("--hour-runs", type=int, default=3, help="warm runs of the hour")
    parser.add_argument("--cpu", type=int, default=0, help="core to pin to (-1: no pinning)")
    parser.add_argument("--skip-hour", action="store_true", help="the example only")
    parser.add_argument("--baseline", type=Path, metavar="DIR",
                        help="another checkout, with its own .venv, to compare with")
    args = parser.parse_args()
    cpu = None if args.cpu < 0 else args.cpu
    print(f"tribo run pinned to cpu {cpu}; load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores")

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        variants = {"this tree": Variant(TRIBO, {  # a fresh kernel cache: the first run is cold
            **os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba-cache")})}
        if args.baseline is not None:
            other = args.baseline.resolve() / ".venv" / "bin" / "tribo"
            if not other.exists():
                parser.error(f"--baseline: no {other} (make the checkout's venv first)")
            variants["baseline"] = Variant(other, {
                **os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba-cache-baseline")})
        hour = tmp / "one-hour.json"
        hour.write_text(json.dumps(HOUR_RECIPE))

        for name, variant in variants.items():
            cold = run_once(EXAMPLE, tmp / f"cold-{name}", variant, cpu)
            print(f"{'example, cold cache':22s} wall {cold.wall_s:7.2f} s, cpu "
                  f"{cold.cpu_s:6.2f} s (compiles every kernel) [{name}]")
        example = _runs(EXAMPLE, variants, tmp, args.runs, cpu)
        for name, timings in example.items():
            print(_line("example, warm", timings) + f" [{name}]")
        _ratios("example", example)
        hours: dict[str, list[Timing]] = {}
        if not args.skip_hour:
            hours = _runs(hour, variants, tmp, args.hour_runs, cpu)
            for name, timings in hours.items():
                print(_line("one hour, warm", timings) + f" [{name}]")
            _ratios("one hour", hours)

    ours = example["this tree"]
    best_example = min(t.wall_s for t in ours)
    print(f"target (b) example under {EXAMPLE_TARGET_S} s wall: best {best_example:.2f} s, "
          f"{_verdict(best_example < EXAMPLE_TARGET_S)}; median "
          f"{statistics.median(t.wall_s for t in ours):.2f} s; cpu best "
          f"{min(t.cpu_s for t in ours):.2f} s")
    if hours:
        ours = hours["this tree"]
        best_x = max(t.x_real_time for t in ours)
        print(f"target (a) one hour at >= {HOUR_TARGET_X:.0f}x real time: best {best_x:.0f}x, "
              f"{_verdict(best_x >= HOUR_TARGET_X)}; median "
              f"{statistics.median(t.x_real_time for t in ours):.0f}x; on cpu time "
              f"{max(t.x_real_time_cpu for t in ours):.0f}x")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

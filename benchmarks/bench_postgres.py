"""The console on PostgreSQL against SQLite: `fast` pace end to end, every sample stored.

A console (`tribo serve --pace fast`) runs a recipe queued through the REST API (a
touchdown, `--seconds` of disk_speed, a lift-off) to completion, `--repeat` times, first
on PostgreSQL, then on a SQLite file. Prints, per backend and run, simulated seconds per
wall second from the POST to "completed", and whether every sample was stored
(samples_lost == 0 and trace.csv's rows == the summary's samples); then the medians and
their ratio PostgreSQL / SQLite.

The PostgreSQL server is one of the benchmark's own (tests/pg.py: Debian's binaries, a
throw-away cluster on 127.0.0.1) with the server's default durability (fsync and
synchronous_commit on, as a lab's server would run), unless `--pg-url` names another.

Target: >= 50x real time with every sample stored, on both.

    .venv/bin/python benchmarks/bench_postgres.py [--seconds 60] [--repeat 3]
        [--pg-url postgresql+psycopg://USER@HOST/DB]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tests.pg, for the server of our own

from bench_server import Server, machine_load, median_range, recipe  # noqa: E402

TARGET_X = 50.0


def run_backend(label: str, db: str, seconds: float, repeat: int, log: Path) -> list[float]:
    """`repeat` runs on one console on database `db`; their speeds (x real time), or an
    empty list when a run lost samples or failed."""
    server = Server(db, "fast", log)
    xs: list[float] = []
    ok = True
    try:
        for i in range(repeat):
            t0 = time.perf_counter()
            r = server.post("/api/runs", {"recipe": recipe(seconds + 1.5), "seed": i})
            r.raise_for_status()
            done = server.wait_done(r.json()["id"])
            wall = time.perf_counter() - t0
            summary = done.get("summary") or {}
            sim = summary.get("duration_s") or float("nan")
            samples = summary.get("samples")
            rows = server.trace_rows(done["id"])
            stored = done["status"] == "completed" and done.get("samples_lost") == 0 \
                and rows == samples
            ok &= stored
            x = sim / wall
            xs.append(x)
            print(f"   {label} run {i + 1}: {done['status']}, {sim:.1f} s simulated in "
                  f"{wall:.2f} s wall = {x:.1f}x real time; trace.csv {rows} rows, summary "
                  f"samples {samples}, samples_lost {done.get('samples_lost')} "
                  f"({'every sample stored' if stored else 'SAMPLES MISSING'})")
    finally:
        server.close()
    return xs if ok else []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="simulated seconds of disk_speed after the touchdown (default 60)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per backend (default 3)")
    parser.add_argument("--pg-url", help="an existing PostgreSQL database to use (its "
                        "tables are migrated and written to)")
    args = parser.parse_args()
    print(f"machine: {machine_load()}")
    results: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        server = None
        pg_url = args.pg_url
        if pg_url is None:
            from tests.pg import PostgresServer, find_bin_dir

            bin_dir = find_bin_dir()
            if bin_dir is None:
                sys.exit("PostgreSQL server binaries not found: apt-get install postgresql "
                         "(or give --pg-url)")
            server = PostgresServer.start(bin_dir)  # default durability: fsync on
            pg_url = server.create_database()
            print(f"PostgreSQL {bin_dir.parent.name} of the benchmark's own on 127.0.0.1:"
                  f"{server.port} (fsync on, synchronous_commit on)")
        try:
            print(f"fast pace, touchdown + {args.seconds:g} s disk_speed + lift-off, queued "
                  "via POST /api/runs, to completed:")
            results["PostgreSQL"] = run_backend("PostgreSQL", pg_url, args.seconds,
                                                args.repeat, tmp_path / "pg-server.log")
        finally:
            if server is not None:
                server.stop()
        results["SQLite"] = run_backend("SQLite", f"sqlite:///{tmp_path / 'tribo.db'}",
                                        args.seconds, args.repeat, tmp_path / "sqlite.log")
    for label, xs in results.items():
        met = bool(xs) and min(xs) >= TARGET_X
        print(f"{label:10s}: {median_range(xs) if xs else 'samples lost or a run failed'} "
              f"x real time; target every sample stored and >= {TARGET_X:g}x: "
              f"{'met' if met else 'NOT met'}")
    if results["PostgreSQL"] and results["SQLite"]:
        ratio = statistics.median(results["PostgreSQL"]) / statistics.median(results["SQLite"])
        print(f"PostgreSQL / SQLite speed (medians): {ratio:.2f}")


if __name__ == "__main__":
    main()

"""The software E-STOP under the hostile tester's load (issue 18): with 3 parallel senders
of 1.8 MB worst-case JSON to the public login, 6 parallel bundle downloads of a one-hour
run and a 20-thread API storm (tests/estop_load.py), `POST /api/estop` by a viewer answers
with p99 under 100 ms over 200 presses, and the control loop takes every stop within 10 ms
of its answer (its receipt, CLOCK_MONOTONIC, against the presser's clock)."""

from __future__ import annotations

import math

from benchmarks.bench_server import machine_load
from tests.estop_load import DOWNLOADERS, PRESSES, Load, prepare, press, serve

P99_MS = 100.0
TO_LOOP_MS = 10.0


def test_the_estop_keeps_its_latency_under_load_and_every_stop_reaches_the_loop(tmp_path):
    run_id, tokens = prepare(tmp_path)
    server = serve(tmp_path)
    try:
        load = Load(server.url, run_id, tokens)
        try:
            assert load.wait_running(), f"the load did not start: {load.stop()}"
            presses = press(server.url, tokens["viewer"], n=PRESSES)
            bundles_waiting = load.count("bundles_asked")
        finally:
            counts = load.stop()
    finally:
        server.stop()
    context = f"{presses.summary()}; load {counts}; {machine_load()}"
    print(context)
    assert len(presses.latency_ms) == PRESSES
    assert presses.p99_ms() < P99_MS, context
    to_loop = presses.to_loop_ms()
    assert len(to_loop) == PRESSES and not any(math.isinf(v) for v in to_loop), context
    assert max(to_loop) <= TO_LOOP_MS, context
    # the load was there all along, refused where it should be, and never a 5xx
    assert counts["logins"] >= 3 and counts["login_errors"] == 0, context
    assert counts["storm"] >= 200 and counts["storm_errors"] == 0, context
    assert bundles_waiting >= DOWNLOADERS and counts["bundle_errors"] == 0, context
    assert counts["refused_429"] == 0, context  # six of one bundle share one build

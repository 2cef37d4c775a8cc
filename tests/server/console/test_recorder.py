"""The recorder: every row of the run into 1 s blocks; a loss is counted, never silent.

Issue 8, item 2: a recorder that fell behind left fewer rows than the run had samples and
the run still said completed, with nothing in its record. Now a fast loop waits for the
recorder (nothing is lost), and at real time, where the loop must never wait, what was
lost is the run's `samples_lost` and an event.
"""

from __future__ import annotations

import functools
import threading
import time

import numpy as np

from tests.localclient import local_client
from tests.waiting import wait_for, wait_until
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.api.app import create_app
from tribo.server.console import host
from tribo.server.console.recorder import BLOCK_ROWS, Recorder
from tribo.server.control.ring import SampleRing
from tribo.server.storage import Store

WIDTH = len(TRACE_COLUMNS)
RUN = {"name": "run", "steps": [{"type": "touchdown", "force_n": 100},
                                {"type": "disk_speed", "rpm": 33, "duration_s": 3.0},
                                {"type": "lift_off"}]}


def write(ring: SampleRing, run_id: float, first: int, n: int) -> None:
    for k in range(first, first + n):
        ring.write((run_id, k * 0.002, *([0.0] * (WIDTH - 1))))


def test_every_row_of_the_run_in_blocks_and_none_of_another(store):
    run_id = store.create_run({"name": "r"}, {}, seed=0)["id"]
    with SampleRing(capacity=4096) as ring:
        write(ring, -1.0, 0, 100)  # idle rows before
        rec = Recorder(ring, store)
        rec.begin(run_id)
        for chunk in range(6):
            write(ring, float(run_id), chunk * 300, 300)
            write(ring, -1.0, 0, 7)  # idle rows between: not the run's
            assert rec.drain() == 0
        assert rec.end(run_id, 1800) == 0
    assert store.trace_row_count(run_id) == 1800
    blocks = list(store.iter_trace_rows(run_id))
    assert [len(b) for b in blocks] == [BLOCK_ROWS] * 3 + [300]
    t = np.concatenate(blocks)[:, 0]
    np.testing.assert_allclose(t, np.arange(1800) * 0.002)


def test_rows_the_ring_overwrote_unread_are_counted_as_the_runs_loss(store):
    run_id = store.create_run({"name": "r"}, {}, seed=0)["id"]
    with SampleRing(capacity=64) as ring:
        rec = Recorder(ring, store)
        rec.begin(run_id)
        write(ring, float(run_id), 0, 100)  # more than the ring holds before a drain
        assert rec.drain() == 100 - 63
        assert rec.end(run_id, 100) == 37  # the engine wrote 100, 63 are stored
    assert store.trace_row_count(run_id) == 63


def _stalling_store(store: Store, stalls: int, seconds: float) -> threading.Event:
    """The store's block writes stall `stalls` times (a disk that hangs); the event is set
    when they all happened."""
    original = store.append_trace_blocks
    left = [stalls]
    done = threading.Event()

    def slow(run_id, blocks):
        if left[0] > 0:
            left[0] -= 1
            time.sleep(seconds)
            if not left[0]:
                done.set()
        return original(run_id, blocks)

    store.append_trace_blocks = slow
    return done


def _run(client, recipe) -> dict:
    run = client.post("/api/runs", json={"recipe": recipe}).json()
    return wait_for(f"run {run['id']} to end", lambda: client.get(f"/api/runs/{run['id']}").json(),
                    lambda got: got["status"] not in ("queued", "running"), 120, interval_s=0.02)


def test_at_real_time_a_recorder_that_fell_behind_says_so_in_the_run(tmp_path, monkeypatch):
    # a ring of 0.05 s at pace 5 (2500 rows/s): a store that hangs 1 s loses rows, unless
    # the loop itself ran 20 times slower than asked. One stall, at the run's first block
    # (the run writes about 2200 rows, so that block always comes): a second one would need
    # run rows still in the ring when the first ends, and the run (0.9 s at pace 5) may be
    # over by then
    monkeypatch.setattr(host, "SampleRing", functools.partial(SampleRing, capacity=128))
    store = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    app = create_app(store, load_rig(None), 5.0)
    with local_client(app) as client:
        stalled = _stalling_store(store, stalls=1, seconds=1.0)
        run = _run(client, RUN)
        assert stalled.is_set()
        events = client.get(f"/api/runs/{run['id']}/events").json()
        stored = len(client.get(f"/api/runs/{run['id']}/trace.csv").text.splitlines()) - 1
    assert run["status"] == "completed"  # the rig did its job; the record says the rest
    samples = run["summary"]["samples"]
    assert run["samples_lost"] == samples - stored > 0
    lost = [e for e in events if e["kind"] == "samples_lost"]
    assert len(lost) == 1 and lost[0]["data"] == {"samples_lost": run["samples_lost"]}
    assert lost[0]["message"] == (f"{run['samples_lost']} of {samples} samples were not "
                                  "stored (the recorder fell behind)")


def test_in_fast_pace_the_loop_waits_for_a_stalled_recorder_and_nothing_is_lost(
        tmp_path, monkeypatch):
    monkeypatch.setattr(host, "SampleRing", functools.partial(SampleRing, capacity=2048))
    store = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    app = create_app(store, load_rig(None), "fast")
    with local_client(app) as client:
        stalled = _stalling_store(store, stalls=3, seconds=0.3)
        run = _run(client, {**RUN, "steps": [RUN["steps"][0], {
            "type": "disk_speed", "rpm": 33, "duration_s": 20.0}, RUN["steps"][2]]})
        assert stalled.is_set()
        stored = len(client.get(f"/api/runs/{run['id']}/trace.csv").text.splitlines()) - 1
        # the loop reports its timing once a second
        wait_until(lambda: client.get("/api/rig").json()["loop_timing"].get("waited", 0) != 0,
                   30, "the loop waiting for the recorder")
    assert run["status"] == "completed" and run["samples_lost"] == 0
    assert stored == run["summary"]["samples"] > 10000

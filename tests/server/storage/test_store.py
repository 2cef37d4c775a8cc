"""The console's store: SQLite pragmas, recipes, the run status machine, traces (exactness,
windows, a one-hour run at flat memory), events, results, profiles and start-up recovery.
Each test runs on SQLite and on PostgreSQL (the `store` fixture) unless marked
SQLITE_ONLY."""

from __future__ import annotations

import itertools
import math
import time
import tracemalloc
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
import sqlalchemy as sa

from tests.pg import POSTGRESQL_ONLY, SQLITE_ONLY
from tribo.controller.lifecycle import RUN_TRANSITIONS, RunStatus
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.storage import (
    INTERRUPTED_REASON,
    QUEUE_CLEARED_REASON,
    Conflict,
    InvalidTransition,
    NotFound,
    Store,
)

RUN_STATUSES = tuple(s.value for s in RunStatus)

PERIOD_S = 0.002
BLOCK_ROWS = 500
RECIPE = {"name": "stribeck-200N", "steps": [{"type": "touchdown", "force_n": 200}]}
RIG = {"suspension": {"fitted": False}}

# The status machine, written out independently of the code (a queued run the control
# process refuses to start fails without running).
EXPECTED_TRANSITIONS = {
    "queued": {"running", "aborted", "failed"},
    "running": {"completed", "aborted", "failed", "interrupted"},
    "completed": set(),
    "aborted": set(),
    "failed": set(),
    "interrupted": set(),
}


def _parse(ts: str) -> datetime:
    dt = datetime.fromisoformat(ts)
    assert dt.utcoffset() == timedelta(0), ts
    return dt


WIDTH = len(TRACE_COLUMNS)  # a trace row's columns now


def _block(block_index: int, n_cols: int = WIDTH, rows: int = BLOCK_ROWS,
           seed: int = 0) -> np.ndarray:
    """Rows like the engine's: t_s = k * T, the int step, then measured values."""
    rng = np.random.default_rng(seed + block_index)
    k = block_index * rows + np.arange(rows)
    arr = rng.normal(0.0, 100.0, size=(rows, n_cols))
    arr[:, 0] = k * PERIOD_S
    if n_cols > 1:
        arr[:, 1] = k // 1000  # the step index
    return arr


def _run_in(store: Store, status: str) -> int:
    """A run brought to `status` through allowed transitions only."""
    run_id = store.create_run(RECIPE, RIG, seed=7)["id"]
    if status == "queued":
        return run_id
    store.set_status(run_id, "running")
    if status != "running":
        store.set_status(run_id, status)
    return run_id


# --- SQLite set-up ----------------------------------------------------------------------
@SQLITE_ONLY
def test_sqlite_is_in_wal_mode_with_foreign_keys_on(store):
    with store.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1


def test_a_missing_folder_of_the_database_is_created(tmp_path):
    with Store(f"sqlite:///{tmp_path / 'new' / 'dir' / 'tribo.db'}") as s:
        s.upgrade()
    assert (tmp_path / "new" / "dir" / "tribo.db").is_file()


def test_timestamps_are_iso_strings_in_utc(store):
    before = datetime.now(UTC)
    recipe = store.create_recipe("r", RECIPE)
    run = store.set_status(store.create_run(RECIPE, RIG, 1)["id"], "running")
    after = datetime.now(UTC)
    for ts in (recipe["created_at"], recipe["updated_at"], run["created_at"],
               run["started_at"]):
        assert isinstance(ts, str)
        assert before <= _parse(ts) <= after


# --- recipes ----------------------------------------------------------------------------
def test_recipe_crud(store):
    a = store.create_recipe("zeta", {"steps": [1]})
    b = store.create_recipe("alpha", {"steps": [2]})
    assert a["id"] != b["id"]
    assert store.get_recipe(a["id"]) == a
    assert [r["name"] for r in store.list_recipes()] == ["alpha", "zeta"]

    time.sleep(0.002)
    updated = store.update_recipe(a["id"], body={"steps": [1, 1]})
    assert updated["name"] == "zeta" and updated["body"] == {"steps": [1, 1]}
    assert updated["created_at"] == a["created_at"]
    assert _parse(updated["updated_at"]) > _parse(a["updated_at"])
    renamed = store.update_recipe(a["id"], name="omega")
    assert renamed["name"] == "omega" and renamed["body"] == {"steps": [1, 1]}
    assert store.get_recipe(a["id"]) == renamed

    store.delete_recipe(a["id"])
    assert store.get_recipe(a["id"]) is None
    assert [r["id"] for r in store.list_recipes()] == [b["id"]]
    with pytest.raises(NotFound):
        store.delete_recipe(a["id"])
    with pytest.raises(NotFound):
        store.update_recipe(a["id"], name="x")


def test_duplicate_recipe_name_is_a_conflict_and_changes_nothing(store):
    first = store.create_recipe("stribeck", {"v": 1})
    other = store.create_recipe("other", {"v": 2})
    with pytest.raises(Conflict, match="stribeck"):
        store.create_recipe("stribeck", {"v": 99})
    with pytest.raises(Conflict, match="stribeck"):
        store.update_recipe(other["id"], name="stribeck", body={"v": 100})
    assert store.list_recipes() == [other, first]  # by name; neither changed
    assert len(store.list_recipes()) == 2
    # and the store still works after the refused writes
    assert store.create_recipe("third", {"v": 3})["name"] == "third"


def test_recipe_json_is_made_json_ready(store):
    body = {"gain": np.float64(2.5), "n": np.int64(3), "bad": math.nan,
            "arr": np.array([1.0, 2.0])}
    recipe = store.create_recipe("np", body)
    assert recipe["body"] == {"gain": 2.5, "n": 3, "bad": None, "arr": [1.0, 2.0]}
    assert store.get_recipe(recipe["id"])["body"] == recipe["body"]


def test_deleting_a_recipe_keeps_its_runs_and_their_snapshots(store):
    recipe = store.create_recipe("r", RECIPE)
    run = store.create_run(RECIPE, RIG, seed=3, recipe_id=recipe["id"])
    assert run["recipe_id"] == recipe["id"]
    store.delete_recipe(recipe["id"])
    kept = store.get_run(run["id"])
    assert kept["recipe_id"] is None
    assert kept["recipe_snapshot"] == RECIPE and kept["rig_snapshot"] == RIG


def test_on_delete_set_null_is_enforced_by_the_database(store):
    recipe = store.create_recipe("r", RECIPE)
    run = store.create_run(RECIPE, RIG, seed=3, recipe_id=recipe["id"])
    with store.engine.begin() as conn:  # behind the store's back: only the FK acts
        conn.execute(sa.text("DELETE FROM recipes WHERE id = :id"), {"id": recipe["id"]})
    assert store.get_run(run["id"])["recipe_id"] is None


# --- runs and the queue -----------------------------------------------------------------
def test_runs_are_queued_in_order(store):
    recipe = store.create_recipe("r", RECIPE)
    runs = [store.create_run(RECIPE, RIG, seed=s, recipe_id=recipe["id"]) for s in (1, 2, 3)]
    assert [r["status"] for r in runs] == ["queued"] * 3
    assert [r["queue_position"] for r in runs] == [1, 2, 3]
    assert [r["seed"] for r in runs] == [1, 2, 3]
    assert runs[0]["tuning_snapshot"] is None and runs[0]["summary"] is None
    assert runs[0]["started_at"] is None and runs[0]["ended_at"] is None
    assert store.next_queued_run()["id"] == runs[0]["id"]

    started = store.set_status(runs[0]["id"], "running", tuning_snapshot={"k_rf": 1.5})
    assert started["queue_position"] is None and started["tuning_snapshot"] == {"k_rf": 1.5}
    assert store.next_queued_run()["id"] == runs[1]["id"]
    late = store.create_run(RECIPE, RIG, seed=4)
    assert late["queue_position"] == 4  # behind everything still queued

    assert [r["id"] for r in store.list_runs("queued")] == [runs[1]["id"], runs[2]["id"],
                                                            late["id"]]
    assert [r["id"] for r in store.list_runs("running")] == [runs[0]["id"]]
    assert len(store.list_runs()) == 4
    with pytest.raises(ValueError):
        store.list_runs("cancelled")

    store.set_status(runs[1]["id"], "aborted", reason="cancelled by the operator")
    store.set_status(runs[2]["id"], "aborted")
    store.set_status(late["id"], "aborted")
    assert store.next_queued_run() is None


def test_create_run_with_an_unknown_recipe_is_not_found(store):
    with pytest.raises(NotFound):
        store.create_run(RECIPE, RIG, seed=1, recipe_id=12345)
    assert store.list_runs() == []


def test_the_transition_table_is_the_specified_one():
    assert set(RUN_STATUSES) == set(EXPECTED_TRANSITIONS)
    assert RUN_TRANSITIONS == EXPECTED_TRANSITIONS


@pytest.mark.parametrize("current,new", list(itertools.product(RUN_STATUSES, RUN_STATUSES)))
def test_every_status_pair_is_allowed_or_refused_per_the_table(store, current, new):
    run_id = _run_in(store, current)
    before = store.get_run(run_id)
    assert before["status"] == current
    if new in EXPECTED_TRANSITIONS[current]:
        after = store.set_status(run_id, new)
        assert after["status"] == new
        assert store.get_run(run_id)["status"] == new
    else:
        with pytest.raises(InvalidTransition) as info:
            store.set_status(run_id, new, reason="should not be written")
        assert isinstance(info.value, ValueError)
        message = str(info.value)
        assert repr(current) in message and repr(new) in message
        assert store.get_run(run_id) == before  # nothing changed


def test_set_status_stamps_start_and_end_and_takes_fields(store):
    run_id = store.create_run(RECIPE, RIG, seed=1)["id"]
    running = store.set_status(run_id, "running", current_step=0)
    assert running["started_at"] is not None and running["ended_at"] is None
    assert running["current_step"] == 0
    summary = {"status": "completed", "duration_s": 12.5, "mu": math.nan}
    done = store.set_status(run_id, "completed", summary=summary, current_step=6)
    assert done["status"] == "completed" and done["current_step"] == 6
    assert done["summary"] == {"status": "completed", "duration_s": 12.5, "mu": None}
    assert _parse(done["ended_at"]) >= _parse(done["started_at"])
    given = datetime(2024, 5, 1, 12, 0, tzinfo=UTC)
    other = store.create_run(RECIPE, RIG, seed=2)["id"]
    assert store.set_status(other, "aborted", ended_at=given)["ended_at"] == given.isoformat()


def test_set_status_refusals(store):
    run_id = store.create_run(RECIPE, RIG, seed=1)["id"]
    with pytest.raises(ValueError, match="unknown run status"):
        store.set_status(run_id, "cancelled")
    with pytest.raises(ValueError, match="unknown run field"):
        store.set_status(run_id, "running", colour="red")
    with pytest.raises(NotFound):
        store.set_status(999, "running")
    assert store.get_run(run_id)["status"] == "queued"


def test_update_run(store):
    run_id = store.create_run(RECIPE, RIG, seed=1)["id"]
    updated = store.update_run(run_id, current_step=2, reason="note",
                               tuning_snapshot={"k_rv": np.float64(0.5)})
    assert (updated["current_step"], updated["reason"]) == (2, "note")
    assert updated["tuning_snapshot"] == {"k_rv": 0.5}
    assert store.update_run(run_id) == updated
    with pytest.raises(ValueError, match="set_status"):
        store.update_run(run_id, status="completed")
    with pytest.raises(ValueError, match="unknown run field"):
        store.update_run(run_id, nonsense=1)
    with pytest.raises(NotFound):
        store.update_run(999, current_step=1)
    assert store.get_run(run_id) == updated


def test_mark_unfinished_interrupted(store):
    running = [_run_in(store, "running") for _ in range(2)]
    queued = [_run_in(store, "queued") for _ in range(3)]
    done = _run_in(store, "completed")
    failed = _run_in(store, "failed")
    before = {r["id"]: r for r in store.list_runs()}

    t0 = datetime.now(UTC)
    assert sorted(store.mark_unfinished_interrupted()) == running
    for run_id in running:
        run = store.get_run(run_id)
        assert run["status"] == "interrupted"
        assert run["reason"] == INTERRUPTED_REASON == "server stopped during the run"
        assert _parse(run["ended_at"]) >= t0
        assert run["started_at"] == before[run_id]["started_at"]
    for run_id in queued:
        run = store.get_run(run_id)
        assert run["status"] == "aborted"
        assert run["reason"] == QUEUE_CLEARED_REASON == "queue cleared at restart"
        assert run["queue_position"] is None
    assert store.get_run(done) == before[done]
    assert store.get_run(failed) == before[failed]
    assert store.next_queued_run() is None
    assert store.mark_unfinished_interrupted() == []  # idempotent


# --- trace ------------------------------------------------------------------------------
def test_trace_block_round_trip_float32_values_exact_time(store):
    run_id = _run_in(store, "running")
    blocks = [_block(i) for i in range(3)]
    # times a float32 could not hold: 10^4 s plus 2 ms steps plus an odd offset
    blocks[2][:, 0] = 1e4 + np.arange(BLOCK_ROWS) * PERIOD_S + 1e-9
    for i, b in enumerate(blocks):
        store.append_trace_blocks(run_id, [(i, b)])
    assert store.trace_row_count(run_id) == 1500
    got = list(store.iter_trace_rows(run_id))
    assert [g.shape for g in got] == [(BLOCK_ROWS, WIDTH)] * 3
    for g, b in zip(got, blocks, strict=True):
        assert g.dtype == np.float64
        assert np.array_equal(g[:, 0], b[:, 0])  # t_s bit-exact
        assert np.array_equal(g[:, 1], b[:, 1])  # the step column is exact too
        np.testing.assert_allclose(g[:, 2:], b[:, 2:], rtol=2**-23, atol=0)
        assert np.array_equal(g[:, 2:], b[:, 2:].astype(np.float32).astype(np.float64))
    assert float(got[2][0, 0]) == 1e4 + 1e-9


def test_trace_keeps_nan_values(store):
    run_id = _run_in(store, "running")
    b = _block(0, n_cols=6)
    b[:100, 5] = np.nan  # friction_coefficient below 5 N
    store.append_trace_blocks(run_id, [(0, b)])
    (got,) = list(store.iter_trace_rows(run_id))
    assert np.isnan(got[:100, 5]).all() and not np.isnan(got[100:, 5]).any()


def test_trace_block_refusals(store):
    run_id = _run_in(store, "running")
    store.append_trace_blocks(run_id, [(0, _block(0))])
    with pytest.raises(Conflict):
        store.append_trace_blocks(run_id, [(0, _block(0))])
    with pytest.raises(ValueError, match="columns"):
        store.append_trace_blocks(run_id, [(1, _block(1, n_cols=WIDTH - 1))])
    with pytest.raises(Conflict):  # one refused: none of the batch is stored
        store.append_trace_blocks(run_id, [(1, _block(1)), (0, _block(0))])
    assert store.trace_row_count(run_id) == BLOCK_ROWS
    with pytest.raises(ValueError, match="2-D"):
        store.append_trace_blocks(run_id, [(1, np.zeros(16))])
    with pytest.raises(NotFound):
        store.append_trace_blocks(999, [(0, _block(0))])
    with pytest.raises(NotFound):
        store.iter_trace_rows(999)
    with pytest.raises(ValueError, match="every"):
        store.iter_trace_rows(run_id, every=0)
    assert store.trace_row_count(run_id) == BLOCK_ROWS


def test_trace_windows_and_decimation_give_exact_row_counts(store):
    run_id = _run_in(store, "running")
    for i in range(10):  # 10 s: rows k = 0..4999, t = k * 2 ms
        store.append_trace_blocks(run_id, [(i, _block(i, n_cols=4))])
    assert store.trace_row_count(run_id) == 5000
    assert store.trace_row_count(_run_in(store, "queued")) == 0

    def rows(**kw) -> np.ndarray:
        blocks = list(store.iter_trace_rows(run_id, **kw))
        return np.concatenate(blocks) if blocks else np.empty((0, 4))

    all_rows = rows()
    assert all_rows.shape == (5000, 4)
    assert np.array_equal(all_rows[:, 0], np.arange(5000) * PERIOD_S)
    # bounds half-way between samples: no float ties
    w = rows(start_s=2.0009, end_s=3.0009)  # k = 1001..1500
    assert w.shape[0] == 500
    assert (w[0, 0], w[-1, 0]) == (1001 * PERIOD_S, 1500 * PERIOD_S)
    assert rows(start_s=9.5001).shape[0] == 249  # k = 4751..4999
    assert rows(end_s=0.0101).shape[0] == 6  # k = 0..5
    assert rows(start_s=0.9991, end_s=1.0031).shape[0] == 2  # k = 500, 501: across blocks
    assert rows(start_s=20.0).shape[0] == 0
    assert rows(start_s=3.0, end_s=2.0).shape[0] == 0
    # half-open: a sample exactly on end_s is not included, one exactly on start_s is
    assert rows(start_s=2.0, end_s=4.0).shape[0] == 1000
    assert rows(start_s=2.0, end_s=4.0)[0, 0] == 2.0

    # every: rows 0, every, 2*every, ... of the window, across block boundaries
    d = rows(every=7)
    assert d.shape[0] == math.ceil(5000 / 7) == 715
    assert np.array_equal(d[:, 0], np.arange(0, 5000, 7) * PERIOD_S)
    d = rows(start_s=2.0009, end_s=3.0009, every=3)  # 500 rows -> 167
    assert d.shape[0] == 167
    assert np.array_equal(d[:, 0], np.arange(1001, 1501, 3) * PERIOD_S)
    assert rows(every=5000).shape[0] == 1
    assert rows(every=10**6).shape[0] == 1
    np.testing.assert_allclose(d[:, 2:], np.concatenate(
        [_block(i, n_cols=4) for i in range(10)])[1001:1501:3, 2:], rtol=2**-23)


def test_iter_trace_rows_is_lazy(store):
    run_id = _run_in(store, "running")
    for i in range(40):
        store.append_trace_blocks(run_id, [(i, _block(i, n_cols=3))])
    it = store.iter_trace_rows(run_id)
    first = next(it)
    assert first.shape == (BLOCK_ROWS, 3)
    # blocks written after iteration began are still delivered (a live run's trace)
    store.append_trace_blocks(run_id, [(40, _block(40, n_cols=3))])
    assert sum(b.shape[0] for b in it) == 40 * BLOCK_ROWS


def test_one_hour_trace_3600_blocks_of_500_rows_of_every_column(store):
    run_id = _run_in(store, "running")
    n_blocks, n_cols = 3600, WIDTH
    template = np.random.default_rng(1).normal(0.0, 100.0, size=(BLOCK_ROWS, n_cols))
    k = np.arange(BLOCK_ROWS)
    t_start = time.perf_counter()
    for i in range(n_blocks):
        template[:, 0] = (i * BLOCK_ROWS + k) * PERIOD_S
        template[:, 1] = i
        store.append_trace_blocks(run_id, [(i, template)])
    assert store.trace_row_count(run_id) == 1_800_000

    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        n_rows = 0
        n_yields = 0
        last_t = None
        step_sum = 0.0
        for rows in store.iter_trace_rows(run_id):
            assert rows.shape[1] == n_cols
            n_rows += rows.shape[0]
            n_yields += 1
            last_t = rows[-1, 0]
            step_sum += rows[:, 1].sum()
        peak_growth = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    elapsed = time.perf_counter() - t_start

    assert n_rows == 1_800_000
    assert n_yields == n_blocks
    assert last_t == 1_799_999 * PERIOD_S
    assert step_sum == BLOCK_ROWS * n_blocks * (n_blocks - 1) / 2
    assert peak_growth < 50 * 2**20, f"iteration grew memory by {peak_growth / 2**20:.1f} MiB"
    print(f"one hour written and read back in {elapsed:.1f} s")  # speed: bench_server.py
    decimated = sum(r.shape[0] for r in store.iter_trace_rows(run_id, start_s=600.0,
                                                              end_s=1200.0, every=50))
    assert decimated == 300_000 // 50


# --- events -----------------------------------------------------------------------------
def test_events_round_trip_in_time_order(store):
    run_id = _run_in(store, "running")
    other = _run_in(store, "running")
    events = [
        {"t_s": 0.0, "kind": "run_started", "step": -1, "message": "run 'x' started"},
        {"t_s": 2.5, "kind": "limit", "step": 2, "message": "normal force",
         "data": {"force_n": np.float64(2000.0)}},
        {"t_s": 1.25, "kind": "step_started", "step": 1, "message": "force"},
    ]
    assert store.add_events(run_id, events) == 3
    assert store.add_events(other, [{"t_s": 0.5, "kind": "x", "step": None}]) == 1
    assert store.add_events(run_id, []) == 0
    got = store.list_events(run_id)
    assert [e["t_s"] for e in got] == [0.0, 1.25, 2.5]
    assert [e["kind"] for e in got] == ["run_started", "step_started", "limit"]
    assert got[2]["data"] == {"force_n": 2000.0} and got[0]["data"] == {}
    assert got[1]["step"] == 1 and got[1]["message"] == "force"
    assert all(e["run_id"] == run_id for e in got)
    assert [(e["step"], e["message"]) for e in store.list_events(other)] == [(None, "")]
    with pytest.raises(ValueError, match="unknown key"):
        store.add_events(run_id, [{"t_s": 1.0, "kind": "x", "colour": "red"}])
    with pytest.raises(ValueError, match="required"):
        store.add_events(run_id, [{"kind": "x"}])
    with pytest.raises(NotFound):
        store.add_events(999, events)
    assert len(store.list_events(run_id)) == 3


# --- results and profiles ---------------------------------------------------------------
def test_results_round_trip_and_replace(store):
    run_id = _run_in(store, "completed")
    assert store.get_results(run_id) is None
    figures = [{"index": 0, "type": "touchdown", "figures": {"overshoot_n": 3.5}},
               {"index": 1, "type": "force", "figures": {"rise_time_s": math.nan}}]
    points = {"sliding_speed_m_s": np.array([0.01, 0.1, 0.5]),
              "friction_coefficient": [0.31, 0.22, 0.18]}
    fit = {"mu_s": 0.32, "mu_c": 0.17, "v_s_m_s": 0.05, "delta": 2.0}
    profile = {"disk_angle_deg": [0.0, 180.0], "surface_height_um": [1.5, -1.5]}
    stored = store.set_results(run_id, figures, points, fit, profile)
    expected = {
        "run_id": run_id,
        "figures": [figures[0], {"index": 1, "type": "force", "figures": {"rise_time_s": None}}],
        "stribeck_points": {"sliding_speed_m_s": [0.01, 0.1, 0.5],
                            "friction_coefficient": [0.31, 0.22, 0.18]},
        "stribeck_fit": fit,
        "profile": profile,
    }
    assert stored == expected
    assert store.get_results(run_id) == expected

    replaced = store.set_results(run_id, [], None, None, None)
    assert replaced == {"run_id": run_id, "figures": [], "stribeck_points": None,
                        "stribeck_fit": None, "profile": None}
    assert store.get_results(run_id) == replaced
    with pytest.raises(ValueError, match="friction_coefficient"):
        store.set_results(run_id, [], {"sliding_speed_m_s": []}, None, None)
    with pytest.raises(NotFound):
        store.set_results(999, [], None, None, None)


def test_profiles_round_trip_and_latest_is_the_newest(store):
    run_a = _run_in(store, "completed")
    run_b = _run_in(store, "completed")
    assert store.latest_profile("rig-1") is None
    p1 = store.save_profile("rig-1", run_a, {"surface_height_um": [1.0, 2.0]})
    p2 = store.save_profile("rig-1", run_b, {"surface_height_um": [3.0, 4.0]})
    q1 = store.save_profile("rig-2", run_a, {"surface_height_um": [9.0]})
    assert p1["rig_key"] == "rig-1" and p1["run_id"] == run_a
    assert p1["body"] == {"surface_height_um": [1.0, 2.0]}
    _parse(p1["created_at"])
    assert store.latest_profile("rig-1") == p2
    assert store.latest_profile("rig-2") == q1
    assert store.latest_profile("rig-3") is None

    # newest by when it was recorded, not by id
    later = datetime.now(UTC) + timedelta(hours=1)
    with store.engine.begin() as conn:
        conn.execute(sa.text("UPDATE profiles SET created_at = :t WHERE id = :id"),
                     {"t": later.replace(tzinfo=None).isoformat(sep=" "), "id": p1["id"]})
    assert store.latest_profile("rig-1")["id"] == p1["id"]
    assert store.latest_profile("rig-1")["created_at"] == later.isoformat()

    unowned = store.save_profile("rig-4", None, {"surface_height_um": []})
    assert unowned["run_id"] is None
    with pytest.raises(NotFound):
        store.save_profile("rig-1", 999, {})


def test_model_versions_round_trip_and_the_active_one_is_activated_last(store):
    run_a = _run_in(store, "completed")
    body = {"source": "identified", "disk": {"inertia_kgm2": 0.031}}
    assert store.active_model_version("rig-1") is None  # nothing activated: nominal
    v1 = store.create_model_version("rig-1", run_a, body, {"disk": {"fit_rms": 0.1}})
    v2 = store.create_model_version("rig-1", None, {"source": "identified"})
    w1 = store.create_model_version("rig-2", run_a, body)
    assert v1["body"] == body and v1["figures"] == {"disk": {"fit_rms": 0.1}}
    assert v1["run_id"] == run_a and v1["activated_at"] is None and v2["figures"] is None
    _parse(v1["created_at"])
    assert store.active_model_version("rig-1") is None  # created is not activated

    store.activate_model_version(v2["id"])
    assert store.active_model_version("rig-1")["id"] == v2["id"]
    # back to the older one, at once: activated strictly later however fast the clock
    a1 = store.activate_model_version(v1["id"])
    assert store.active_model_version("rig-1") == a1
    assert _parse(a1["activated_at"]) > _parse(store.get_model_version(v2["id"])["activated_at"])
    assert store.active_model_version("rig-2") is None  # another rig's choice is its own
    store.activate_model_version(w1["id"])
    assert store.active_model_version("rig-1")["id"] == v1["id"]

    assert [v["id"] for v in store.list_model_versions("rig-1")] == [v2["id"], v1["id"]]
    assert [v["id"] for v in store.list_model_versions(limit=1, offset=1)] == [v2["id"]]
    assert store.count_model_versions() == 3 and store.count_model_versions("rig-2") == 1
    assert store.get_model_version(999) is None
    with pytest.raises(NotFound):
        store.activate_model_version(999)
    with pytest.raises(NotFound):
        store.create_model_version("rig-1", 999, body)


def test_a_run_records_the_model_version_that_tunes_it(store):
    version = store.create_model_version("rig-1", None, {"source": "identified"})
    run = store.create_run(RECIPE, RIG, seed=1, model_version_id=version["id"])
    assert store.get_run(run["id"])["model_version_id"] == version["id"]
    assert store.create_run(RECIPE, RIG, seed=1)["model_version_id"] is None  # nominal
    with pytest.raises(NotFound):
        store.create_run(RECIPE, RIG, seed=1, model_version_id=999)
    assert store.count_runs() == 2  # the refused one was not queued


@SQLITE_ONLY  # PostgreSQL's json type refuses such a row (the next test)
def test_a_model_version_whose_stored_text_is_not_json_reads_back_as_that_text(store):
    """A row edited by hand: its body and figures come back as the text, for the reader to
    refuse, and every query of the versions still answers (valid JSON reads as before)."""
    version = store.create_model_version("rig-1", None, {"source": "identified"}, {"a": 1})
    with store.engine.begin() as conn:
        conn.execute(sa.text("UPDATE rig_model_versions SET body = 'not json{', "
                             "figures = '[1,' WHERE id = :i"), {"i": version["id"]})
    got = store.get_model_version(version["id"])
    assert (got["body"], got["figures"]) == ("not json{", "[1,")
    assert [v["body"] for v in store.list_model_versions("rig-1")] == ["not json{"]
    store.activate_model_version(version["id"])
    assert store.active_model_version("rig-1")["body"] == "not json{"
    other = store.create_model_version("rig-1", None, {"source": "identified"}, None)
    assert store.get_model_version(other["id"])["body"] == {"source": "identified"}
    assert store.get_model_version(other["id"])["figures"] is None


@POSTGRESQL_ONLY
def test_postgresql_refuses_a_model_version_that_is_not_json(store):
    version = store.create_model_version("rig-1", None, {"source": "identified"})
    with pytest.raises(sa.exc.DataError), store.engine.begin() as conn:
        conn.execute(sa.text("UPDATE rig_model_versions SET body = 'not json{' WHERE id = :i"),
                     {"i": version["id"]})
    assert store.get_model_version(version["id"])["body"] == {"source": "identified"}


def test_the_database_itself_refuses_an_unknown_status(store):
    run_id = store.create_run(RECIPE, RIG, seed=1)["id"]
    with pytest.raises(sa.exc.IntegrityError), store.engine.begin() as conn:
        conn.execute(sa.text("UPDATE runs SET status = 'cancelled' WHERE id = :id"),
                     {"id": run_id})
    assert store.get_run(run_id)["status"] == "queued"


def test_runs_queued_from_several_threads_get_distinct_positions(store):
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=4) as pool:
        runs = list(pool.map(lambda s: store.create_run(RECIPE, RIG, seed=s), range(20)))
    assert sorted(r["queue_position"] for r in runs) == list(range(1, 21))
    # and a reader in one thread while another writes trace blocks
    run_id = runs[0]["id"]
    store.set_status(run_id, "running")

    def write() -> None:
        for i in range(20):
            store.append_trace_blocks(run_id, [(i, _block(i, n_cols=4))])

    with ThreadPoolExecutor(max_workers=2) as pool:
        writer = pool.submit(write)
        counts = [store.trace_row_count(run_id) for _ in range(20)]
        writer.result()
    assert counts == sorted(counts)
    assert store.trace_row_count(run_id) == 20 * BLOCK_ROWS

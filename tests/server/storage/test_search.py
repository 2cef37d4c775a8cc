"""A run's test section in the store, the history's search and filters, runs stored with the
first 14 trace columns read at today's width, and migration 0005 on a database of 0004 with
runs in it. On SQLite and on PostgreSQL (the `store` fixture; `empty_url` for the
migrations)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sqlalchemy as sa

from tests.server.storage.schema import schema_diff, tables_and_version
from tribo.controller.trace import FIRST_TRACE_COLUMNS, TRACE_COLUMNS
from tribo.server.results.csv_writer import format_rows
from tribo.server.storage import Conflict, Store
from tribo.server.storage.search import MAX_QUERY_WORDS, filter_keys, search_text

ROOT = Path(__file__).resolve().parents[3]
RIG = {"suspension": {"fitted": False}}
PIN_ON_STEEL = {"specimen": {"material": "AISI 52100 steel", "id": "P-017"},
                "counterface": {"material": "Grey cast iron", "id": "D-3"},
                "lubricant": "dry", "ambient": {"temperature_c": 22.5, "humidity_pct": 41.0},
                "operator": "Otto", "notes": "second run on this track\nno run-in",
                "tags": ["Series-A", "brake"]}


def _recipe(name: str) -> dict:
    return {"name": name, "steps": [{"type": "touchdown", "force_n": 100}]}


@pytest.fixture
def runs(store):
    """Five runs: the ids by name."""
    tests = {
        "steel-dry": PIN_ON_STEEL,
        "ptfe-oil": {"specimen": {"material": "PTFE"}, "counterface": {"material":
                     "AISI 52100 steel"}, "lubricant": "ISO VG 32 oil", "tags": ["series-b"],
                     "notes": "100% humidity chamber off"},
        "brass": {"specimen": {"material": "CuZn37 brass", "id": "P_1"}, "tags": ["brake"],
                  "lubricant": "Dry"},
        "bare": None,
        "steelish": {"specimen": {"material": "AISI 52100 steel, nitrided"}},
    }
    return {name: store.create_run(_recipe(name), RIG, 1, test=test)["id"]
            for name, test in tests.items()}


def _ids(store, limit=None, offset=0, newest_first=False, **search) -> list[int]:
    """The ids list_runs finds (count_runs counting them all, whatever the page)."""
    found = [r["id"] for r in store.list_runs(limit=limit, offset=offset,
                                              newest_first=newest_first, **search)]
    if limit is None and offset == 0:
        assert store.count_runs(**search) == len(found)
    return found


def test_the_test_section_is_kept_as_given_and_runs_without_one_have_none(store, runs):
    assert store.get_run(runs["steel-dry"])["test"] == PIN_ON_STEEL
    assert store.get_run(runs["bare"])["test"] is None
    (listed,) = [r for r in store.list_runs() if r["id"] == runs["steel-dry"]]
    assert listed["test"] == PIN_ON_STEEL


def test_q_matches_every_word_anywhere_ignoring_case(store, runs):
    assert _ids(store, q="52100") == [runs["steel-dry"], runs["ptfe-oil"], runs["steelish"]]
    assert _ids(store, q="52100 PTFE") == [runs["ptfe-oil"]]  # each word must match
    assert _ids(store, q="otto") == [runs["steel-dry"]]  # the operator
    assert _ids(store, q="RUN-IN") == [runs["steel-dry"]]  # the notes' second line
    assert _ids(store, q="d-3") == [runs["steel-dry"]]  # a counterface id
    assert _ids(store, q="brake") == [runs["steel-dry"], runs["brass"]]  # a tag
    assert _ids(store, q="bare") == [runs["bare"]]  # the recipe's name, without a test
    assert _ids(store, q="ptfe-oil ISO") == [runs["ptfe-oil"]]
    assert _ids(store, q="") == list(runs.values())
    assert _ids(store, q="nothing-like-it") == []


def test_q_takes_percent_and_underscore_literally(store, runs):
    assert _ids(store, q="100%") == [runs["ptfe-oil"]]
    assert _ids(store, q="p_1") == [runs["brass"]]  # not P-017 (_ is no wildcard)
    assert _ids(store, q="%") == [runs["ptfe-oil"]]
    assert _ids(store, q="_") == [runs["brass"]]


def test_filters_match_whole_values_ignoring_case(store, runs):
    # the specimen's or the counterface's material, the whole name only
    assert _ids(store, material="aisi 52100 STEEL") == [runs["steel-dry"], runs["ptfe-oil"]]
    assert _ids(store, material="AISI 52100") == []
    assert _ids(store, material="grey cast iron") == [runs["steel-dry"]]
    assert _ids(store, tag="BRAKE") == [runs["steel-dry"], runs["brass"]]
    assert _ids(store, tag="series") == []
    assert _ids(store, lubricant="dry") == [runs["steel-dry"], runs["brass"]]
    assert _ids(store, lubricant="iso vg 32 oil") == [runs["ptfe-oil"]]
    # combined with each other, with q and with the status, newest first
    assert _ids(store, material="AISI 52100 steel", tag="brake") == [runs["steel-dry"]]
    assert _ids(store, lubricant="dry", q="brass") == [runs["brass"]]
    assert _ids(store, status="queued", tag="brake", newest_first=True) == [
        runs["brass"], runs["steel-dry"]]
    assert _ids(store, status="running", tag="brake") == []
    assert _ids(store, tag="brake", limit=1, offset=1) == [runs["brass"]]
    assert store.count_runs(tag="brake") == 2


def test_the_search_is_per_rig_unless_every_rig_is_asked(store, runs):
    other = Store(store.url, rig_name="other")
    try:
        theirs = other.create_run(_recipe("elsewhere"), RIG, 1,
                                  test={"tags": ["brake"]})["id"]
        assert _ids(store, tag="brake") == [runs["steel-dry"], runs["brass"]]
        assert _ids(other, tag="brake") == [theirs]
        assert _ids(store, tag="brake", rig_name="*") == [runs["steel-dry"], runs["brass"],
                                                          theirs]
    finally:
        other.close()


def test_set_test_replaces_the_section_and_what_finds_the_run(store, runs):
    run_id = runs["bare"]
    changed = store.set_test(run_id, {"tags": ["re-measured"], "lubricant": "dry"})
    assert changed["test"] == {"tags": ["re-measured"], "lubricant": "dry"}
    assert _ids(store, tag="re-measured") == [run_id]
    assert run_id in _ids(store, lubricant="dry")
    assert _ids(store, q="bare re-measured") == [run_id]  # the recipe's name stays
    store.set_test(run_id, None)
    assert store.get_run(run_id)["test"] is None and _ids(store, tag="re-measured") == []
    other = Store(store.url, rig_name="other")
    try:
        with pytest.raises(Conflict):
            other.set_test(run_id, {"notes": "not mine"})
    finally:
        other.close()


def test_the_test_section_changes_only_with_its_search_texts(store, runs):
    for field in ("test", "search_text", "filter_keys"):
        with pytest.raises(ValueError, match=f"unknown run field.*{field}"):
            store.update_run(runs["bare"], **{field: "x"})


def test_search_values_are_bounded(store, runs):
    with pytest.raises(ValueError, match="at most 200 characters"):
        store.list_runs(q="x" * 201)
    with pytest.raises(ValueError, match=f"at most {MAX_QUERY_WORDS} words"):
        store.count_runs(q=" ".join("w" * (MAX_QUERY_WORDS + 1)))


def test_the_search_texts_of_a_test_section():
    text = search_text("Steel-Dry", PIN_ON_STEEL)
    assert text.split("\n") == ["steel-dry", "aisi 52100 steel", "p-017", "grey cast iron",
                                "d-3", "dry", "otto", "second run on this track",
                                "no run-in", "series-a", "brake"]
    assert filter_keys(PIN_ON_STEEL) == ("\nlubricant=dry\nmaterial=aisi 52100 steel\n"
                                         "material=grey cast iron\ntag=brake\ntag=series-a\n")
    assert filter_keys(None) == "" and search_text(None, None) == ""


# --- trace width ------------------------------------------------------------------------
def test_a_run_stored_with_the_first_14_columns_reads_back_at_full_width(store):
    assert FIRST_TRACE_COLUMNS == 14 and len(TRACE_COLUMNS) > FIRST_TRACE_COLUMNS
    run_id = store.create_run(_recipe("old"), RIG, 1)["id"]
    old = np.arange(2 * 500 * FIRST_TRACE_COLUMNS, dtype=np.float64).reshape(
        1000, FIRST_TRACE_COLUMNS) / 8  # exact in float32
    old[:, 0] = np.arange(1000) * 0.002
    store.append_trace_blocks(run_id, [(0, old[:500]), (1, old[500:])])
    got = np.concatenate(list(store.iter_trace_rows(run_id)))
    assert got.shape == (1000, len(TRACE_COLUMNS))
    assert np.array_equal(got[:, :FIRST_TRACE_COLUMNS], old)
    assert np.isnan(got[:, FIRST_TRACE_COLUMNS:]).all()
    # windows and decimation too
    (window,) = list(store.iter_trace_rows(run_id, start_s=0.5, end_s=0.51, every=2))
    assert window.shape == (3, len(TRACE_COLUMNS)) and np.isnan(window[:, -1]).all()
    # and the CSV the API streams and tribo run writes prints them as nan
    line = format_rows(got[:1]).decode().rstrip("\n").split(",")
    assert len(line) == len(TRACE_COLUMNS)
    assert line[FIRST_TRACE_COLUMNS:] == ["nan"] * (len(TRACE_COLUMNS) - FIRST_TRACE_COLUMNS)


# --- migration 0005 ---------------------------------------------------------------------
@pytest.fixture(params=["sqlite", "postgresql"])
def empty_url(request, tmp_path):
    """An empty database (no migration run), SQLite or PostgreSQL."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'old.db'}"
        return
    server = request.getfixturevalue("pg_server")
    url = server.create_database()
    yield url
    server.drop_database(url)


def _alembic(url: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(ROOT / "alembic.ini"), "-x", f"url={url}",
         *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_0005_upgrades_a_0004_database_with_runs_and_downgrades_back(empty_url, tmp_path):
    store = Store(empty_url)
    store.upgrade("0004")
    with store.engine.begin() as conn:
        for i, snapshot in enumerate([_recipe("Stribeck-200N"), _recipe("wear 10 km"),
                                      {"steps": []}]):
            run_id = conn.execute(sa.text(
                "INSERT INTO runs (rig_name, status, seed, created_at) VALUES ('default', "
                "'completed', :seed, '2026-12-01 10:00:00') RETURNING id"), {"seed": i}).scalar()
            conn.execute(sa.text(
                "INSERT INTO run_documents (run_id, recipe_snapshot, rig_snapshot) "
                "VALUES (:id, :recipe, '{}')"), {"id": run_id, "recipe": json.dumps(snapshot)})
    store.upgrade()
    assert schema_diff(empty_url) == []
    runs = store.list_runs()
    assert [r["test"] for r in runs] == [None, None, None]
    assert [r["id"] for r in store.list_runs(q="stribeck")] == [runs[0]["id"]]
    assert [r["id"] for r in store.list_runs(q="wear 10")] == [runs[1]["id"]]
    assert store.count_runs(q="km") == 1 and store.count_runs(tag="x") == 0
    store.close()

    down = _alembic(empty_url, "downgrade", "0004", cwd=tmp_path)
    assert down.returncode == 0, down.stderr
    assert tables_and_version(empty_url)[1] == ["0004"]
    engine = sa.create_engine(empty_url)
    try:
        with engine.connect() as conn:
            columns = {c["name"] for c in sa.inspect(conn).get_columns("run_documents")}
            count = conn.execute(sa.text("SELECT count(*) FROM run_documents")).scalar()
    finally:
        engine.dispose()
    assert columns == {"run_id", "recipe_snapshot", "rig_snapshot", "tuning_snapshot",
                       "summary"} and count == 3
    up = _alembic(empty_url, "upgrade", "head", cwd=tmp_path)
    assert up.returncode == 0, up.stderr
    assert schema_diff(empty_url) == []

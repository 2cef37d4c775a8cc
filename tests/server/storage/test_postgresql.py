"""PostgreSQL: the migrations up, down and checked (Store.upgrade and the alembic command
line), consoles starting together migrating one after the other, the column types and the
ids; then several rigs on one database: each store keeps its own queue, console events,
rig-model versions, disk profiles and start-up recovery (on SQLite as well: the same file
can be shared)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
import sqlalchemy as sa
from alembic.config import Config
from alembic.script import ScriptDirectory

from tests.server.storage.schema import schema_diff, tables_and_version
from tests.waiting import wait_until
from tribo.server.storage import INTERRUPTED_REASON, QUEUE_CLEARED_REASON, Conflict, NotFound, Store
from tribo.server.storage.core import lock_key as _lock_key
from tribo.server.storage.models import ALL_RIGS, DEFAULT_RIG_NAME, RIG_NAME_LENGTH, Base
from tribo.server.storage.store import MIGRATION_LOCK

ROOT = Path(__file__).resolve().parents[3]
TABLES = {"recipes", "runs", "run_documents", "trace_blocks", "events", "results", "profiles",
          "console_events", "rig_model_versions", "users", "api_tokens", "login_sessions",
          "audit_records"}
RECIPE = {"name": "r", "steps": [{"type": "touchdown", "force_n": 100}]}
RIG = {"suspension": {"fitted": False}}
WAIT_S = 60.0


@pytest.fixture
def pg_url(pg_server):
    """An empty PostgreSQL database of the test's own (no migration run)."""
    url = pg_server.create_database()
    yield url
    pg_server.drop_database(url)


def _script() -> ScriptDirectory:
    return ScriptDirectory.from_config(Config(str(ROOT / "alembic.ini")))


def _alembic(url: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(ROOT / "alembic.ini"), "-x", f"url={url}",
         *args], cwd=cwd, capture_output=True, text=True, timeout=120)


# --- migrations -------------------------------------------------------------------------
def test_store_upgrade_on_an_empty_postgresql_database_matches_the_models(pg_url):
    with Store(pg_url) as store:
        store.upgrade()
        store.upgrade()  # a second upgrade is a no-op, not an error
    tables, versions = tables_and_version(pg_url)
    assert tables == TABLES | {"alembic_version"}
    assert versions == [_script().get_current_head()]
    assert schema_diff(pg_url) == []


def test_the_postgresql_comparison_is_not_vacuous(pg_url):
    with Store(pg_url) as store:
        store.upgrade()
    extra = sa.MetaData()
    for table in Base.metadata.tables.values():
        table.to_metadata(extra)
    extra.tables["runs"].append_column(sa.Column("operator", sa.String(40)))
    extra.tables["trace_blocks"].c.n_rows.type = sa.BigInteger()
    kinds = sorted(d[0] if isinstance(d, tuple) else d[0][0] for d in schema_diff(pg_url, extra))
    assert kinds == ["add_column", "modify_type"]


def test_alembic_cli_upgrades_checks_and_downgrades_every_revision_on_postgresql(pg_url,
                                                                                tmp_path):
    up = _alembic(pg_url, "upgrade", "head", cwd=tmp_path)
    assert up.returncode == 0, up.stderr
    check = _alembic(pg_url, "check", cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    assert "No new upgrade operations detected" in check.stdout + check.stderr
    revisions = [r.revision for r in _script().walk_revisions()]  # head first
    for below in [*revisions[1:], "base"]:  # one revision down at a time, then back up
        down = _alembic(pg_url, "downgrade", below, cwd=tmp_path)
        assert down.returncode == 0, f"downgrade to {below}: {down.stderr}"
        assert tables_and_version(pg_url)[1] == ([] if below == "base" else [below])
    assert tables_and_version(pg_url)[0] == {"alembic_version"}
    again = _alembic(pg_url, "upgrade", "head", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert schema_diff(pg_url) == []


def test_offline_sql_for_postgresql_names_every_table(tmp_path):
    sql = _alembic("postgresql+psycopg://nobody@127.0.0.1:1/unused", "upgrade", "head",
                   "--sql", cwd=tmp_path)
    assert sql.returncode == 0, sql.stderr
    for table in TABLES:
        assert f"CREATE TABLE {table} " in sql.stdout
    assert "BYTEA" in sql.stdout and "TIMESTAMP WITH TIME ZONE" in sql.stdout


def test_runs_of_the_first_schema_keep_their_documents_through_0002_on_postgresql(pg_url):
    store = Store(pg_url)
    store.upgrade("0001")
    recipe = {"name": "old", "steps": [{"type": "lift_off"}]}
    with store.engine.begin() as conn:
        conn.execute(sa.text(
            "INSERT INTO runs (status, recipe_snapshot, rig_snapshot, tuning_snapshot, seed, "
            "created_at, summary) VALUES ('completed', :recipe, '{}', '{\"k_rf\": 0.01}', 3, "
            "'2026-12-01 10:00:00+00', '{\"samples\": 7}')"), {"recipe": json.dumps(recipe)})
    store.upgrade()
    (run,) = store.list_runs()
    assert run["recipe_snapshot"] == recipe and run["tuning_snapshot"] == {"k_rf": 0.01}
    assert run["summary"] == {"samples": 7} and run["rig_name"] == DEFAULT_RIG_NAME
    assert run["created_at"] == "2026-12-01T10:00:00+00:00"
    store.close()


def test_consoles_starting_together_migrate_one_after_the_other(pg_url):
    """While one holds the migration lock, the others wait for it (not race it); then
    each finds the schema at head, and there is one alembic_version row."""
    engine = sa.create_engine(pg_url)
    stores = [Store(pg_url) for _ in range(3)]
    errors: list[BaseException] = []

    def upgrade(store: Store) -> None:
        try:
            store.upgrade()
        except BaseException as exc:  # reported by the test, not lost in a thread
            errors.append(exc)

    threads = [threading.Thread(target=upgrade, args=(s,)) for s in stores]
    waiting = sa.text("SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' "
                      "AND NOT granted")
    try:
        with engine.connect() as holder:
            holder.execute(sa.select(sa.func.pg_advisory_lock(_lock_key(MIGRATION_LOCK))))
            for t in threads:
                t.start()
            with engine.connect() as probe:
                def all_waiting() -> bool:
                    count = probe.execute(waiting).scalar()
                    probe.rollback()
                    return count >= len(threads)

                wait_until(all_waiting, WAIT_S, "every upgrade waiting for the migration lock",
                           interval_s=0.01)
            assert tables_and_version(pg_url)[0] == set()  # nobody got past the lock
            holder.execute(sa.select(sa.func.pg_advisory_unlock(_lock_key(MIGRATION_LOCK))))
        for t in threads:
            t.join(WAIT_S)
        assert not errors, errors
        tables, versions = tables_and_version(pg_url)
        assert tables == TABLES | {"alembic_version"}
        assert versions == [_script().get_current_head()]
    finally:
        for s in stores:
            s.close()
        engine.dispose()


# --- types and ids on PostgreSQL --------------------------------------------------------
def test_postgresql_column_types_and_constraints(pg_server):
    url = pg_server.migrated_database()
    engine = sa.create_engine(url)
    try:
        inspector = sa.inspect(engine)
        types = {t: {c["name"]: type(c["type"]).__name__ for c in inspector.get_columns(t)}
                 for t in ("runs", "trace_blocks", "recipes", "rig_model_versions")}
        checks = {c["name"] for t in ("runs", "users") for c in inspector.get_check_constraints(t)}
        aware = {c["name"]: c["type"].timezone for c in inspector.get_columns("runs")
                 if type(c["type"]).__name__ == "TIMESTAMP"}
    finally:
        engine.dispose()
        pg_server.drop_database(url)
    assert types["trace_blocks"]["data"] == "BYTEA"
    assert types["trace_blocks"]["t0_s"] == "DOUBLE_PRECISION"
    assert types["runs"]["seed"] == "BIGINT" and types["runs"]["samples_lost"] == "BIGINT"
    assert types["runs"]["created_at"] == "TIMESTAMP" and types["recipes"]["body"] == "JSON"
    assert types["runs"]["rig_name"] == "VARCHAR"
    assert aware == {"created_at": True, "started_at": True, "ended_at": True}
    assert checks == {"ck_runs_status", "ck_users_role"}


def test_timestamps_are_utc_whatever_the_sessions_time_zone(pg_server):
    url = pg_server.migrated_database()
    tokyo = url + "?options=-c%20timezone%3DAsia%2FTokyo"
    try:
        with Store(tokyo) as store:
            with store.engine.connect() as conn:
                assert conn.exec_driver_sql("SHOW timezone").scalar() == "Asia/Tokyo"
            before = datetime.now(UTC)
            run = store.set_status(store.create_run(RECIPE, RIG, 1)["id"], "running")
            after = datetime.now(UTC)
            given = datetime(2024, 5, 1, 12, 0, tzinfo=UTC)
            ended = store.set_status(run["id"], "aborted", ended_at=given)
        started = datetime.fromisoformat(run["started_at"])
        assert started.utcoffset() == timedelta(0) and before <= started <= after
        assert ended["ended_at"] == "2024-05-01T12:00:00+00:00"
        with Store(url) as store:  # read back in another time zone: the same instants
            assert store.get_run(run["id"])["started_at"] == run["started_at"]
    finally:
        pg_server.drop_database(url)


def test_ids_beyond_postgresqls_integer_are_no_row_not_an_error(pg_server):
    url = pg_server.migrated_database()
    huge = 2**63 - 1
    try:
        with Store(url) as store:
            assert store.get_run(huge) is None and store.get_recipe(huge) is None
            assert store.get_model_version(huge) is None and store.get_results(huge) is None
            assert store.list_events(huge) == [] and store.trace_row_count(huge) == 0
            for call in (lambda: store.set_status(huge, "running"),
                         lambda: store.update_run(huge, reason="x"),
                         lambda: store.delete_recipe(huge),
                         lambda: store.iter_trace_rows(huge),
                         lambda: store.activate_model_version(huge),
                         lambda: store.create_run(RECIPE, RIG, 1, recipe_id=huge)):
                with pytest.raises(NotFound):
                    call()
            assert store.add_console_event("x", "y", run_id=huge)["run_id"] is None
    finally:
        pg_server.drop_database(url)


# --- several rigs on one database (SQLite and PostgreSQL) -------------------------------
@pytest.fixture
def two_rigs(db_url):
    """Two consoles' stores on one migrated database: rigs "rig-a" and "rig-b"."""
    a, b = Store(db_url, rig_name="rig-a"), Store(db_url, rig_name="rig-b")
    a.upgrade()
    yield a, b
    a.close()
    b.close()


def test_a_rig_name_is_1_to_64_letters_digits_dots_underscores_dashes(tmp_path):
    url = f"sqlite:///{tmp_path / 'x.db'}"
    for bad in ("", "*", "rig a", "rig/a", "ä", "x" * (RIG_NAME_LENGTH + 1), None, 3):
        with pytest.raises(ValueError, match="1 to 64 characters: letters, digits and . _ -"):
            Store(url, rig_name=bad)
    for good in ("a", "rig-A_1.2", "x" * RIG_NAME_LENGTH):
        with Store(url, rig_name=good) as store:
            assert store.rig_name == good
    assert Store(url).rig_name == DEFAULT_RIG_NAME == "default"


def test_each_rig_has_its_own_queue(two_rigs):
    a, b = two_rigs
    a_runs = [a.create_run(RECIPE, RIG, seed=s)["id"] for s in range(3)]
    b_runs = [b.create_run(RECIPE, RIG, seed=s, queued_by="cli")["id"] for s in range(2)]
    assert [a.get_run(i)["queue_position"] for i in a_runs] == [1, 2, 3]
    assert [b.get_run(i)["queue_position"] for i in b_runs] == [1, 2]  # not 4, 5
    assert a.get_run(a_runs[0])["rig_name"] == "rig-a"
    assert b.get_run(b_runs[0])["rig_name"] == "rig-b"
    assert (b.get_run(b_runs[0])["queued_by"], b.get_run(b_runs[0])["stopped_by"]) == ("cli",
                                                                                        None)
    assert a.next_queued_run()["id"] == a_runs[0] and b.next_queued_run()["id"] == b_runs[0]

    # listing: this rig's by default, another's by name, every rig's with ALL_RIGS
    assert [r["id"] for r in a.list_runs()] == a_runs
    assert [r["id"] for r in a.list_runs(rig_name="rig-b")] == b_runs
    assert [r["id"] for r in a.list_runs(rig_name=ALL_RIGS)] == sorted(a_runs + b_runs)
    assert a.list_runs(rig_name="rig-c") == []
    assert (a.count_runs("queued"), b.count_runs("queued")) == (3, 2)
    assert a.count_runs(rig_name=ALL_RIGS) == 5 and b.count_runs(rig_name="rig-a") == 3
    assert a.run_ids("queued") == a_runs and a.run_ids("queued", rig_name=ALL_RIGS) == sorted(
        a_runs + b_runs)
    with pytest.raises(ValueError, match="rig name"):
        a.list_runs(rig_name="no such/rig")

    # any rig's run reads by id; only its own console moves it
    assert b.get_run(a_runs[0])["id"] == a_runs[0]
    with pytest.raises(Conflict, match="rig-a"):
        b.set_status(a_runs[0], "aborted", reason="cancelled")
    with pytest.raises(Conflict, match="rig-a"):
        b.update_run(a_runs[0], reason="mine now")
    assert a.get_run(a_runs[0])["status"] == "queued"

    # starting one rig's run leaves the other's queue alone
    a.set_status(a_runs[0], "running")
    assert a.next_queued_run()["id"] == a_runs[1] and b.next_queued_run()["id"] == b_runs[0]
    assert b.create_run(RECIPE, RIG, seed=9)["queue_position"] == 3

    # clearing one rig's queue clears none of the other's
    assert a.clear_queue("emergency stop") == a_runs[1:]
    assert a.next_queued_run() is None
    assert b.count_runs("queued") == 3 and b.next_queued_run()["id"] == b_runs[0]


def test_queue_positions_of_one_rig_from_two_consoles_do_not_clash(db_url):
    """Two stores of the same rig (as two processes would be): each has its own
    in-process lock, so only the database's locking keeps the positions distinct."""
    stores = [Store(db_url, rig_name="rig-a") for _ in range(2)]
    stores[0].upgrade()
    try:
        with ThreadPoolExecutor(max_workers=6) as pool:
            runs = list(pool.map(lambda i: stores[i % 2].create_run(RECIPE, RIG, seed=i),
                                 range(30)))
        assert sorted(r["queue_position"] for r in runs) == list(range(1, 31))
    finally:
        for s in stores:
            s.close()


def test_start_up_recovery_marks_only_its_own_rigs_runs(two_rigs):
    a, b = two_rigs
    a_running = a.set_status(a.create_run(RECIPE, RIG, 1)["id"], "running")["id"]
    a_queued = a.create_run(RECIPE, RIG, 2)["id"]
    b_running = b.set_status(b.create_run(RECIPE, RIG, 3)["id"], "running")["id"]
    b_queued = b.create_run(RECIPE, RIG, 4)["id"]

    assert a.mark_unfinished_interrupted() == [a_running]  # rig-a's console restarted
    assert a.get_run(a_running)["status"] == "interrupted"
    assert a.get_run(a_running)["reason"] == INTERRUPTED_REASON
    assert a.get_run(a_queued)["reason"] == QUEUE_CLEARED_REASON
    # rig-b's console is still running its run, its queue untouched
    assert b.get_run(b_running)["status"] == "running"
    assert b.get_run(b_queued)["status"] == "queued" and b.next_queued_run()["id"] == b_queued


def test_each_rig_has_its_own_console_events(two_rigs):
    a, b = two_rigs
    a.add_console_event("estop", "emergency stop on a")
    b.add_console_event("estop", "emergency stop on b")
    b.add_console_event("estop_reset", "reset on b")
    assert [e["message"] for e in a.list_console_events()] == ["emergency stop on a"]
    assert [e["kind"] for e in b.list_console_events()] == ["estop_reset", "estop"]
    assert (a.count_console_events(), b.count_console_events()) == (1, 2)
    assert (a.count_console_events("estop"), b.count_console_events("estop")) == (1, 1)


def test_each_rig_has_its_own_disk_profiles(two_rigs):
    """Two rigs configured alike (the same rig_key) still have two disks."""
    a, b = two_rigs
    key = "same-config"
    assert a.latest_profile(key) is None
    pa = a.save_profile(key, None, {"surface_height_um": [1.0]})
    assert a.latest_profile(key) == pa and b.latest_profile(key) is None
    pb = b.save_profile(key, None, {"surface_height_um": [2.0]})
    assert a.latest_profile(key) == pa and b.latest_profile(key) == pb


def test_each_rig_has_its_own_model_versions(two_rigs):
    a, b = two_rigs
    key = "same-config"
    va = a.create_model_version(key, None, {"source": "identified", "rig": "a"})
    vb1 = b.create_model_version(key, None, {"source": "identified", "rig": "b"})
    vb2 = b.create_model_version(key, None, {"source": "identified", "rig": "b2"})
    assert [v["id"] for v in a.list_model_versions()] == [va["id"]]
    assert [v["id"] for v in b.list_model_versions(key)] == [vb2["id"], vb1["id"]]
    assert (a.count_model_versions(), b.count_model_versions(key)) == (1, 2)

    a.activate_model_version(va["id"])
    assert a.active_model_version(key)["id"] == va["id"]
    assert b.active_model_version(key) is None  # rig-a's choice is not rig-b's
    b.activate_model_version(vb1["id"])
    assert b.active_model_version(key)["id"] == vb1["id"]
    assert a.active_model_version(key)["id"] == va["id"]

    # any rig's version reads by id, but a rig neither activates nor runs on another's
    assert b.get_model_version(va["id"])["body"]["rig"] == "a"
    with pytest.raises(Conflict, match="rig-a"):
        b.activate_model_version(va["id"])
    with pytest.raises(Conflict, match="rig-a"):
        b.create_run(RECIPE, RIG, 1, model_version_id=va["id"])
    assert b.active_model_version(key)["id"] == vb1["id"] and b.count_runs() == 0
    assert a.create_run(RECIPE, RIG, 1, model_version_id=va["id"])["model_version_id"] == va["id"]

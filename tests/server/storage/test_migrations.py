"""Alembic on SQLite files (WAL, in-memory, the CLI's default data/tribo.db): `upgrade head`
on an empty database gives exactly the models' schema, from any CWD, through
Store.upgrade() and through the alembic command line. The same on PostgreSQL, with every
downgrade and the migration lock: test_postgresql.py."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import pytest
import sqlalchemy as sa
from alembic.config import Config
from alembic.script import ScriptDirectory

from tests.server.storage.schema import schema_diff, tables_and_version
from tribo.server.storage import Store
from tribo.server.storage.db import ALEMBIC_INI, MIGRATIONS_DIR
from tribo.server.storage.models import Base

ROOT = Path(__file__).resolve().parents[3]
TABLES = {"recipes", "runs", "run_documents", "trace_blocks", "events", "results", "profiles",
          "console_events", "rig_model_versions", "users", "api_tokens", "login_sessions",
          "audit_records"}


def _head() -> str:
    cfg = Config(str(ROOT / "alembic.ini"))
    return ScriptDirectory.from_config(cfg).get_current_head()


def _alembic(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(ROOT / "alembic.ini"), *args],
        cwd=cwd, capture_output=True, text=True, timeout=120)


@pytest.fixture
def elsewhere(tmp_path: Path) -> Path:
    """A working directory with no alembic.ini and no migrations/ in it."""
    d = tmp_path / "elsewhere"
    d.mkdir()
    return d


def test_the_store_finds_its_migrations_from_the_package_not_the_cwd():
    assert ALEMBIC_INI == ROOT / "alembic.ini" and ALEMBIC_INI.is_file()
    assert MIGRATIONS_DIR == ROOT / "migrations"
    assert (MIGRATIONS_DIR / "env.py").is_file()


def test_one_linear_history_with_a_single_head():
    script = ScriptDirectory.from_config(Config(str(ROOT / "alembic.ini")))
    assert len(script.get_heads()) == 1
    revisions = list(script.walk_revisions())
    assert revisions[-1].down_revision is None  # the initial revision


def test_store_upgrade_on_an_empty_database_matches_the_models(tmp_path, elsewhere,
                                                                monkeypatch):
    monkeypatch.chdir(elsewhere)
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    store = Store(url)
    store.upgrade()
    store.upgrade()  # a second upgrade is a no-op, not an error
    store.close()
    tables, versions = tables_and_version(url)
    assert tables == TABLES | {"alembic_version"}
    assert versions == [_head()]
    assert schema_diff(url) == []
    assert not (elsewhere / "data").exists()  # the Store's URL was used, not the default


def test_the_comparison_is_not_vacuous(tmp_path):
    """compare_metadata does see a difference when there is one (so [] above means equal)."""
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    with Store(url) as store:
        store.upgrade()
    extra = sa.MetaData()
    for table in Base.metadata.tables.values():
        table.to_metadata(extra)
    sa.Table("not_migrated", extra, sa.Column("id", sa.Integer, primary_key=True))
    extra.tables["runs"].append_column(sa.Column("operator", sa.String(40)))
    diff = schema_diff(url, extra)
    kinds = sorted(d[0] for d in diff if isinstance(d, tuple))
    assert kinds == ["add_column", "add_table"]


def test_alembic_cli_from_another_cwd_upgrades_checks_and_downgrades(tmp_path, elsewhere):
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    up = _alembic("-x", f"url={url}", "upgrade", "head", cwd=elsewhere)
    assert up.returncode == 0, up.stderr
    tables, versions = tables_and_version(url)
    assert tables == TABLES | {"alembic_version"}
    assert versions == [_head()]
    assert schema_diff(url) == []
    check = _alembic("-x", f"url={url}", "check", cwd=elsewhere)
    assert check.returncode == 0, check.stderr
    assert "No new upgrade operations detected" in check.stdout + check.stderr

    down = _alembic("-x", f"url={url}", "downgrade", "base", cwd=elsewhere)
    assert down.returncode == 0, down.stderr
    tables, versions = tables_and_version(url)
    assert tables == {"alembic_version"} and versions == []
    again = _alembic("-x", f"url={url}", "upgrade", "head", cwd=elsewhere)
    assert again.returncode == 0, again.stderr
    assert schema_diff(url) == []


def test_alembic_cli_default_url_is_data_tribo_db_under_the_cwd(elsewhere):
    up = _alembic("upgrade", "head", cwd=elsewhere)
    assert up.returncode == 0, up.stderr
    db = elsewhere / "data" / "tribo.db"
    assert db.is_file()
    assert schema_diff(f"sqlite:///{db}") == []


def test_the_cli_leaves_a_wal_database(tmp_path, elsewhere):
    db = tmp_path / "wal.db"
    assert _alembic("-x", f"url=sqlite:///{db}", "upgrade", "head", cwd=elsewhere).returncode == 0
    engine = sa.create_engine(f"sqlite:///{db}")  # plain engine: no connect event of ours
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
    engine.dispose()


def test_offline_sql_names_every_table(elsewhere):
    sql = _alembic("-x", "url=sqlite:///unused.db", "upgrade", "head", "--sql", cwd=elsewhere)
    assert sql.returncode == 0, sql.stderr
    for table in TABLES:
        assert f"CREATE TABLE {table} " in sql.stdout
    assert not (elsewhere / "unused.db").exists()


def test_in_memory_store_is_migrated_in_place():
    """Store.upgrade() hands its own connection to env.py: the same in-memory database."""
    with Store("sqlite://") as store:
        store.upgrade()
        recipe = store.create_recipe("in-memory", {"steps": []})
        assert store.get_recipe(recipe["id"])["name"] == "in-memory"


def test_store_upgrade_leaves_the_applications_logging_alone(tmp_path):
    app_log = logging.getLogger("tribo.test.app")
    root_level = logging.getLogger().level
    with Store(f"sqlite:///{tmp_path / 'log.db'}") as store:
        store.upgrade()
    assert app_log.disabled is False
    assert logging.getLogger().level == root_level


def test_runs_of_the_first_schema_keep_their_documents_through_0002(tmp_path):
    """0002 moves the snapshots and summaries out of the runs' rows: a database written by
    the first wave keeps them, readable through the store, and comes back on downgrade."""
    url = f"sqlite:///{tmp_path / 'old.db'}"
    store = Store(url)
    store.upgrade("0001")
    recipe = {"name": "old", "steps": [{"type": "lift_off"}]}
    with store.engine.begin() as conn:
        conn.exec_driver_sql(
            "INSERT INTO runs (status, recipe_snapshot, rig_snapshot, tuning_snapshot, seed, "
            "created_at, summary) VALUES ('completed', ?, '{}', '{\"k_rf\": 0.01}', 3, "
            "'2026-12-01 10:00:00', '{\"samples\": 7}')", (json.dumps(recipe),))
    store.upgrade()
    (run,) = store.list_runs()
    assert run["recipe_snapshot"] == recipe and run["rig_snapshot"] == {}
    assert run["tuning_snapshot"] == {"k_rf": 0.01} and run["summary"] == {"samples": 7}
    assert run["samples_lost"] is None and run["estimated_duration_s"] is None
    assert schema_diff(url) == []
    store.close()
    proc = _alembic("-x", f"url={url}", "downgrade", "0001", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    engine = sa.create_engine(url)
    with engine.connect() as conn:
        row = conn.exec_driver_sql("SELECT recipe_snapshot, summary FROM runs").one()
    engine.dispose()
    assert json.loads(row[0]) == recipe and json.loads(row[1]) == {"samples": 7}

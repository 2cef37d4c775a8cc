"""A PostgreSQL server of the tests' own: Debian's binaries, a throw-away cluster in a temp
folder, listening on 127.0.0.1 only (a free port, trust authentication for local TCP, the
unix socket in that folder), one fresh database per test copied from a migrated template.

    server = PostgresServer.start(find_bin_dir())
    url = server.migrated_database()      # postgresql+psycopg://postgres@127.0.0.1:PORT/tN
    ...
    server.drop_database(url)
    server.stop()

initdb and the server refuse to run as root: as root (CI, this machine) they run as the
`postgres` system user that Debian's package creates.
"""

from __future__ import annotations

import glob
import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import threading
from pathlib import Path

import pytest
from sqlalchemy.engine import make_url

BIN_GLOB = "/usr/lib/postgresql/*/bin"
MISSING = "PostgreSQL server binaries not found: apt-get install postgresql"
SERVER_USER = "postgres"
TEMPLATE = "tribo_template"
START_TIMEOUT_S = 60
FAST_SETTINGS = {"fsync": "off", "synchronous_commit": "off", "full_page_writes": "off"}
"""For the tests only: a crash loses nothing they need (the cluster is thrown away)."""

SQLITE_ONLY = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
"""A test about SQLite itself (its pragmas, WAL, files, the alembic CLI on a file): the
`db_url` fixture (and so `store` and `client`) gives it SQLite only."""
POSTGRESQL_ONLY = pytest.mark.parametrize("db_url", ["postgresql"], indirect=True)
"""A test of what PostgreSQL alone does: `db_url`, `store` and `client` on PostgreSQL only."""


def find_bin_dir() -> Path | None:
    """The newest installed PostgreSQL's bin folder (initdb, pg_ctl), or None."""
    found = [Path(d) for d in glob.glob(BIN_GLOB)
             if (Path(d) / "initdb").is_file() and (Path(d) / "pg_ctl").is_file()]
    if not found:
        return None
    return max(found, key=lambda d: int(d.parent.name) if d.parent.name.isdigit() else 0)


def bin_dir_or_skip() -> Path:
    """The binaries; outside CI, a skip naming the package when they are missing; in CI
    (CI=true) a failure, so a CI machine without PostgreSQL cannot pass by skipping."""
    bin_dir = find_bin_dir()
    if bin_dir is None:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"{MISSING} (CI is set: the PostgreSQL tests must run)", pytrace=False)
        pytest.skip(MISSING)
    return bin_dir


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_server_user() -> list[str]:
    """The prefix that runs a command as the postgres user when we are root."""
    if os.geteuid() != 0:
        return []
    if shutil.which("runuser") is None:
        raise RuntimeError("running as root needs runuser (util-linux) to start PostgreSQL "
                           f"as the {SERVER_USER!r} user")
    return ["runuser", "-u", SERVER_USER, "--"]


class PostgresServer:
    """One PostgreSQL cluster and its server, for one test session (or one benchmark)."""

    def __init__(self, bin_dir: Path, base: Path, port: int) -> None:
        self.bin_dir = bin_dir
        self.base = base
        self.data = base / "data"
        self.socket_dir = base / "socket"
        self.log = base / "server.log"
        self.port = port
        self._names = itertools.count(1)
        self._lock = threading.Lock()
        self._template_ready = False

    # --- life cycle ---------------------------------------------------------------------
    @classmethod
    def start(cls, bin_dir: Path, settings: dict[str, str] | None = None,
              attempts: int = 3) -> PostgresServer:
        """initdb a cluster in a new temp folder and start its server; `settings` are extra
        `-c name=value` options (e.g. FAST_SETTINGS). A port taken between choosing it and
        listening on it is retried with another."""
        base = Path(tempfile.mkdtemp(prefix="tribo-pg-"))
        server = cls(bin_dir, base, 0)
        server.socket_dir.mkdir()
        prefix = _as_server_user()
        if prefix:
            user = pwd.getpwnam(SERVER_USER)
            for path in (base, server.socket_dir):
                os.chown(path, user.pw_uid, user.pw_gid)
        try:
            server._run(prefix, "initdb", "-D", str(server.data), "-U", "postgres",
                        "--auth-local=trust", "--auth-host=trust", "-E", "UTF8",
                        "--locale=C.UTF-8", "--no-sync")
            for attempt in range(attempts):
                server.port = _free_port()
                options = {"listen_addresses": "127.0.0.1", "port": str(server.port),
                           "unix_socket_directories": str(server.socket_dir),
                           "timezone": "UTC", "max_connections": "200", **(settings or {})}
                opts = " ".join(f"-c {k}={v}" for k, v in options.items())
                proc = server._run(prefix, "pg_ctl", "-D", str(server.data), "-l",
                                   str(server.log), "-w", "-t", str(START_TIMEOUT_S),
                                   "-o", opts, "start", check=False)
                if proc.returncode == 0:
                    return server
                if attempt == attempts - 1:
                    raise RuntimeError(f"PostgreSQL did not start: {proc.stdout}{proc.stderr}"
                                       f"\n{server._log_tail()}")
        except BaseException:
            shutil.rmtree(base, ignore_errors=True)
            raise
        raise AssertionError("unreachable")

    def stop(self) -> None:
        """Stop the server (fast: its sessions are ended) and delete the cluster."""
        try:
            if (self.data / "postmaster.pid").exists():
                self._run(_as_server_user(), "pg_ctl", "-D", str(self.data), "-m", "fast",
                          "-w", "stop", check=False)
        finally:
            shutil.rmtree(self.base, ignore_errors=True)

    def _run(self, prefix: list[str], tool: str, *args: str,
             check: bool = True) -> subprocess.CompletedProcess:
        proc = subprocess.run([*prefix, str(self.bin_dir / tool), *args], capture_output=True,
                              text=True, timeout=START_TIMEOUT_S + 30, cwd=self.base)
        if check and proc.returncode != 0:
            raise RuntimeError(f"{tool} failed ({proc.returncode}): {proc.stdout}{proc.stderr}")
        return proc

    def _log_tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log.read_text().splitlines()[-lines:])
        except OSError:
            return ""

    # --- databases ----------------------------------------------------------------------
    def url(self, database: str = "postgres") -> str:
        """The SQLAlchemy URL of one of the server's databases (psycopg 3)."""
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{database}"

    def execute(self, sql: str, database: str = "postgres") -> None:
        """One statement in autocommit (CREATE/DROP DATABASE cannot run in a transaction)."""
        import psycopg

        with psycopg.connect(host="127.0.0.1", port=self.port, user="postgres",
                             dbname=database, autocommit=True) as conn:
            conn.execute(sql)

    def create_database(self, template: str = "template1") -> str:
        """A new database (empty: template1), its URL."""
        name = f"t{next(self._names)}"
        self.execute(f'CREATE DATABASE "{name}" TEMPLATE "{template}"')
        return self.url(name)

    def migrated_database(self) -> str:
        """A new database at the newest migration: a copy of a template migrated once per
        server, so a test pays for a file copy, not for the migrations."""
        with self._lock:
            if not self._template_ready:
                from tribo.server.storage import Store

                self.execute(f'CREATE DATABASE "{TEMPLATE}"')
                with Store(self.url(TEMPLATE)) as store:
                    store.upgrade()
                self._template_ready = True
        return self.create_database(TEMPLATE)

    def drop_database(self, url: str) -> None:
        """Drop a test's database, ending any session a test left open on it."""
        name = make_url(url).database
        self.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

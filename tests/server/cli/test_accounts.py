"""`tribo user ...` and `tribo token ...` on the console's database, and `tribo serve`'s
refusal to open the network without an admin."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest

from tribo.server.cli import main
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts
from tribo.server.storage.audit import AuditLog

TRIBO = Path(sys.executable).with_name("tribo")


@pytest.fixture
def db(tmp_path):
    return f"sqlite:///{tmp_path / 'tribo.db'}"


def tribo(monkeypatch, capsys, *argv: str, stdin: str = "") -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_users_are_added_listed_and_removed_and_each_change_is_audited(db, monkeypatch,
                                                                          capsys):
    code, out, _ = tribo(monkeypatch, capsys, "user", "list", "--db", db)
    assert code == 0 and "no accounts" in out
    code, out, _ = tribo(monkeypatch, capsys, "user", "add", "ada", "--role", "admin",
                         "--password-stdin", "--db", db, stdin="long enough pass\n")
    assert (code, out.strip()) == (0, "added ada (admin)")
    code, out, _ = tribo(monkeypatch, capsys, "user", "add", "bot", "--role", "operator",
                         "--no-password", "--db", db)
    assert code == 0
    code, out, _ = tribo(monkeypatch, capsys, "user", "list", "--db", db)
    rows = [line.split("\t") for line in out.splitlines()]
    assert [(r[0], r[1], r[2]) for r in rows] == [("ada", "admin", "password"),
                                                  ("bot", "operator", "tokens only")]
    code, out, _ = tribo(monkeypatch, capsys, "user", "remove", "bot", "--db", db)
    assert code == 0 and "removed bot" in out
    with Store(db) as store:
        trail = AuditLog(store.engine, store.rig_name).list()
        assert [(r["action"], r["target"], r["actor"], r["via"]) for r in trail] == [
            ("user.remove", "user bot", "cli", "cli"), ("user.add", "user bot", "cli", "cli"),
            ("user.add", "user ada", "cli", "cli")]
        hashed = Accounts(store.engine).password_hash("ada")[1]
        assert hashed.startswith("$argon2id$") and "long enough pass" not in hashed


def test_a_token_is_printed_as_the_last_line_works_and_is_revoked(db, monkeypatch, capsys):
    tribo(monkeypatch, capsys, "user", "add", "bot", "--role", "operator", "--no-password",
          "--db", db)
    code, out, _ = tribo(monkeypatch, capsys, "token", "create", "--user", "bot", "--label",
                         "nightly", "--db", db)
    assert code == 0
    token = out.splitlines()[-1]
    assert token.startswith("tribo_")
    with Store(db) as store:
        assert Accounts(store.engine).token_owner(token)[0]["name"] == "bot"
    code, out, _ = tribo(monkeypatch, capsys, "token", "list", "--db", db)
    assert out.split("\t")[:3] == ["1", "bot", "valid"] and token not in out
    code, out, _ = tribo(monkeypatch, capsys, "token", "revoke", "1", "--db", db)
    assert code == 0 and "revoked" in out
    with Store(db) as store:
        assert Accounts(store.engine).token_owner(token) is None


@pytest.mark.parametrize("argv, stdin, message", [
    (["user", "add", "a b", "--role", "admin", "--no-password"], "",
     "tribo: NAME: an account name is 1 to 64 characters"),
    (["user", "add", "ada", "--role", "admin", "--password-stdin"], "short\n",
     "tribo: password: at least 8 characters"),
    (["user", "add", "ada", "--role", "admin"], "",
     "tribo: no terminal to ask the password on: give it with --password-stdin"),
    (["user", "remove", "nobody"], "", "tribo: no account named 'nobody'"),
    (["token", "create", "--user", "nobody"], "", "tribo: no account named 'nobody'"),
    (["token", "revoke", "7"], "", "tribo: no token 7"),
    (["user", "list", "--rig-name", "a b"], "", "tribo: --rig-name: a rig name is"),
])
def test_refusals_are_one_line_and_exit_2(db, monkeypatch, capsys, argv, stdin, message):
    code, out, err = tribo(monkeypatch, capsys, *argv, "--db", db, stdin=stdin)
    assert code == 2 and err.startswith(message) and err.count("\n") == 1, err


def test_a_duplicate_account_is_refused_with_exit_2(db, monkeypatch, capsys):
    args = ("user", "add", "ada", "--role", "viewer", "--no-password", "--db", db)
    assert tribo(monkeypatch, capsys, *args)[0] == 0
    code, _, err = tribo(monkeypatch, capsys, *args)
    assert code == 2 and err == "tribo: an account named 'ada' exists already\n"


def test_serve_on_the_network_without_an_admin_exits_with_one_line(tmp_path, db):
    proc = subprocess.run([str(TRIBO), "serve", "--host", "0.0.0.0", "--db", db],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("tribo: --host 0.0.0.0: no admin account exists")
    assert f"tribo user add NAME --role admin --db {db}" in proc.stderr
    # an operator is not enough
    subprocess.run([str(TRIBO), "user", "add", "otto", "--role", "operator", "--no-password",
                    "--db", db], check=True, capture_output=True, timeout=60)
    again = subprocess.run([str(TRIBO), "serve", "--host", "0.0.0.0", "--db", db],
                           capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert again.returncode == 2 and "no admin account exists" in again.stderr


def test_serve_refuses_half_a_tls_configuration(tmp_path, db, monkeypatch, capsys):
    code, _, err = tribo(monkeypatch, capsys, "serve", "--db", db, "--ssl-certfile",
                         str(tmp_path / "cert.pem"))
    assert code == 2 and err == ("tribo: --ssl-certfile and --ssl-keyfile go together: "
                                 "give both\n")
    code, _, err = tribo(monkeypatch, capsys, "serve", "--db", db, "--ssl-certfile",
                         str(tmp_path / "cert.pem"), "--ssl-keyfile", str(tmp_path / "k.pem"))
    assert code == 2 and "no such file" in err


def test_serve_announces_the_local_mode_which_ends_once_an_account_exists(tmp_path):
    from tests.liveserver import LiveServer

    server = LiveServer(tmp_path)
    try:
        log = server.log_path.read_text()
        assert "local mode: no account exists" in log, log
        assert server.api("GET", "/api/auth/me").json()["via"] == "local"
        subprocess.run([str(TRIBO), "user", "add", "ada", "--role", "admin", "--no-password",
                        "--db", f"sqlite:///{tmp_path / 'tribo.db'}"], check=True,
                       capture_output=True, timeout=60)
        assert server.api("GET", "/api/auth/me").status_code == 401  # at once, no restart
    finally:
        server.stop()

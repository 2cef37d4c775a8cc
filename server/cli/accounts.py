"""`tribo user ...` and `tribo token ...`: accounts and API tokens, on the database that
`tribo serve` uses (the same --db / --data-dir defaults). Every change leaves an audit
record by `cli`."""

from __future__ import annotations

import argparse
import getpass
import sys
from pathlib import Path

from tribo.server.auth.identity import CLI
from tribo.server.auth.roles import Role
from tribo.server.cli.input import InputError

ROLE_NAMES = tuple(role.value for role in Role)
DB_HELP = "SQLAlchemy URL (default: SQLite in --data-dir, as `tribo serve`)"


def database_url(db: str | None, data_dir: str) -> str:
    """The URL --db names, else the SQLite file of --data-dir (the folder made if missing)."""
    if db is not None:
        return db
    data = Path(data_dir)
    try:
        data.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError([f"{data}: cannot make the data folder: {exc.strerror}"]) from None
    return f"sqlite:///{(data / 'tribo.db').resolve()}"


def open_store(url: str, rig_name: str | None = None):
    """The store of `url`, upgraded to the newest migration; a bad URL is one line."""
    # lazy: the store (SQLAlchemy, numpy) only for the commands that open the database
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError, OperationalError

    from tribo.server.storage import Store
    from tribo.server.storage.core import check_rig_name
    from tribo.server.storage.models import DEFAULT_RIG_NAME

    try:
        rig_name = check_rig_name(DEFAULT_RIG_NAME if rig_name is None else rig_name)
    except ValueError as exc:
        raise InputError([f"--rig-name: {exc}"]) from None
    try:
        store = Store(url, rig_name=rig_name)
    except (ArgumentError, NoSuchModuleError, ValueError) as exc:
        raise InputError([f"--db {url}: not a database URL this console can use ({exc})"]
                         ) from None
    try:
        store.upgrade()
    except OperationalError as exc:
        raise InputError([f"--db {url}: cannot open the database "
                          f"({str(exc.orig).strip().splitlines()[0]})"]) from None
    return store


def _stores(args: argparse.Namespace):
    # lazy: the store (SQLAlchemy) only for the commands that open the database
    from tribo.server.storage.accounts import Accounts
    from tribo.server.storage.audit import AuditLog

    store = open_store(database_url(args.db, args.data_dir), args.rig_name)
    return store, Accounts(store.engine), AuditLog(store.engine, store.rig_name)


def _audit(audit, action: str, target: str, **detail) -> None:
    audit.append(actor=CLI, via=CLI, action=action, status_code=200, target=target,
                 detail=detail or None)


def _read_password(from_stdin: bool) -> str:
    # lazy: argon2 only when a password is set
    from tribo.server.auth.passwords import password_problem

    if from_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
    else:
        if not sys.stdin.isatty():
            raise InputError(["no terminal to ask the password on: give it with "
                              "--password-stdin"])
        password = getpass.getpass("password: ")
        if getpass.getpass("again: ") != password:
            raise InputError(["the two passwords differ"])
    problem = password_problem(password)
    if problem is not None:
        raise InputError([f"password: {problem}"])
    return password


def cmd_user_add(args: argparse.Namespace) -> int:
    # lazy: argon2 and the store (SQLAlchemy) only when an account is added
    from tribo.server.auth.passwords import hash_password
    from tribo.server.storage.accounts import check_user_name
    from tribo.server.storage.errors import Conflict

    try:
        check_user_name(args.name)
    except ValueError as exc:
        raise InputError([f"NAME: {exc}"]) from None
    password_hash = None if args.no_password else hash_password(
        _read_password(args.password_stdin))
    store, accounts, audit = _stores(args)
    with store:
        try:
            user = accounts.add_user(args.name, args.role, password_hash)
        except Conflict as exc:
            raise InputError([str(exc)]) from None
        _audit(audit, "user.add", f"user {user['name']}", role=user["role"])
    print(f"added {user['name']} ({user['role']})")
    return 0


def cmd_user_list(args: argparse.Namespace) -> int:
    store, accounts, _ = _stores(args)
    with store:
        users = accounts.list_users()
    if not users:
        print("no accounts: the console runs in its local mode on loopback")
    for u in users:
        print(f"{u['name']}\t{u['role']}\t{'password' if u['has_password'] else 'tokens only'}"
              f"\t{u['created_at']}")
    return 0


def cmd_user_remove(args: argparse.Namespace) -> int:
    # lazy: the store (SQLAlchemy) only for the commands that open the database
    from tribo.server.storage.errors import Conflict, NotFound

    store, accounts, audit = _stores(args)
    with store:
        try:
            user = accounts.remove_user(args.name)
        except (Conflict, NotFound) as exc:
            raise InputError([str(exc)]) from None
        _audit(audit, "user.remove", f"user {user['name']}")
    print(f"removed {user['name']}, its sessions and tokens")
    return 0


def cmd_token_create(args: argparse.Namespace) -> int:
    # lazy: the store (SQLAlchemy) only for the commands that open the database
    from tribo.server.storage.errors import NotFound

    store, accounts, audit = _stores(args)
    with store:
        try:
            record, secret = accounts.create_token(args.user, args.label, CLI)
        except (NotFound, ValueError) as exc:
            raise InputError([str(exc)]) from None
        _audit(audit, "token.create", f"token {record['id']}", user=args.user,
               label=args.label)
    print(f"token {record['id']} of {record['user']}: shown this once, send it as "
          "`Authorization: Bearer TOKEN`")
    print(secret)
    return 0


def cmd_token_list(args: argparse.Namespace) -> int:
    store, accounts, _ = _stores(args)
    with store:
        tokens = accounts.list_tokens()
    for t in tokens:
        state = f"revoked {t['revoked_at']}" if t["revoked_at"] else "valid"
        print(f"{t['id']}\t{t['user']}\t{state}\t{t['label']}")
    return 0


def cmd_token_revoke(args: argparse.Namespace) -> int:
    # lazy: the store (SQLAlchemy) only for the commands that open the database
    from tribo.server.storage.errors import NotFound

    store, accounts, audit = _stores(args)
    with store:
        try:
            record = accounts.revoke_token(args.id)
        except NotFound as exc:
            raise InputError([str(exc)]) from None
        _audit(audit, "token.revoke", f"token {record['id']}", user=record["user"])
    print(f"token {record['id']} of {record['user']} revoked")
    return 0


def _token_id(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 2**63 - 1:
        raise argparse.ArgumentTypeError(f"ID is a token's number (1 or more), got {text!r}")
    return int(text)


def _database_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", metavar="URL", help=DB_HELP)
    p.add_argument("--data-dir", default="data", help="folder of the default SQLite database "
                   "(default ./data)")
    p.add_argument("--rig-name", metavar="NAME", help="the rig whose audit trail records "
                   "the change (default: default)")


def register(sub: argparse._SubParsersAction) -> None:
    """`tribo user add|list|remove` and `tribo token create|list|revoke`."""
    u = sub.add_parser("user", help="accounts of the console (lab-wide)",
                       description="Accounts: viewer (reads and downloads), operator (runs, "
                       "aborts, recipes, E-STOP and reset, commissioning), admin (rig "
                       "configuration, model activation, accounts, tokens, the audit trail).")
    us = u.add_subparsers(dest="user_command", required=True, metavar="add|list|remove")
    a = us.add_parser("add", help="add an account (asks its password twice)")
    a.add_argument("name", metavar="NAME")
    a.add_argument("--role", required=True, choices=ROLE_NAMES)
    how = a.add_mutually_exclusive_group()
    how.add_argument("--password-stdin", action="store_true",
                     help="read the password from the first line of standard input")
    how.add_argument("--no-password", action="store_true",
                     help="an account that cannot log in, for API tokens only")
    _database_options(a)
    a.set_defaults(func=cmd_user_add)
    ls = us.add_parser("list", help="list the accounts")
    _database_options(ls)
    ls.set_defaults(func=cmd_user_list)
    rm = us.add_parser("remove", help="remove an account with its sessions and tokens")
    rm.add_argument("name", metavar="NAME")
    _database_options(rm)
    rm.set_defaults(func=cmd_user_remove)

    t = sub.add_parser("token", help="API tokens for automation",
                       description="Bearer tokens (Authorization: Bearer TOKEN) acting as an "
                       "account; stored only as a digest, shown once.")
    ts = t.add_subparsers(dest="token_command", required=True, metavar="create|list|revoke")
    c = ts.add_parser("create", help="create a token; prints it as the last line")
    c.add_argument("--user", required=True, metavar="NAME", help="the account it acts as")
    c.add_argument("--label", default="", help="what it is for")
    _database_options(c)
    c.set_defaults(func=cmd_token_create)
    tl = ts.add_parser("list", help="list the tokens (never their secrets)")
    _database_options(tl)
    tl.set_defaults(func=cmd_token_list)
    r = ts.add_parser("revoke", help="revoke a token: it stops working at once")
    r.add_argument("id", type=_token_id, metavar="ID")
    _database_options(r)
    r.set_defaults(func=cmd_token_revoke)

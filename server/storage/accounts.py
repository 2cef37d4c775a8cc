"""Accounts, API tokens and browser sessions in the console's database.

Accounts are lab-wide: every rig's console on one database shares them. Secrets are kept
only as digests (`server.auth.secrets`), passwords only as argon2id hashes.
"""

from __future__ import annotations

import re
from datetime import timedelta
from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from tribo.controller.text import RULE, refused_character
from tribo.server.auth.roles import Role
from tribo.server.auth.secrets import TOKEN_PREFIX, digest, new_secret
from tribo.server.storage.errors import Conflict, NotFound
from tribo.server.storage.models import ApiToken, LoginSession, User
from tribo.server.storage.records import OwnerRecord, TokenRecord, UserRecord
from tribo.server.storage.types import UTCDateTime, iso, utcnow

NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._@-]{0,63}")
NAME_RULE = "1 to 64 characters: letters, digits and . _ @ - (not first)"
RESERVED_NAMES = frozenset({"local", "cli", "anonymous"})
"""Names the audit trail gives to who is not an account."""
LABEL_LENGTH = 200


def check_user_name(name: str) -> str:
    """`name` if it is a valid account name; ValueError naming the rule otherwise."""
    if not isinstance(name, str) or NAME_PATTERN.fullmatch(name) is None:
        raise ValueError(f"an account name is {NAME_RULE}")
    if name.lower() in RESERVED_NAMES:
        raise ValueError(f"{name!r} is reserved (the audit trail's name for "
                         f"{'the local mode' if name.lower() == 'local' else 'no account'})")
    return name


def _user_dict(u: User) -> UserRecord:
    return {"id": u.id, "name": u.name, "role": u.role, "created_at": iso(u.created_at),
            "has_password": u.password_hash is not None}


def _token_dict(t: ApiToken, user_name: str) -> TokenRecord:
    return {"id": t.id, "user": user_name, "label": t.label, "created_at": iso(t.created_at),
            "created_by": t.created_by, "revoked_at": iso(t.revoked_at)}


_OWNER_COLUMNS = (User.id, User.name, User.role)
_TOKEN_OWNER = (sa.select(*_OWNER_COLUMNS, ApiToken.id.label("token_id"))
                .join(ApiToken, ApiToken.user_id == User.id)
                .where(ApiToken.token_hash == sa.bindparam("digest"),
                       ApiToken.revoked_at.is_(None)))
_SESSION_OWNER = (sa.select(*_OWNER_COLUMNS).join(LoginSession, LoginSession.user_id == User.id)
                  .where(LoginSession.token_hash == sa.bindparam("digest"),
                         LoginSession.expires_at > sa.bindparam("now", type_=UTCDateTime())))
_HAS_USERS = sa.select(sa.exists().where(User.id.is_not(None)))


ACCOUNTS_LOCK_KEY = 0x7472_6962_6F00_0001
"""PostgreSQL's advisory lock of the account removals (any 64-bit number no other lock of
the database uses: "trib" o, 1)."""


def _serialise(s: Session) -> None:
    """Make the session's transaction the only one changing accounts until it ends: the
    last-admin rule reads the admins, then removes one, and two removals in between each
    other would both see another admin left. PostgreSQL: a transaction-scoped advisory
    lock (READ COMMITTED then reads what the previous holder committed). SQLite: a write
    as the transaction's first statement takes the database's write lock at once (a
    `SELECT ... FOR UPDATE` is a no-op there), so the other waits for it (the driver's
    busy timeout) and then reads what it committed."""
    if s.get_bind().dialect.name == "postgresql":
        s.execute(sa.select(sa.func.pg_advisory_xact_lock(ACCOUNTS_LOCK_KEY)))
    else:
        s.execute(sa.update(User).where(User.role == Role.ADMIN).values(role=User.role)
                  .execution_options(synchronize_session=False))


def _owner(row: Any) -> OwnerRecord:
    return {"id": row.id, "name": row.name, "role": row.role}


class Accounts:
    """The accounts of the database behind `engine`."""

    def __init__(self, engine: sa.Engine) -> None:
        self._engine = engine
        self._sessions = sessionmaker(engine, expire_on_commit=False)

    # --- accounts -----------------------------------------------------------------------
    def add_user(self, name: str, role: Role | str, password_hash: str | None) -> UserRecord:
        """A new account; a name already taken raises Conflict and changes nothing."""
        check_user_name(name)
        with self._sessions() as s:
            user = User(name=name, role=Role(role).value, password_hash=password_hash)
            s.add(user)
            try:
                s.commit()
            except IntegrityError:
                raise Conflict(f"an account named {name!r} exists already") from None
            return _user_dict(user)

    def list_users(self) -> list[UserRecord]:
        with self._sessions() as s:
            return [_user_dict(u) for u in s.scalars(sa.select(User).order_by(User.name))]

    def get_user(self, name: str) -> UserRecord | None:
        with self._sessions() as s:
            user = s.scalar(sa.select(User).where(User.name == name))
            return None if user is None else _user_dict(user)

    def password_hash(self, name: str) -> tuple[UserRecord, str | None] | None:
        """The account and its password hash, for a login (None: no such account)."""
        with self._sessions() as s:
            user = s.scalar(sa.select(User).where(User.name == name))
            return None if user is None else (_user_dict(user), user.password_hash)

    def remove_user(self, name: str) -> UserRecord:
        """Remove an account with its sessions and tokens. The last admin cannot be removed
        while other accounts remain (nobody could manage them): Conflict. Removals run one
        at a time (`_serialise`), so two admins removing each other at once leave one."""
        with self._sessions() as s:
            _serialise(s)
            user = s.scalar(sa.select(User).where(User.name == name))
            if user is None:
                raise NotFound(f"no account named {name!r}")
            if user.role == Role.ADMIN:
                admins = s.scalar(sa.select(sa.func.count()).where(User.role == Role.ADMIN))
                others = s.scalar(sa.select(sa.func.count()).where(User.id != user.id))
                if admins == 1 and others:
                    raise Conflict(f"{name!r} is the last admin: add another admin before "
                                   "removing it")
            gone = _user_dict(user)
            s.execute(sa.delete(ApiToken).where(ApiToken.user_id == user.id))
            s.execute(sa.delete(LoginSession).where(LoginSession.user_id == user.id))
            s.delete(user)
            s.commit()
            return gone

    def has_users(self) -> bool:
        with self._engine.connect() as conn:
            return conn.execute(_HAS_USERS).scalar() is True

    def count_admins(self) -> int:
        with self._sessions() as s:
            return s.scalar(sa.select(sa.func.count()).where(User.role == Role.ADMIN)) or 0

    # --- API tokens ---------------------------------------------------------------------
    def create_token(self, user_name: str, label: str = "",
                     created_by: str | None = None) -> tuple[TokenRecord, str]:
        """A new token of `user_name`: its record and the secret (shown once, never
        stored)."""
        if len(label) > LABEL_LENGTH or refused_character(label) is not None:
            raise ValueError(f"a token's label is at most {LABEL_LENGTH} characters, {RULE}")
        secret = new_secret(TOKEN_PREFIX)
        with self._sessions() as s:
            user = s.scalar(sa.select(User).where(User.name == user_name))
            if user is None:
                raise NotFound(f"no account named {user_name!r}")
            token = ApiToken(user_id=user.id, token_hash=digest(secret), label=label,
                             created_by=created_by)
            s.add(token)
            s.commit()
            return _token_dict(token, user.name), secret

    def list_tokens(self) -> list[TokenRecord]:
        with self._sessions() as s:
            rows = s.execute(sa.select(ApiToken, User.name).join(User)
                             .order_by(ApiToken.id)).all()
            return [_token_dict(t, name) for t, name in rows]

    def revoke_token(self, token_id: int) -> TokenRecord:
        """Revoke a token: from this commit on, it authenticates nothing (revoking it
        again changes nothing)."""
        with self._sessions() as s:
            row = s.execute(sa.select(ApiToken, User.name).join(User)
                            .where(ApiToken.id == token_id)).first()
            if row is None:
                raise NotFound(f"no token {token_id}")
            token, name = row
            if token.revoked_at is None:
                token.revoked_at = utcnow()
                s.commit()
            return _token_dict(token, name)

    def token_owner(self, secret: str) -> tuple[OwnerRecord, int] | None:
        """The account of an unrevoked token and the token's id (None: not a valid token).
        One Core statement on a pooled connection (no ORM session): it runs on every
        request."""
        with self._engine.connect() as conn:
            row = conn.execute(_TOKEN_OWNER, {"digest": digest(secret)}).first()
        return None if row is None else (_owner(row), row.token_id)

    # --- browser sessions ---------------------------------------------------------------
    def open_session(self, user_id: int, ttl_s: float) -> str:
        """A new session of `user_id` for `ttl_s`: the cookie's secret. Expired sessions
        are purged on the way."""
        secret = new_secret()
        now = utcnow()
        with self._sessions() as s:
            s.execute(sa.delete(LoginSession).where(LoginSession.expires_at < now))
            s.add(LoginSession(user_id=user_id, token_hash=digest(secret), created_at=now,
                               expires_at=now + timedelta(seconds=ttl_s)))
            s.commit()
        return secret

    def session_owner(self, secret: str) -> OwnerRecord | None:
        """The account of an unexpired session (None: unknown, expired or logged out)."""
        with self._engine.connect() as conn:
            row = conn.execute(_SESSION_OWNER, {"digest": digest(secret),
                                                "now": utcnow()}).first()
        return None if row is None else _owner(row)

    def close_session(self, secret: str) -> None:
        with self._sessions() as s:
            s.execute(sa.delete(LoginSession).where(LoginSession.token_hash == digest(secret)))
            s.commit()

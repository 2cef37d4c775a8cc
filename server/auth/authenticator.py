"""Who is asking, from a request's credentials: a bearer token, a session cookie, or the
local mode. Looked up in the database on every request, so a revoked token or a closed
session stops working at once, on every console of the database.

Should the database not answer, credentials seen valid within FALLBACK_S still are (and
the local mode stays as it was): an emergency stop must not depend on the database.
Others get 503.

An emergency stop's check (`identify_urgent`) does not wait for the database when the
credentials were seen valid within FALLBACK_S: they are taken as they were (stopping is
always safe) and looked up again in threads of its own, so that a revoked credential stops
at most once more. Credentials refused by a look-up are forgotten at once. Credentials not
seen lately are looked up in those threads, as any request's are."""

from __future__ import annotations

import asyncio
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import anyio
from sqlalchemy.exc import SQLAlchemyError

from tribo.server.auth.config import SESSION_COOKIE, AuthConfig, is_loopback, split_host
from tribo.server.auth.identity import LOCAL, Identity
from tribo.server.auth.roles import Role
from tribo.server.auth.secrets import digest
from tribo.server.auth.throttle import LoginThrottle

LOOKUP_THREADS = 4
"""Threads of their own for the look-ups: a thread pool busy with downloads does not
delay who-is-asking (and so an emergency stop)."""
HASH_THREADS = 2
"""argon2 hashes at once (64 MiB each): a burst of logins cannot take every CPU and GiBs
beside the control process."""


URGENT_THREADS = 2
"""Threads that look up only an emergency stop's credentials: a storm of other requests,
which fills LOOKUP_THREADS, never delays a stop's check (two: two people pressing at once)."""

FALLBACK_S = 300.0
"""How long credentials seen valid still are while the database does not answer."""


class AccountLookup(Protocol):
    """What who-is-asking needs of the account store: `server.storage.accounts.Accounts` is
    one. Stated here so that auth imports nothing of storage (which builds on auth's roles
    and secrets); the login and logout routes reach the store through it too."""

    def has_users(self) -> bool: ...

    def token_owner(self, secret: str) -> tuple[dict[str, Any], int] | None: ...

    def session_owner(self, secret: str) -> dict[str, Any] | None: ...

    def password_hash(self, name: str) -> tuple[dict[str, Any], str | None] | None: ...

    def open_session(self, user_id: int, ttl_s: float) -> str: ...

    def close_session(self, secret: str) -> None: ...


class Unauthorized(Exception):
    """Credentials were given and are not valid (-> 401 with the message)."""


class Unavailable(Exception):
    """The database does not answer, and the credentials were not seen valid lately (503)."""


class Authenticator:
    def __init__(self, accounts: AccountLookup, config: AuthConfig) -> None:
        self.accounts = accounts
        self.config = config
        self.throttle = LoginThrottle()
        self._limiter: anyio.CapacityLimiter | None = None
        self._seen: dict[str, tuple[Identity, float]] = {}
        self._seen_lock = threading.Lock()
        self._no_users: bool | None = None
        self._hash_limiter: anyio.CapacityLimiter | None = None
        self._urgent = ThreadPoolExecutor(URGENT_THREADS, thread_name_prefix="tribo-estop-auth")

    async def hashing(self, fn, *args):
        """`fn(*args)` (an argon2 hash or verification) in the hashing threads."""
        if self._hash_limiter is None:
            self._hash_limiter = anyio.CapacityLimiter(HASH_THREADS)
        return await anyio.to_thread.run_sync(fn, *args, limiter=self._hash_limiter)

    def local_mode_active(self) -> bool:
        """The console is in its local mode now (loopback only, no account exists)."""
        if not self.config.local_mode:
            return False
        try:
            self._no_users = not self.accounts.has_users()
        except SQLAlchemyError:
            if self._no_users is None:
                raise Unavailable("the database does not answer") from None
        return self._no_users

    def _remember(self, key: str, identity: Identity) -> Identity:
        with self._seen_lock:
            self._seen[key] = (identity, time.monotonic())
            if len(self._seen) > 10_000:
                self._seen.pop(next(iter(self._seen)))
        return identity

    def _forget(self, key: str) -> None:
        with self._seen_lock:
            self._seen.pop(key, None)

    def _seen_recently(self, key: str) -> Identity | None:
        with self._seen_lock:
            identity, at = self._seen.get(key, (None, -FALLBACK_S))
        return identity if time.monotonic() - at <= FALLBACK_S else None

    def _recalled(self, key: str) -> Identity:
        with self._seen_lock:
            identity, at = self._seen.get(key, (None, -FALLBACK_S))
        if identity is None or time.monotonic() - at > FALLBACK_S:
            raise Unavailable("the database does not answer, and these credentials were "
                              "not seen lately")
        return identity

    def identify_sync(self, authorization: str | None, session: str | None,
                      client_host: str | None, host: str | None = None) -> Identity | None:
        """The identity behind these credentials; None: none given (or an unknown or
        expired session cookie, which counts as none). Raises Unauthorized for a bad
        token, Unavailable when the database does not answer (see FALLBACK_S). The local
        mode needs a loopback client and a loopback Host (`host`): behind a reverse proxy
        on this machine, requests name the proxy's host and never act as the local admin."""
        if authorization:
            scheme, _, secret = authorization.partition(" ")
            if scheme.lower() != "bearer" or not secret.strip():
                raise Unauthorized("the Authorization header must be `Bearer TOKEN`")
            key = "token:" + digest(secret.strip())
            try:
                owner = self.accounts.token_owner(secret.strip())
            except SQLAlchemyError:
                return self._recalled(key)
            if owner is None:
                self._forget(key)
                raise Unauthorized("the bearer token is not valid (unknown or revoked)")
            user, token_id = owner
            return self._remember(key, Identity(user["name"], Role(user["role"]), "token",
                                                user["id"], token_id))
        if session:
            key = "session:" + digest(session)
            try:
                user = self.accounts.session_owner(session)
            except SQLAlchemyError:
                return self._recalled(key)
            if user is not None:
                return self._remember(key, Identity(user["name"], Role(user["role"]),
                                                    "session", user["id"]))
            self._forget(key)
        if is_loopback(client_host) and (host is None or is_loopback(split_host(host)[0])) and (
                self.local_mode_active()):
            return Identity(LOCAL, Role.ADMIN, "local")
        return None

    def recall(self, authorization: str | None, session: str | None,
               client_host: str | None, host: str | None = None) -> Identity | None:
        """The identity these credentials had when last seen valid within FALLBACK_S
        (the local mode as last seen), without the database; None: not seen lately."""
        if authorization:
            scheme, _, secret = authorization.partition(" ")
            if scheme.lower() == "bearer" and secret.strip():
                return self._seen_recently("token:" + digest(secret.strip()))
            return None
        if session:
            identity = self._seen_recently("session:" + digest(session))
            if identity is not None:
                return identity
        if (self.config.local_mode and self._no_users and is_loopback(client_host)
                and (host is None or is_loopback(split_host(host)[0]))):
            return Identity(LOCAL, Role.ADMIN, "local")
        return None

    async def identify_urgent(self, headers, cookies, client_host: str | None
                              ) -> Identity | None:
        """`identify` for an emergency stop (see the module docstring): credentials seen
        valid lately are taken at once, on the event loop, and looked up again behind the
        answer; others are looked up in URGENT_THREADS, never behind other requests."""
        args = (headers.get("authorization"), cookies.get(SESSION_COOKIE), client_host,
                headers.get("host"))
        recalled = self.recall(*args)
        lookup = asyncio.get_running_loop().run_in_executor(self._urgent, self.identify_sync,
                                                            *args)
        if recalled is None:
            return await lookup
        lookup.add_done_callback(lambda f: f.cancelled() or f.exception())  # seen, not raised
        return recalled

    async def identify(self, headers, cookies, client_host: str | None) -> Identity | None:
        if self._limiter is None:
            self._limiter = anyio.CapacityLimiter(LOOKUP_THREADS)
        return await anyio.to_thread.run_sync(
            self.identify_sync, headers.get("authorization"), cookies.get(SESSION_COOKIE),
            client_host, headers.get("host"), limiter=self._limiter)


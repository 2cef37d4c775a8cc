"""Who is asking, from a request's credentials: a bearer token, a session cookie, or the
local mode. Looked up in the database on every request, so a revoked token or a closed
session stops working at once, on every console of the database."""

from __future__ import annotations

import anyio

from server.auth.config import SESSION_COOKIE, AuthConfig, is_loopback
from server.auth.identity import LOCAL, Identity
from server.auth.roles import Role
from server.auth.throttle import LoginThrottle
from server.storage.accounts import Accounts

LOOKUP_THREADS = 4
"""Threads of their own for the look-ups: a thread pool busy with downloads does not
delay who-is-asking (and so an emergency stop)."""
HASH_THREADS = 2
"""argon2 hashes at once (64 MiB each): a burst of logins cannot take every CPU and GiBs
beside the control process."""


class Unauthorized(Exception):
    """Credentials were given and are not valid (-> 401 with the message)."""


class Authenticator:
    def __init__(self, accounts: Accounts, config: AuthConfig) -> None:
        self.accounts = accounts
        self.config = config
        self.throttle = LoginThrottle()
        self._limiter: anyio.CapacityLimiter | None = None
        self._hash_limiter: anyio.CapacityLimiter | None = None

    async def hashing(self, fn, *args):
        """`fn(*args)` (an argon2 hash or verification) in the hashing threads."""
        if self._hash_limiter is None:
            self._hash_limiter = anyio.CapacityLimiter(HASH_THREADS)
        return await anyio.to_thread.run_sync(fn, *args, limiter=self._hash_limiter)

    def local_mode_active(self) -> bool:
        """The console is in its local mode now (loopback only, no account exists)."""
        return self.config.local_mode and not self.accounts.has_users()

    def identify_sync(self, authorization: str | None, session: str | None,
                      client_host: str | None) -> Identity | None:
        """The identity behind these credentials; None: none given (or an unknown or
        expired session cookie, which counts as none). Raises Unauthorized for a bad
        token."""
        if authorization:
            scheme, _, secret = authorization.partition(" ")
            if scheme.lower() != "bearer" or not secret.strip():
                raise Unauthorized("the Authorization header must be `Bearer TOKEN`")
            owner = self.accounts.token_owner(secret.strip())
            if owner is None:
                raise Unauthorized("the bearer token is not valid (unknown or revoked)")
            user, token_id = owner
            return Identity(user["name"], Role(user["role"]), "token", user["id"], token_id)
        if session:
            user = self.accounts.session_owner(session)
            if user is not None:
                return Identity(user["name"], Role(user["role"]), "session", user["id"])
        if is_loopback(client_host) and self.local_mode_active():
            return Identity(LOCAL, Role.ADMIN, "local")
        return None

    async def identify(self, headers, cookies, client_host: str | None) -> Identity | None:
        if self._limiter is None:
            self._limiter = anyio.CapacityLimiter(LOOKUP_THREADS)
        return await anyio.to_thread.run_sync(
            self.identify_sync, headers.get("authorization"), cookies.get(SESSION_COOKIE),
            client_host, limiter=self._limiter)

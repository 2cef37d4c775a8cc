"""The role each route needs, as a FastAPI dependency: `dependencies=[OPERATOR]`.

Every route of the console declares one (PUBLIC for the login and the health check); the
OpenAPI document names it per operation (`x-required-role`), and a test walks the document
so that no route is left open by accident.
"""

from __future__ import annotations

from fastapi import Depends, HTTPException, WebSocketException
from starlette.requests import HTTPConnection
from starlette.status import WS_1008_POLICY_VIOLATION

from tribo.server.auth.authenticator import Authenticator, Unauthorized, Unavailable
from tribo.server.auth.identity import Identity
from tribo.server.auth.roles import Role, allows

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
LOGIN_HINT = "log in (POST /api/auth/login) or send an API token (Authorization: Bearer)"


def _refuse(conn: HTTPConnection, status: int, message: str) -> Exception:
    if conn.scope["type"] == "websocket":
        return WebSocketException(WS_1008_POLICY_VIOLATION, message[:120])
    headers = {"WWW-Authenticate": 'Bearer realm="tribo"'} if status == 401 else None
    return HTTPException(status, message, headers=headers)


class Need:
    """A dependency that lets through accounts of `role` or above (None: anyone); `urgent`:
    the emergency stop's, checked in threads of its own without waiting long for the
    database (`Authenticator.identify_urgent`)."""

    def __init__(self, role: Role | None, urgent: bool = False) -> None:
        self.role = role
        self.urgent = urgent

    async def __call__(self, conn: HTTPConnection) -> Identity | None:
        if self.role is None:
            return None
        auth: Authenticator = conn.app.state.auth
        try:
            identify = auth.identify_urgent if self.urgent else auth.identify
            identity = await identify(conn.headers, conn.cookies,
                                      conn.client.host if conn.client else None)
        except Unauthorized as exc:
            raise _refuse(conn, 401, str(exc)) from None
        except Unavailable as exc:
            raise _refuse(conn, 503, str(exc)) from None
        conn.state.identity = identity
        if identity is None:
            raise _refuse(conn, 401, f"authentication required: {LOGIN_HINT}")
        method = conn.scope.get("method", "GET")
        if identity.via == "session" and method not in SAFE_METHODS and (
                "origin" not in conn.headers):
            raise _refuse(conn, 403, "a request changing state with a session cookie must "
                          "carry its Origin header")
        if not allows(identity.role, self.role):
            raise _refuse(conn, 403, f"this needs the {self.role.value} role; "
                          f"{identity.name} is {identity.role.value}")
        return identity

    def __repr__(self) -> str:
        return f"Need({self.role}{', urgent' if self.urgent else ''})"


def role_of(dependency: object) -> Role | None | bool:
    """The role a route's dependency declares (None: public), False if it declares none."""
    return dependency.role if isinstance(dependency, Need) else False


PUBLIC = Depends(Need(None))
VIEWER = Depends(Need(Role.VIEWER))
OPERATOR = Depends(Need(Role.OPERATOR))
ADMIN = Depends(Need(Role.ADMIN))
STOPPER = Depends(Need(Role.VIEWER, urgent=True))
"""The emergency stop's: anyone signed in can stop (stopping is always safe); only an
operator resets and starts."""


def who(conn: HTTPConnection) -> Identity | None:
    """The identity a route's role check found (None on a public route)."""
    return getattr(conn.state, "identity", None)


def label(conn: HTTPConnection) -> str:
    """How run records and events name who asked."""
    identity = who(conn)
    return identity.label if identity is not None else "anonymous"

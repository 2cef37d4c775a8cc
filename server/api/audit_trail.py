"""Every state-changing request leaves one audit record: who (the identity the route's role
check found, or the name a failed login tried), from where, what (the route's action and
its target), and the answer's status (2xx done, otherwise refused).

A pure ASGI middleware around the routes, so that no route can forget it; a route adds what
only it knows (the run it queued, the rig's diff) with `note`. Requests without credentials
that were refused 401 are not recorded (nobody to name), but failed logins are.
"""

from __future__ import annotations

import logging
from typing import Any

import anyio
from starlette.requests import HTTPConnection
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.auth.guard import SAFE_METHODS
from server.storage.audit import AuditLog

log = logging.getLogger("tribo.audit")

ACTIONS = {
    "create_run": "run.queue", "cancel_run": "run.cancel", "abort_run": "run.abort",
    "estop": "estop", "estop_reset": "estop.reset", "put_rig": "rig.change",
    "validate_rig_config": "rig.validate", "activate_model": "model.activate",
    "create_recipe": "recipe.create", "put_recipe": "recipe.update",
    "delete_recipe": "recipe.delete", "validate": "recipe.validate",
    "post_faults": "faults.inject", "delete_faults": "faults.clear",
    "login": "login", "logout": "logout", "create_user": "user.add",
    "remove_user": "user.remove", "create_token": "token.create", "revoke_token": "token.revoke",
}
"""Each state-changing route's action as the audit trail names it (routes not listed are
named by their endpoint)."""
_STATE_KEY = "audit"


def note(conn: HTTPConnection, *, target: str | None = None, actor: str | None = None,
         **detail: Any) -> None:
    """Add to the audit record of this request: its target (`run 5`), the actor of a
    request that has no identity (a login's name), details (merged)."""
    record = _notes(conn)
    if target is not None:
        record["target"] = target
    if actor is not None:
        record["actor"] = actor
    record.setdefault("detail", {}).update(detail)


def _notes(conn: HTTPConnection) -> dict[str, Any]:
    try:
        return getattr(conn.state, _STATE_KEY)
    except AttributeError:
        setattr(conn.state, _STATE_KEY, {})
        return getattr(conn.state, _STATE_KEY)


def _target(scope: Scope) -> str | None:
    params = scope.get("path_params") or {}
    return ", ".join(f"{k.removesuffix('_id')} {v}" for k, v in params.items()) or None


class AuditMiddleware:
    def __init__(self, app: ASGIApp, audit: AuditLog) -> None:
        self.app = app
        self.audit = audit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in SAFE_METHODS:
            await self.app(scope, receive, send)
            return
        status = 500

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            await self._record(scope, status)

    async def _record(self, scope: Scope, status: int) -> None:
        route = scope.get("route")
        if route is None or getattr(route, "methods", None) is None:
            return  # no such route, or a mount
        state = scope.get("state") or {}
        notes = state.get(_STATE_KEY, {})
        identity = state.get("identity")
        actor = notes.get("actor") or (identity.name if identity is not None else None)
        if actor is None:
            return
        client = scope.get("client")
        record = dict(actor=actor, via=identity.via if identity is not None else "none",
                      token_id=identity.token_id if identity is not None else None,
                      action=ACTIONS.get(route.name, route.name), status_code=status,
                      target=notes.get("target") or _target(scope),
                      source=client[0] if client else None, detail=notes.get("detail") or None)
        try:
            await anyio.to_thread.run_sync(lambda: self.audit.append(**record))
        except Exception:  # the action happened: a lost record must not fail it
            log.exception("audit record not stored: %s", record)

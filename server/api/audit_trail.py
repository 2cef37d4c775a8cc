"""Every state-changing request leaves one audit record: who (the identity the route's role
check found, or the name a failed login tried), from where, what (the route's action and
its target), and the answer's status (2xx done, otherwise refused).

A pure ASGI middleware around the routes, so that no route can forget it; a route adds what
only it knows (the run it queued, the rig's diff) with `note`. A refused request is recorded
with its reason (the answer's message) whenever it carried valid credentials, even when no
route ran to check them: the HTTP rules' refusals (`refused_before_routing`: a cross-origin
E-STOP with a live session, a form's body, a header or query parameter given twice), an
unknown route or method. Requests without valid credentials are not recorded (nobody to
name; a flood of them writes nothing), but failed logins are.
"""

from __future__ import annotations

import json
import logging
from typing import Any

import anyio
from fastapi.routing import iter_route_contexts
from starlette.datastructures import Headers
from starlette.requests import HTTPConnection, cookie_parser
from starlette.routing import Route, WebSocketRoute, compile_path
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from tribo.server.auth.authenticator import Unauthorized, Unavailable
from tribo.server.auth.guard import SAFE_METHODS
from tribo.server.auth.identity import Identity
from tribo.server.storage.audit import AuditLog

log = logging.getLogger("tribo.audit")

ACTIONS = {
    "create_run": "run.queue", "cancel_run": "run.cancel", "abort_run": "run.abort",
    "estop": "estop", "estop_reset": "estop.reset", "put_rig": "rig.change",
    "validate_rig_config": "rig.validate", "activate_model": "model.activate",
    "create_recipe": "recipe.create", "put_recipe": "recipe.update",
    "delete_recipe": "recipe.delete", "validate": "recipe.validate",
    "post_faults": "faults.inject", "delete_faults": "faults.clear", "recover": "sim.recover",
    "login": "login", "logout": "logout", "create_user": "user.add",
    "remove_user": "user.remove", "create_token": "token.create", "revoke_token": "token.revoke",
}
"""Each state-changing route's action as the audit trail names it (routes not listed are
named by their endpoint)."""
_STATE_KEY = "audit"
UNROUTED = "request"
"""The action of a refused request that matched no route (its target: method and path)."""
REASON_LENGTH = 300
"""A refusal's reason as recorded at most (the answer's message, which names the rule)."""
_BODY_KEPT = 4096
"""Bytes of a refusal's answer read for its reason (the console's are a short JSON)."""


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


def _reason(body: bytes) -> str | None:
    """The message of a refusal's answer: a JSON `{"detail": ...}`'s, or a text's."""
    try:
        detail = json.loads(body)["detail"]
    except (ValueError, KeyError, TypeError):
        return body.decode("utf-8", "replace").strip()[:REASON_LENGTH] or None
    if isinstance(detail, list):  # validation errors: where and what, the first few
        detail = "; ".join(".".join(str(p) for p in e.get("loc", [])) + ": " + str(e.get("msg"))
                           for e in detail[:3] if isinstance(e, dict))
    return str(detail)[:REASON_LENGTH] or None


async def _caller(scope: Scope) -> Identity | None:
    """Who a request's credentials name, when no route's role check looked (None: no valid
    credentials, or the database does not answer). Only requests that carry a token or a
    session cookie, or come in the local mode, cost a look-up."""
    app = scope.get("app")
    auth = getattr(getattr(app, "state", None), "auth", None)
    if auth is None:
        return None
    headers = Headers(scope=scope)
    client = scope.get("client")
    try:
        return await auth.identify(headers, cookie_parser(headers.get("cookie", "")),
                                   client[0] if client else None)
    except (Unauthorized, Unavailable):
        return None


def _route(scope: Scope) -> tuple[str, str | None]:
    """The action and target of a request no route ran for: the route its path and method
    would reach, else UNROUTED with the method and path."""
    app = scope.get("app")
    path, method = scope.get("path", ""), scope.get("method")
    kind = Route if scope["type"] == "http" else WebSocketRoute  # not a mount
    for ctx in iter_route_contexts(getattr(app, "routes", [])):
        if not isinstance(ctx.original_route, kind) or ctx.path_format is None:
            continue
        regex, _, convertors = compile_path(ctx.path_format)
        if (found := regex.match(path)) is None or (method and method not in ctx.methods):
            continue
        params = {k: convertors[k].convert(v) for k, v in found.groupdict().items()}
        return ACTIONS.get(ctx.name, ctx.name), _target({"path_params": params})
    return UNROUTED, f"{method or 'WEBSOCKET'} {path}"[:200]


async def _append(audit: AuditLog, scope: Scope, actor: str, identity: Identity | None, *,
                  action: str, status: int, target: str | None, detail: dict | None) -> None:
    """One record; `identity` None: a login's, under the name it tried."""
    client = scope.get("client")
    record = dict(actor=actor, via=identity.via if identity is not None else "none",
                  token_id=identity.token_id if identity is not None else None,
                  action=action, status_code=status, target=target,
                  source=client[0] if client else None, detail=detail or None)
    try:
        await anyio.to_thread.run_sync(lambda: audit.append(**record))
    except Exception:  # the answer is given: a lost record must not fail it
        log.exception("audit record not stored: %s", record)


async def refused_before_routing(scope: Scope, status: int, reason: str) -> None:
    """Record a refusal of the HTTP rules (which run before any route) of a request that
    changes state or opens a WebSocket, if it carried valid credentials."""
    audit = getattr(getattr(scope.get("app"), "state", None), "audit", None)
    if audit is None or (identity := await _caller(scope)) is None:
        return
    action, target = _route(scope)
    await _append(audit, scope, identity.name, identity, action=action, status=status,
                  target=target, detail={"reason": reason[:REASON_LENGTH]})


class AuditMiddleware:
    def __init__(self, app: ASGIApp, audit: AuditLog) -> None:
        self.app = app
        self.audit = audit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in SAFE_METHODS:
            await self.app(scope, receive, send)
            return
        status = 500
        body = bytearray()

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            elif message["type"] == "http.response.body" and status >= 400 and (
                    len(body) < _BODY_KEPT):
                body.extend(message.get("body", b"")[:_BODY_KEPT - len(body)])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            await self._record(scope, status, bytes(body))

    async def _record(self, scope: Scope, status: int, body: bytes) -> None:
        state = scope.get("state") or {}
        notes = state.get(_STATE_KEY, {})
        identity = state.get("identity")
        route = scope.get("route")
        if route is not None and getattr(route, "methods", None) is not None:
            action, target = ACTIONS.get(route.name, route.name), (notes.get("target")
                                                                   or _target(scope))
        else:  # no such route, or a mount
            action, target = None, None
        actor = notes.get("actor")  # a login's: the name it tried
        if actor is None and "identity" not in state and status >= 400 and (
                status not in (401, 503)):
            # no role check ran (an unknown route or method, a public route): the
            # credentials, if valid, name who was refused (401 and 503: they are not, or
            # cannot be checked)
            identity = await _caller(scope)
            if identity is not None and action is None:
                action, target = _route(scope)
        if actor is None and identity is not None:
            actor = identity.name
        elif actor is not None:
            identity = None
        if actor is None or action is None:
            return
        detail = dict(notes.get("detail") or {})
        if status >= 400 and "reason" not in detail and (reason := _reason(body)):
            detail["reason"] = reason
        await _append(self.audit, scope, actor, identity, action=action, status=status,
                      target=target, detail=detail)

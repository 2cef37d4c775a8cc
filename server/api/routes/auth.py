"""Logging in and out of the dashboard, and who the console takes the asker for."""

from __future__ import annotations

from math import ceil
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Request, Response
from starlette.concurrency import run_in_threadpool

from tribo.server.api.account_models import LoginIn, Me
from tribo.server.api.audit_trail import note
from tribo.server.api.errors import json_body, responses, validated
from tribo.server.api.openapi import request_body
from tribo.server.auth.authenticator import Authenticator
from tribo.server.auth.config import SESSION_COOKIE, SESSION_TTL_S
from tribo.server.auth.guard import PUBLIC, VIEWER, who
from tribo.server.auth.identity import Identity
from tribo.server.auth.passwords import verify_password
from tribo.server.auth.roles import Role
from tribo.server.auth.throttle import PER_ACCOUNT, PER_ACCOUNT_SOURCE, PER_SOURCE, WINDOW_S

router = APIRouter(tags=["accounts"])
WRONG = "wrong account name or password"


def _auth(request: Request) -> Authenticator:
    return request.app.state.auth


def _me(request: Request, identity: Identity) -> Me:
    return Me(name=identity.name, role=identity.role, via=identity.via,
              local_mode=identity.via == "local",
              rig_name=request.app.state.console.records.rig_name)


@router.post("/api/auth/login", dependencies=[PUBLIC], response_model=Me,
             summary="Log in: a session cookie (HttpOnly, SameSite=Strict) for the dashboard",
             description="401 for a wrong name or password (which of the two is not said); "
             f"429 (with Retry-After) after {PER_ACCOUNT_SOURCE} failures of one account "
             f"from one address, {PER_SOURCE} from one address or {PER_ACCOUNT} of one "
             f"account within {WINDOW_S:.0f} s. Every attempt that names an account is in "
             "the audit trail (not a malformed or cross-origin one). The session lasts "
             f"{SESSION_TTL_S / 3600:.0f} hours.",
             openapi_extra=request_body(LoginIn, "the account and its password"),
             responses=responses(401, 403, 408, 413, 415, 422, 429))
async def login(request: Request, response: Response,
                body: Annotated[Any, Depends(json_body)]) -> Me:
    creds: LoginIn = validated(LoginIn, body)
    note(request, actor=creds.name)
    auth = _auth(request)
    source = request.client.host if request.client else None
    wait = auth.throttle.attempt(creds.name, source)
    if wait is not None:
        note(request, reason="too many failed logins")
        raise HTTPException(429, f"too many failed logins: try again in {ceil(wait)} s",
                            headers={"Retry-After": str(ceil(wait))})
    found = await run_in_threadpool(auth.accounts.password_hash, creds.name)
    user, password_hash = found if found is not None else (None, None)
    if not await auth.hashing(verify_password, password_hash, creds.password) or (
            user is None):
        note(request, reason=WRONG)
        raise HTTPException(401, WRONG)
    auth.throttle.succeeded(creds.name, source)
    secret = await run_in_threadpool(auth.accounts.open_session, user["id"],
                                     auth.config.session_ttl_s)
    response.set_cookie(SESSION_COOKIE, secret, max_age=int(auth.config.session_ttl_s),
                        path="/", httponly=True, samesite="strict",
                        secure=auth.config.secure_cookies or request.url.scheme == "https")
    identity = Identity(user["name"], Role(user["role"]), "session", user["id"])
    request.state.identity = identity
    return _me(request, identity)


@router.post("/api/auth/logout", dependencies=[VIEWER], status_code=204,
             summary="Log out: the session ends on the server and its cookie is cleared",
             responses=responses(401, 403))
async def logout(request: Request, response: Response) -> None:
    secret = request.cookies.get(SESSION_COOKIE)
    if secret:
        await run_in_threadpool(_auth(request).accounts.close_session, secret)
    response.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="strict")


@router.get("/api/auth/me", dependencies=[VIEWER], response_model=Me,
            summary="Who the console takes the asker for (401: nobody: log in)")
def me(request: Request) -> Me:
    return _me(request, who(request))

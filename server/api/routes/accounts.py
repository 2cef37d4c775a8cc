"""Accounts and API tokens (admins only). The same as `tribo user ...` and `tribo token
...` on the command line."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from starlette.concurrency import run_in_threadpool

from tribo.server.api.account_models import NAME_REGEX, NewToken, TokenIn, TokenOut, UserIn, UserOut
from tribo.server.api.audit_trail import note
from tribo.server.api.errors import json_body, responses, validated
from tribo.server.api.models import MAX_ID
from tribo.server.api.openapi import request_body
from tribo.server.auth.guard import ADMIN, label
from tribo.server.auth.passwords import hash_password
from tribo.server.auth.roles import Role
from tribo.server.storage.accounts import Accounts

router = APIRouter(tags=["accounts"])
UserName = Annotated[str, Path(pattern=NAME_REGEX, description="an account's name")]
TokenId = Annotated[int, Path(ge=1, le=MAX_ID, description="a token's id")]


def _accounts(request: Request) -> Accounts:
    return request.app.state.auth.accounts


@router.get("/api/users", dependencies=[ADMIN], response_model=list[UserOut],
            summary="The accounts (lab-wide: every rig's console on this database)")
def list_users(request: Request) -> list[dict[str, Any]]:
    return _accounts(request).list_users()


@router.post("/api/users", dependencies=[ADMIN], response_model=UserOut, status_code=201,
             summary="Add an account", description="409 when the name is taken, or for a "
             "first account that is not an admin.",
             openapi_extra=request_body(UserIn, "the account"),
             responses=responses(409, 408, 413, 415, 422))
async def create_user(request: Request, body: Annotated[Any, Depends(json_body)]) -> Any:
    user: UserIn = validated(UserIn, body)
    note(request, target=f"user {user.name}", role=user.role.value)
    accounts = _accounts(request)
    if user.role != Role.ADMIN and not await run_in_threadpool(accounts.has_users):
        raise HTTPException(409, "the first account must be an admin: once an account "
                            "exists, the local mode ends and only accounts can manage others")
    password_hash = (None if user.password is None else
                     await request.app.state.auth.hashing(hash_password, user.password))
    return await run_in_threadpool(accounts.add_user, user.name, user.role, password_hash)


@router.delete("/api/users/{name}", dependencies=[ADMIN], response_model=UserOut,
               summary="Remove an account, its sessions and its tokens",
               description="409 for the last admin while other accounts remain.",
               responses=responses(404, 409, 422))
def remove_user(request: Request, name: UserName) -> Any:
    note(request, target=f"user {name}")
    return _accounts(request).remove_user(name)


@router.get("/api/tokens", dependencies=[ADMIN], response_model=list[TokenOut],
            summary="The API tokens (never their secrets)")
def list_tokens(request: Request) -> list[dict[str, Any]]:
    return _accounts(request).list_tokens()


@router.post("/api/tokens", dependencies=[ADMIN], response_model=NewToken, status_code=201,
             summary="Create an API token for an account: its secret is shown this once",
             openapi_extra=request_body(TokenIn, "the account and what the token is for"),
             responses=responses(404, 408, 413, 415, 422))
def create_token(request: Request, body: Annotated[Any, Depends(json_body)]) -> Any:
    token: TokenIn = validated(TokenIn, body)
    note(request, user=token.user, label=token.label)
    record, secret = _accounts(request).create_token(token.user, token.label, label(request))
    note(request, target=f"token {record['id']}")
    return {**record, "token": secret}


@router.delete("/api/tokens/{token_id}", dependencies=[ADMIN], response_model=TokenOut,
               summary="Revoke a token: it authenticates nothing from now on",
               responses=responses(404, 422))
def revoke_token(request: Request, token_id: TokenId) -> Any:
    return _accounts(request).revoke_token(token_id)

"""The API's models of accounts, tokens, sessions and the audit trail."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, Field, field_validator

from tribo.controller.strict import StrictModel
from tribo.controller.text import RULE, check_text
from tribo.server.auth.passwords import MAX_PASSWORD_LENGTH, MIN_PASSWORD_LENGTH
from tribo.server.auth.roles import Role
from tribo.server.storage.accounts import (
    LABEL_LENGTH,
    NAME_PATTERN,
    NAME_RULE,
    check_user_name,
)

NAME_REGEX = f"^{NAME_PATTERN.pattern}$"
NAME = Field(pattern=NAME_REGEX, description=f"the account's name: {NAME_RULE}")


class LoginIn(StrictModel):
    name: str = NAME
    password: str = Field(min_length=1, max_length=MAX_PASSWORD_LENGTH)


class Me(BaseModel):
    """Who the console takes the asker for."""

    name: str = Field(description="the account's name; `local` in the local mode")
    role: Role
    via: Literal["session", "token", "local"]
    local_mode: bool = Field(description="no account exists and the console listens on "
                             "loopback only: requests from this machine act as an admin")
    rig_name: str = Field(description="the rig this console serves")


class UserIn(StrictModel):
    name: str = NAME
    role: Role = Field(strict=False, description="viewer, operator or admin (a JSON string)")
    password: str | None = Field(None, min_length=MIN_PASSWORD_LENGTH,
                                 max_length=MAX_PASSWORD_LENGTH,
                                 description="null: the account logs in only by API tokens")

    @field_validator("name")
    @classmethod
    def _not_reserved(cls, name: str) -> str:
        return check_user_name(name)  # the reserved names (local, cli, anonymous) too


class UserOut(BaseModel):
    id: int
    name: str
    role: Role
    created_at: str
    has_password: bool


class TokenIn(StrictModel):
    user: str = Field(pattern=NAME_REGEX, description="the account it acts as")
    label: Annotated[str, AfterValidator(check_text)] = Field(
        "", max_length=LABEL_LENGTH, description=f"what it is for (at most {LABEL_LENGTH} "
        f"characters, {RULE})")


class TokenOut(BaseModel):
    id: int
    user: str
    label: str
    created_at: str
    created_by: str | None
    revoked_at: str | None = Field(description="null: valid")


class NewToken(TokenOut):
    token: str = Field(description="the secret, shown this once (only its digest is kept): "
                       "send it as `Authorization: Bearer TOKEN`")


class AuditRecordOut(BaseModel):
    id: int
    rig_name: str
    at: str
    actor: str = Field(description="the account; `local` in the local mode, `cli` for the "
                       "command line; a failed login: the name it tried")
    via: str = Field(description="session, token, local, cli, or none (a failed login)")
    token_id: int | None
    source: str | None = Field(description="the client's address")
    action: str = Field(description="e.g. run.queue, run.abort, estop, rig.change, login")
    target: str | None = Field(description="what it acted on, e.g. `run 5`")
    status_code: int = Field(description="the answer: below 400 done, otherwise refused")
    detail: dict[str, Any] | None = Field(description="what the action changed (a rig "
                                          "change's diff, the recipe's name, ...)")


class AuditPage(BaseModel):
    total: int
    limit: int
    offset: int
    items: list[AuditRecordOut]

"""The audit trail (admins only): every state-changing action, newest first."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Query, Request
from pydantic import AfterValidator

from tribo.controller.text import RULE, check_text
from tribo.server.api.account_models import AuditPage
from tribo.server.api.errors import invalid, responses
from tribo.server.api.routes import RIG_NAME_QUERY
from tribo.server.auth.guard import ADMIN
from tribo.server.storage.audit import AuditFilter, AuditLog
from tribo.server.storage.models import ALL_RIGS

router = APIRouter(tags=["audit"])
ISO_8601 = (r"^\d{4}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}(\.\d{1,6})?)?"
            r"(Z|[+-]\d{2}:?\d{2})?)?$")
"""A date, or a date and time with an optional offset, as ISO 8601 writes them (not a
number: pydantic would read one as a Unix time; no offset after a bare date, which Python
would read as a time of day)."""


def _instant(name: str, text: str | None) -> datetime | None:
    """The instant an ISO 8601 query parameter names (a date: its midnight), UTC when no
    offset is given; 422 naming the parameter for an impossible date (2026-13-01)."""
    if text is None:
        return None
    try:
        value = datetime.fromisoformat(text)
        return (value if value.tzinfo is not None else value.replace(tzinfo=UTC)
                ).astimezone(UTC)
    except ValueError:
        raise invalid(["query", name], f"{text!r} is not a date or time (ISO 8601, e.g. "
                      "2026-12-15T08:00:00Z)") from None
    except OverflowError:  # 0001-01-01T00:00+14:00 is before the first representable UTC
        raise invalid(["query", name], f"{text!r} is outside the years 1 to 9999 in UTC"
                      ) from None


@router.get("/api/audit", dependencies=[ADMIN], response_model=AuditPage,
            summary="The audit trail, newest first, filtered and a page at a time",
            description="Every state-changing request that named who sent it (failed logins "
            "included), on this console's rig (`rig_name=*`: every rig of the database).",
            responses=responses(422))
def list_audit(request: Request,
               actor: Annotated[str | None, Query(max_length=200, description="who: at "
                                                  f"most 200 characters, {RULE}"),
                                AfterValidator(check_text)] = None,
               action: Annotated[str | None, Query(max_length=64, description="e.g. "
                                                   f"run.abort (at most 64 characters, "
                                                   f"{RULE})"),
                                 AfterValidator(check_text)] = None,
               since: Annotated[str | None, Query(pattern=ISO_8601, description="ISO 8601 "
                                                  "date or time, inclusive (UTC unless it "
                                                  "says otherwise)")] = None,
               until: Annotated[str | None, Query(pattern=ISO_8601, description="ISO 8601 "
                                                  "date or time, exclusive")] = None,
               refused: Annotated[bool | None, Query(description="true: refused only "
                                                     "(status 400 or more); false: done "
                                                     "only")] = None,
               rig_name: Annotated[str | None, Query(pattern=RIG_NAME_QUERY,
                                                     description="another rig, or "
                                                     f"{ALL_RIGS} for all")] = None,
               limit: Annotated[int, Query(ge=1, le=1000)] = 100,
               offset: Annotated[int, Query(ge=0, le=2**62)] = 0) -> AuditPage:
    log: AuditLog = request.app.state.audit
    f = AuditFilter(actor=actor, action=action, since=_instant("since", since),
                    until=_instant("until", until), refused=refused, rig_name=rig_name)
    return AuditPage(total=log.count(f), limit=limit, offset=offset,
                     items=log.list(f, limit=limit, offset=offset))

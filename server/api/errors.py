"""Every refusal as one HTTP status with a body the OpenAPI document declares.

- 422 `ValidationErrors`: ``{"detail": [{"loc", "msg", "type"}, ...]}``, every problem,
  each naming its field (its path in the body, or ``query``/``path`` and the parameter)
  and the limit; the input is never echoed (it may hold NaN, which JSON cannot carry);
- 404, 408, 409, 413, 415 `ErrorMessage`: ``{"detail": "..."}``.

Request bodies are read by `json_body`: duplicate keys refused, at most MAX_BODY_BYTES
(PUBLIC_BODY_BYTES from someone not signed in: the login's), at most MAX_JSON_ELEMENTS
values, nested at most MAX_DEPTH deep. NaN and infinities (NaN, Infinity, 1e400) are read
as numbers so that the model refuses them naming the field ("must be a finite number"):
every body model refuses them.

The cost is bounded before any parsing: the size as it arrives, the number of values by a
count of the structural bytes (`bytes.count`, C speed, never fewer than the values the
parser would build); a body past either limit is refused unparsed. Bodies of more than
INLINE_ELEMENTS values are parsed in PARSE_THREADS threads of their own, never on the
event loop: however many large bodies arrive, the loop (and so the emergency stop) keeps
its turn.
"""

from __future__ import annotations

import json
from typing import Any

import anyio
from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ValidationError

from tribo.controller.recipe import RecipeError
from tribo.controller.sim.rig_file import RigConfigError
from tribo.controller.strict import loads_strict, readable_errors
from tribo.server.api.models import ErrorMessage, ValidationErrors
from tribo.server.console.errors import ConflictError
from tribo.server.storage.errors import Conflict, InvalidTransition, NotFound

MAX_BODY_BYTES = 2 * 1024 * 1024
"""The largest request body taken (a 1000-step recipe is about 100 kB)."""
BODY_TIMEOUT_S = 15.0
"""The whole body must have arrived this long after the route began reading it, or 408: a
request is one of the few admitted at once while it reads (`server/api/admission.py`), so a
client trickling its body must not hold a place for long (a 2 MB body needs about 1 Mbit/s)."""
PUBLIC_BODY_BYTES = 4096
"""The largest body taken from someone not signed in (a login is under 300 bytes): the
only bodies anyone can send cost next to nothing."""
MAX_DEPTH = 32
"""JSON nested deeper than this is refused (a recipe is 5 levels deep)."""
MAX_JSON_ELEMENTS = 50_000
"""The most values (objects, arrays, keys' values, array items) a body may hold, bounded
before parsing: a 1000-step recipe has about 10 000; the worst body of this bound parses
in a few tens of ms (2 MB of empty objects would be 600 000)."""
INLINE_ELEMENTS = 256
"""A body of at most this many values is parsed on the event loop (tens of microseconds,
cheaper than a thread's round trip); a larger one in the parsing threads."""
PARSE_THREADS = 2
"""Large bodies parsed at once; more wait their turn without holding a thread: the
interpreter is shared with the event loop, so threads beyond two add waiting, not work."""


_DESCRIPTIONS = {400: "Host not allowed", 401: "Authentication required",
                 403: "Not allowed (role, or a cross-origin request)", 404: "Not found",
                 409: "Conflicts with the console's state",
                 408: "The body did not arrive in time", 413: "Body too large",
                 415: "Body is not JSON", 422: "Validation error",
                 429: "Too many failed logins: retry after Retry-After seconds"}


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The `responses=` of a route that can answer with these refusals: always JSON, also
    on a route whose own answer is CSV (hence the schemas by reference, not by model)."""
    out: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        model = ValidationErrors if code == 422 else ErrorMessage
        out[code] = {"description": _DESCRIPTIONS[code], "content": {"application/json": {
            "schema": {"$ref": f"#/components/schemas/{model.__name__}"}}}}
    return out


def unprocessable(errors: list[dict[str, Any]], prefix: tuple[str | int, ...] = ()
                  ) -> HTTPException:
    """A 422 from `{loc, msg, type}` errors, their locations under `prefix`."""
    return HTTPException(status_code=422, detail=[
        {"loc": [*prefix, *e["loc"]], "msg": e["msg"], "type": e["type"]} for e in errors])


def invalid(loc: list[str | int], msg: str, kind: str = "value_error") -> HTTPException:
    return HTTPException(status_code=422, detail=[{"loc": loc, "msg": msg, "type": kind}])


def validated(model: type[BaseModel], body: Any, context: dict[str, Any] | None = None):
    """`model` validated from a parsed JSON body, or a 422 naming every field."""
    try:
        return model.model_validate(body, context=context)
    except ValidationError as exc:
        raise unprocessable(readable_errors(exc.errors(include_url=False), model)) from None


def _depth(value: Any) -> int:
    depth, level = 0, [value]
    while level:
        depth += 1
        if depth > MAX_DEPTH:
            return depth
        nxt: list[Any] = []
        for v in level:
            if isinstance(v, dict):
                nxt.extend(v.values())
            elif isinstance(v, list):
                nxt.extend(v)
        level = nxt
    return depth




def element_bound(raw: bytes) -> int:
    """At least the number of values JSON text `raw` holds (`[`, `{` and `,` counted,
    inside strings too: never fewer), at C speed without parsing it."""
    return raw.count(b",") + raw.count(b"[") + raw.count(b"{") + 1


def _too_many(bound: int) -> HTTPException:
    return invalid(["body"], f"the body holds up to {bound} JSON values, more than "
                   f"{MAX_JSON_ELEMENTS} are not taken", "too_long")


def parse_body(raw: bytes) -> Any:
    """The body as JSON, strictly (see the module docstring); a 422 otherwise."""
    if not raw.strip():
        raise invalid(["body"], "a JSON body is required", "missing")
    bound = element_bound(raw)
    if bound > MAX_JSON_ELEMENTS:
        raise _too_many(bound)
    try:
        text = raw.decode("utf-8")
        value = loads_strict(text)
    except UnicodeDecodeError:
        raise invalid(["body"], "the body is not UTF-8 text", "json_invalid") from None
    except json.JSONDecodeError as exc:
        raise invalid(["body"], f"invalid JSON: {exc.msg} at line {exc.lineno} column "
                      f"{exc.colno}", "json_invalid") from None
    except ValueError as exc:  # a duplicate key
        raise invalid(["body"], f"invalid JSON: {exc}", "json_invalid") from None
    except RecursionError:
        raise invalid(["body"], f"JSON nested deeper than {MAX_DEPTH} levels",
                      "json_invalid") from None
    if _depth(value) > MAX_DEPTH:
        raise invalid(["body"], f"JSON nested deeper than {MAX_DEPTH} levels", "json_invalid")
    return value


def media_type(content_type: str | None) -> str:
    return (content_type or "").split(";")[0].strip().lower()


def not_json(kind: str) -> str:
    """The refusal of a body that is not JSON."""
    return f"the body must be JSON (content-type application/json), not {kind or 'none given'!r}"


def _too_large(limit: int, signed_in: bool) -> HTTPException:
    return HTTPException(413, f"the body is larger than {limit} bytes" + (
        "" if signed_in else " (the limit of a request from someone not signed in)"))


async def json_body(request: Request) -> Any:
    """A dependency: the request's JSON body, parsed strictly (415 for another type), its
    cost bounded before parsing (see the module docstring). The route's role check has run
    (its `dependencies=` come first): who is asking decides the size limit."""
    kind = media_type(request.headers.get("content-type"))
    if kind != "application/json":
        raise HTTPException(415, not_json(kind))
    signed_in = getattr(request.state, "identity", None) is not None
    limit = MAX_BODY_BYTES if signed_in else PUBLIC_BODY_BYTES
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > limit:
        raise _too_large(limit, signed_in)
    raw = bytearray()
    try:
        with anyio.fail_after(BODY_TIMEOUT_S):
            async for chunk in request.stream():
                raw += chunk
                if len(raw) > limit:
                    raise _too_large(limit, signed_in)
    except TimeoutError:
        raise HTTPException(408, f"the body did not arrive within {BODY_TIMEOUT_S:g} s"
                            ) from None
    body = bytes(raw)
    bound = element_bound(body)
    if bound > MAX_JSON_ELEMENTS:
        raise _too_many(bound)
    if bound <= INLINE_ELEMENTS:
        return parse_body(body)
    return await anyio.to_thread.run_sync(parse_body, body,
                                          limiter=_parse_limiter(request.app.state))


def _parse_limiter(state: Any) -> anyio.CapacityLimiter:
    """The app's PARSE_THREADS tokens (made on its event loop, at first use)."""
    limiter = getattr(state, "parse_limiter", None)
    if limiter is None:
        limiter = state.parse_limiter = anyio.CapacityLimiter(PARSE_THREADS)
    return limiter


def install_handlers(app: FastAPI) -> None:
    """Map every refusal to its status (see the module docstring)."""

    @app.exception_handler(RequestValidationError)
    async def request_invalid(request: Request, exc: RequestValidationError):
        errors = []
        for e in readable_errors(list(exc.errors())):
            loc = e["loc"][1:] if e["loc"][:1] == ["body"] and len(e["loc"]) > 1 else e["loc"]
            errors.append({"loc": loc, "msg": e["msg"], "type": e["type"]})
        return JSONResponse(status_code=422, content={"detail": errors})

    @app.exception_handler(RecipeError)
    @app.exception_handler(RigConfigError)
    async def refused(request: Request, exc: RecipeError | RigConfigError):
        return JSONResponse(status_code=422, content={"detail": [
            {"loc": e["loc"], "msg": e["msg"], "type": e["type"]} for e in exc.errors]})

    @app.exception_handler(NotFound)
    async def not_found(request: Request, exc: NotFound):
        return JSONResponse(status_code=404, content={"detail": str(exc)})

    @app.exception_handler(ConflictError)
    @app.exception_handler(Conflict)
    @app.exception_handler(InvalidTransition)
    async def conflict(request: Request, exc: Exception):
        return JSONResponse(status_code=409, content={"detail": str(exc)})

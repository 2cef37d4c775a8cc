"""The OpenAPI document: request bodies typed by the real pydantic models.

Bodies that depend on the console's rig (recipes, rig overrides, runs) are validated by
the routes themselves, with the rig as validation context, so FastAPI does not generate
their schemas; `request_body` refers to the model's schema instead, and `install` adds
those schemas to the document's components.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute, iter_route_contexts
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

from tribo.server.auth.config import SESSION_COOKIE
from tribo.server.auth.guard import SAFE_METHODS, role_of
from tribo.server.auth.roles import Role

REF = "#/components/schemas/{model}"
ROLE_KEY = "x-required-role"
"""Each operation's role: public, viewer, operator or admin."""
SECURITY_SCHEMES = {
    "session": {"type": "apiKey", "in": "cookie", "name": SESSION_COOKIE,
                "description": "the dashboard's session (POST /api/auth/login)"},
    "token": {"type": "http", "scheme": "bearer",
              "description": "an API token (tribo token create, or POST /api/tokens)"},
}
_REFUSED = {"401": "Authentication required (no session or token, or a revoked one)",
            "403": "The account's role is not enough, or a cross-origin request",
            "503": "The database does not answer and the credentials were not seen lately"}
_EVERY = {"400": "The Host header is not a name of this console, or a header given twice"}
_CHANGING = {"415": "A body that is not JSON (content-type application/json)"}
"""What the HTTP rules (server/api/security.py) refuse before any route: every operation,
every state-changing one."""


def _declare(op: dict[str, Any], refusals: dict[str, str]) -> None:
    for code, text in refusals.items():
        op.setdefault("responses", {}).setdefault(code, {
            "description": text, "content": {"application/json": {
                "schema": {"$ref": REF.format(model="ErrorMessage")}}}})


def route_role(route: Any) -> str | None:
    """The role a route declares ("public" included); None if it declares none."""
    roles = [r for r in (role_of(d.dependency) for d in route.dependencies or ())
             if r is not False]
    if not roles:
        return None
    return max(("public" if r is None else r.value for r in roles),
               key=["public", *(role.value for role in Role)].index)


def _declare_roles(app: FastAPI, schema: dict[str, Any]) -> None:
    for route in iter_route_contexts(app.routes):
        if not isinstance(route.original_route, APIRoute) or not route.include_in_schema:
            continue
        role = route_role(route)
        for method in route.methods:
            op = schema["paths"].get(route.path_format, {}).get(method.lower())
            if op is None:
                continue
            op[ROLE_KEY] = role  # None: undeclared, which the tests refuse
            _declare(op, _EVERY)
            if method not in SAFE_METHODS:
                _declare(op, _CHANGING)
            if role not in (None, "public"):
                op["security"] = [{"session": []}, {"token": []}]
                _declare(op, _REFUSED)


def request_body(model: type[BaseModel], description: str = "") -> dict[str, Any]:
    """`openapi_extra` of a route whose JSON body is a `model`."""
    return {"requestBody": {"required": True, "description": description, "content": {
        "application/json": {"schema": {"$ref": REF.format(model=model.__name__)}}}}}


def install(app: FastAPI, models: list[type[BaseModel]]) -> None:
    """Build the document once, with the schemas of `models` among its components."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            _, defs = models_json_schema([(m, "validation") for m in models],
                                         ref_template=REF)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for name, definition in defs.get("$defs", {}).items():
                components.setdefault(name, definition)
            schema["components"]["securitySchemes"] = SECURITY_SCHEMES
            _declare_roles(app, schema)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi

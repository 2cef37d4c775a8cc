"""Request bodies are bounded before they are parsed (server/api/errors.py): 4 kB from
someone not signed in (the login), 2 MB and MAX_JSON_ELEMENTS values from an account."""

from __future__ import annotations

from tests.localclient import ORIGIN
from tribo.server.api.errors import MAX_JSON_ELEMENTS, PUBLIC_BODY_BYTES, element_bound

WORST = b"[" + b",".join([b"{}"] * 600_000) + b"]"


def test_the_element_bound_is_never_below_the_values_parsed():
    assert element_bound(b"[]") >= 1
    assert element_bound(b'{"a": [1, 2, {"b": 3}], "c": "x,y"}') >= 6
    assert element_bound(WORST) >= 600_001


def test_a_large_body_from_someone_not_signed_in_is_refused_unparsed(lab):
    r = lab.client.post("/api/auth/login", content=WORST,
                        headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert f"larger than {PUBLIC_BODY_BYTES} bytes" in r.json()["detail"]
    assert "not signed in" in r.json()["detail"]
    small = lab.client.post("/api/auth/login", json={"name": "vera", "password": "x" * 100})
    assert small.status_code == 401  # a login's body is far below the bound


def test_an_accounts_body_of_too_many_values_is_refused_naming_the_limit(lab):
    body = b"[" + b",".join([b"0"] * (MAX_JSON_ELEMENTS + 1)) + b"]"
    r = lab.client.post("/api/recipes/validate", content=body,
                        headers={**lab.token("otto"), **ORIGIN,
                                 "content-type": "application/json"})
    assert r.status_code == 422
    detail = r.json()["detail"][0]
    assert detail["loc"] == ["body"] and str(MAX_JSON_ELEMENTS) in detail["msg"]
    # a large body within the bound is parsed (off the event loop) and validated
    steps = [{"type": "touchdown", "force_n": 50}, {"type": "lift_off"}] * 150
    r = lab.client.post("/api/recipes/validate", json={"name": "x", "steps": steps},
                        headers={**lab.token("otto"), **ORIGIN})
    assert r.status_code == 200, r.text[:300]


def test_a_body_that_trickles_is_refused_408_without_holding_its_place(monkeypatch):
    """A client that sends its headers and then half a body holds one of the few admitted
    places while the route reads: the read ends at BODY_TIMEOUT_S with 408."""
    import asyncio
    from types import SimpleNamespace

    import pytest
    from fastapi import HTTPException
    from starlette.requests import Request

    from tribo.server.api import errors

    monkeypatch.setattr(errors, "BODY_TIMEOUT_S", 0.2)
    sent = asyncio.Event()

    async def receive():
        if not sent.is_set():
            sent.set()
            return {"type": "http.request", "body": b'{"name": "x", ', "more_body": True}
        await asyncio.Event().wait()  # the rest never comes

    scope = {"type": "http", "method": "POST", "path": "/api/recipes/validate",
             "headers": [(b"content-type", b"application/json")], "query_string": b"",
             "app": SimpleNamespace(state=SimpleNamespace())}
    request = Request(scope, receive)
    request.state.identity = object()  # signed in: the 2 MB limit

    async def read():
        with pytest.raises(HTTPException) as refused:
            await errors.json_body(request)
        return refused.value

    refusal = asyncio.run(read())
    assert refusal.status_code == 408
    assert "within 0.2 s" in refusal.detail
    assert sent.is_set()

"""Methods a path does not take: 405 with an `Allow` that lists exactly the methods the
OpenAPI document gives the path, for every documented path (so no `{param}` route takes a
fixed sibling's path, and the dashboard mounted at `/` answers no API path); 404 for a path
nothing takes."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.storage import Store

METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")
SAMPLE = {"name": "ada"}
"""A value for a path parameter that is not an id (an account's name)."""


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    # not started (no control process): routing answers from the app object alone
    store = Store(f"sqlite:///{tmp_path_factory.mktemp('methods') / 'tribo.db'}")
    store.upgrade()
    app = create_app(store, load_rig(None), "fast")
    yield TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 50000))
    store.close()


def documented(client) -> dict[str, set[str]]:
    """Each documented path, made concrete (ids 1), with the methods the document gives it."""
    paths = client.get("/openapi.json").json()["paths"]
    return {re.sub(r"\{(\w+)\}", lambda m: SAMPLE.get(m[1], "1"), path):
            {method.upper() for method in operations} for path, operations in paths.items()}


def allow(response) -> set[str]:
    return {m.strip() for m in response.headers["allow"].split(",")}


def test_every_documented_path_refuses_the_other_methods_with_its_allow(client):
    paths = documented(client)
    assert len(paths) >= 40 and paths["/api/recipes/validate"] == {"POST"}
    wrong = []
    for path, methods in paths.items():
        for method in METHODS:
            if method in methods:
                continue
            r = client.request(method, path, json={})
            if r.status_code != 405 or allow(r) != methods:
                wrong.append((method, path, r.status_code, r.headers.get("allow"), r.text[:80]))
    assert not wrong, wrong


@pytest.mark.parametrize("method,path,allowed", [
    ("GET", "/api/auth/login", {"POST"}),
    ("PUT", "/api/estop", {"GET", "POST"}),
    ("PUT", "/api/recipes/validate", {"POST"}),
    ("DELETE", "/api/recipes/validate", {"POST"}),
    ("POST", "/api/recipes/7", {"GET", "PUT", "DELETE"}),
    ("PATCH", "/api/runs/7", {"GET", "DELETE"}),
    ("PUT", "/viser/index.html", {"GET", "HEAD"}),  # the 3D view's relay
    ("POST", "/index.html", {"GET", "HEAD"}),  # a file of the dashboard
    ("POST", "/vendor/uplot/uPlot.esm.js", {"GET", "HEAD"}),  # a file of uPlot
])
def test_the_reported_holes(client, method, path, allowed):
    r = client.request(method, path, json={"name": "x", "steps": []})
    assert r.status_code == 405, r.text
    assert allow(r) == allowed
    assert r.json() == {"detail": "Method Not Allowed"}


@pytest.mark.parametrize("method,path", [
    ("GET", "/api/nope"), ("PUT", "/api/nope"), ("GET", "/api/recipes/x"),
    ("GET", "/api/recipes/1/steps"), ("DELETE", "/api/estop/reset/now"), ("PUT", "/nope.js"),
    ("GET", "/nope.js"), ("POST", "/node_modules/uplot/package.json"),
    ("POST", "/vendor/uplot/nope"), ("DELETE", "/vendor/uplot/nope.js"),
    ("GET", "/vendor/uplot/nope.js"),
])
def test_a_path_nothing_takes_stays_404(client, method, path):
    r = client.request(method, path, json={})
    assert r.status_code == 404, r.text
    assert "allow" not in r.headers


def test_a_recipe_id_is_still_checked_by_its_parameter(client):
    for bad in ("0", "-1", str(2**64)):
        r = client.get(f"/api/recipes/{bad}")
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["path", "recipe_id"]
    paths = client.get("/openapi.json").json()["paths"]
    assert "/api/recipes/{recipe_id}" in paths  # the convertor does not show in the document
    assert not any(":" in path for path in paths)


def test_the_allow_lookup_asks_each_route_once(client):
    """One `matches` per route (not one per method), and the same `Allow` as routing."""
    from starlette.routing import Route

    from tribo.server.api.dashboard import allowed_methods

    calls: list[str] = []

    class Counted(Route):
        def matches(self, scope):
            calls.append(self.path)
            return super().matches(scope)

    def endpoint(request):  # never called: only matched
        raise AssertionError

    routes = [Counted("/a", endpoint, methods=["GET"]), Counted("/a", endpoint,
                                                                 methods=["POST", "DELETE"]),
              Counted("/b/{x}", endpoint, methods=["PUT"]), Counted("/c", endpoint)]
    scope = {"type": "http", "method": "PATCH", "path": "/a", "root_path": ""}
    assert allowed_methods(routes, scope) == ["GET", "HEAD", "POST", "DELETE"]
    assert calls == ["/a", "/a", "/b/{x}", "/c"]
    assert allowed_methods(routes, {**scope, "path": "/b/7"}) == ["PUT"]
    assert allowed_methods(routes, {**scope, "path": "/nope"}) == []

"""`/docs`: Swagger UI from npm's swagger-ui-dist, served by the console (no CDN), started by
our own docs-init.js (no inline script, which the console's CSP refuses); and the OpenAPI
document it shows tells the truth about bodies, refusals and the CSV downloads."""

from __future__ import annotations

import json
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.api.dashboard import CHECKOUT_WEB, WebAssetsMissing
from tribo.server.api.docs import SWAGGER_FILES, install_docs
from tribo.server.storage import Store

SWAGGER = CHECKOUT_WEB / "node_modules" / "swagger-ui-dist"
needs_npm = pytest.mark.skipif(not (SWAGGER / "swagger-ui-bundle.js").is_file(),
                               reason="run `npm ci` in web/ first")
FREE_FORM = {("get", "/api/tuning"), ("get", "/api/schema/recipe"), ("get", "/api/rig-view")}
"""Answers that are free-form objects on purpose: gains by name, a JSON schema, figures."""


class _Page(HTMLParser):
    """Every element's attributes, and the text inside each <script>."""

    def __init__(self) -> None:
        super().__init__()
        self.elements: list[tuple[str, dict[str, str | None]]] = []
        self.script_text: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.elements.append((tag, dict(attrs)))
        self._in_script = tag == "script"

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._in_script = False

    def handle_data(self, data: str) -> None:
        if self._in_script:
            self.script_text.append(data)


def parse(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    return page


@pytest.fixture
def client(tmp_path):
    # the app as `tribo serve` builds it, not started: the routes answer from the app alone;
    # as a browser on this machine sees it: by IP (the console refuses unknown host names),
    # from loopback (the local mode: no account needed)
    app = create_app(Store(f"sqlite:///{tmp_path / 'tribo.db'}"), load_rig(None), "fast")
    return TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 50000))


@needs_npm
def test_docs_page_has_no_inline_script_and_only_local_assets(client):
    r = client.get("/docs")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    page = parse(r.text)
    assert not "".join(page.script_text).strip()  # every script by src
    scripts = [attrs["src"] for tag, attrs in page.elements if tag == "script"]
    assert scripts == ["/vendor/swagger-ui/swagger-ui-bundle.js", "/docs/init.js"]
    urls = []
    for tag, attrs in page.elements:
        assert not [a for a in attrs if a.startswith("on")], (tag, attrs)  # no handlers
        urls += [v for a, v in attrs.items() if a in ("src", "href") and v]
    assert urls and all(u.startswith("/") and not u.startswith("//") for u in urls), urls
    assert 'data-openapi-url="/openapi.json"' in r.text
    for url in urls:
        assert client.get(url).status_code == 200, url


@needs_npm
def test_swagger_files_come_from_node_modules(client):
    for name in SWAGGER_FILES:
        r = client.get(f"/vendor/swagger-ui/{name}")
        assert r.status_code == 200, name
        assert r.content == (SWAGGER / name).read_bytes()
    assert "javascript" in client.get("/vendor/swagger-ui/swagger-ui-bundle.js"
                                      ).headers["content-type"]
    assert client.get("/vendor/swagger-ui/swagger-ui.css").headers["content-type"].startswith(
        "text/css")
    init = client.get("/docs/init.js")
    assert "javascript" in init.headers["content-type"]
    assert init.content == (CHECKOUT_WEB / "docs-init.js").read_bytes()
    assert "SwaggerUIBundle" in init.text and "validatorUrl: null" in init.text


@needs_npm
def test_only_what_the_page_needs_is_served(client):
    # the package's demo page (a public petstore), its manifest, source maps, other bundles
    for name in ("index.html", "swagger-initializer.js", "package.json", "swagger-ui.js",
                 "swagger-ui-bundle.js.map", "", "../uplot/dist/uPlot.esm.js"):
        assert client.get(f"/vendor/swagger-ui/{name}").status_code == 404, name
    for path in ("/redoc", "/docs/oauth2-redirect"):  # FastAPI's own pages are off
        assert client.get(path).status_code == 404, path
    doc = client.get("/openapi.json").json()
    assert not [p for p in doc["paths"] if p.startswith("/docs")]


def test_package_pins_swagger_ui():
    package = json.loads((CHECKOUT_WEB / "package.json").read_text())
    lock = json.loads((CHECKOUT_WEB / "package-lock.json").read_text())
    version = package["dependencies"]["swagger-ui-dist"]
    assert version[0].isdigit()  # exact: no range
    assert lock["packages"]["node_modules/swagger-ui-dist"]["version"] == version
    assert lock["packages"]["node_modules/swagger-ui-dist"]["integrity"].startswith("sha512-")


def test_missing_swagger_ui_fails_with_the_fix(tmp_path):
    web = tmp_path / "web"
    web.mkdir()
    shutil.copy(CHECKOUT_WEB / "docs-init.js", web / "docs-init.js")
    app = FastAPI(docs_url=None, redoc_url=None)
    with pytest.raises(WebAssetsMissing, match=r"run `npm ci` in web/"):
        install_docs(app, web)
    assert not app.routes[len(FastAPI(docs_url=None, redoc_url=None).routes):]


def test_missing_init_script_fails_clearly(tmp_path):
    with pytest.raises(WebAssetsMissing, match="docs-init.js"):
        install_docs(FastAPI(docs_url=None, redoc_url=None), tmp_path)


def test_the_document_types_every_body_and_refusal(client):
    doc = client.get("/openapi.json").json()
    schemas = doc["components"]["schemas"]
    for path, operations in doc["paths"].items():
        for method, op in operations.items():
            where = f"{method.upper()} {path}"
            body = op.get("requestBody")
            if body:
                schema = body["content"]["application/json"]["schema"]
                assert "$ref" in schema or schema.get("properties"), where
                assert {"413", "415", "422"} <= set(op["responses"]), where
            if op.get("parameters"):
                assert "422" in op["responses"], where
            for code, response in op["responses"].items():
                for kind, content in response.get("content", {}).items():
                    schema = content.get("schema", {})
                    ref = schema.get("$ref") or schema.get("items", {}).get("$ref")
                    if ref:
                        assert ref.rsplit("/", 1)[1] in schemas, (where, code, ref)
                    elif kind == "application/json" and (method, path) not in FREE_FORM:
                        pytest.fail(f"{where} {code}: no model for its body: {schema}")


def test_csv_downloads_declare_csv(client):
    paths = client.get("/openapi.json").json()["paths"]
    csv = [p for p in paths if p.endswith(".csv")]
    assert csv == ["/api/runs/{run_id}/trace.csv", "/api/runs/{run_id}/stribeck.csv"]
    for path in csv:
        responses = paths[path]["get"]["responses"]
        assert list(responses["200"]["content"]) == ["text/csv"]
        assert {"404", "422"} <= set(responses)  # the refusals are JSON, declared as such
        assert list(responses["404"]["content"]) == ["application/json"]


def test_a_packaged_web_copy_serves_the_docs(tmp_path, monkeypatch):
    """The layout setup.py puts into a wheel (npm's files under vendor/) is served."""
    from tribo.server.api import dashboard

    web = tmp_path / "web_dist"
    (web / "vendor" / "swagger-ui").mkdir(parents=True)
    (web / "index.html").write_text("<!doctype html><title>t</title>")
    (web / "docs-init.js").write_text("// init\n")
    for name in SWAGGER_FILES:
        (web / "vendor" / "swagger-ui" / name).write_text(name)
    monkeypatch.setattr(dashboard, "PACKAGED_WEB", Path(web))
    app = FastAPI(docs_url=None, redoc_url=None)
    install_docs(app)
    c = TestClient(app)
    assert c.get("/docs").status_code == 200
    assert c.get("/docs/init.js").text == "// init\n"
    assert c.get("/vendor/swagger-ui/swagger-ui.css").text == "swagger-ui.css"

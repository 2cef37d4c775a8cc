"""`mount_web`: the dashboard at `/`, uPlot at `/vendor/uplot/`, the API still first, and a
clear error when `npm ci` has not been run in web/; `web_assets`: the checkout's web/, or
the copy an installed wheel carries."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from tribo.controller.sim.rig_file import load_rig
from tribo.server.api import dashboard
from tribo.server.api.app import create_app
from tribo.server.api.dashboard import (
    CHECKOUT_WEB,
    WebAssetsMissing,
    mount_web,
    web_assets,
)
from tribo.server.storage import Store

UPLOT = CHECKOUT_WEB / "node_modules" / "uplot"
needs_npm = pytest.mark.skipif(not (UPLOT / "dist" / "uPlot.esm.js").is_file(),
                               reason="run `npm ci` in web/ first")


@pytest.fixture
def client(tmp_path):
    # the app as `tribo serve` builds it; not started (no control process): the API's
    # routes answer from the app object alone, which is all the routing tests need. Asked
    # as a browser on this machine asks: by IP (the console refuses unknown host names),
    # from loopback (the local mode: no account needed)
    store = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    store.upgrade()  # as at start-up: the routes' guards read the accounts
    app = create_app(store, load_rig(None), "fast")
    mount_web(app)
    return TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 50000))


def test_package_pins_uplot_and_the_lock_matches():
    package = json.loads((CHECKOUT_WEB / "package.json").read_text())
    lock = json.loads((CHECKOUT_WEB / "package-lock.json").read_text())
    assert package["dependencies"]["uplot"] == "1.6.32"
    assert lock["packages"][""]["dependencies"] == package["dependencies"]
    assert lock["packages"]["node_modules/uplot"]["version"] == "1.6.32"
    assert lock["packages"]["node_modules/uplot"]["integrity"].startswith("sha512-")


@needs_npm
def test_serves_the_dashboard_and_its_modules(client):
    r = client.get("/")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="/app/main.js">' in r.text
    assert 'id="estop"' in r.text and '<iframe id="rig-view"' in r.text
    assert r.headers["cache-control"] == "no-cache"
    js = client.get("/app/main.js")
    assert js.status_code == 200
    assert "javascript" in js.headers["content-type"]  # module scripts need a JS type
    assert client.get("/style.css").headers["content-type"].startswith("text/css")
    for path in sorted((CHECKOUT_WEB / "app").glob("*.js")):
        assert client.get(f"/app/{path.name}").status_code == 200, path.name


@needs_npm
def test_serves_uplot_from_node_modules(client):
    r = client.get("/vendor/uplot/uPlot.esm.js")
    assert r.status_code == 200
    assert "javascript" in r.headers["content-type"]
    assert r.content == (UPLOT / "dist" / "uPlot.esm.js").read_bytes()
    assert "export" in r.text
    css = client.get("/vendor/uplot/uPlot.min.css")
    assert css.status_code == 200 and ".uplot" in css.text
    version = json.loads((UPLOT / "package.json").read_text())["version"]
    assert version == "1.6.32"


@needs_npm
def test_api_routes_win_and_npm_files_stay_private(client):
    assert client.get("/api/health").json()["status"] == "ok"
    assert client.get("/openapi.json").json()["info"]["title"] == "tribo console"
    # the API's route, not a file: an id beyond 64 bits is its 422
    assert client.get("/api/recipes/99999999999999999999").status_code == 422
    for path in ("/node_modules/uplot/package.json", "/package.json", "/package-lock.json",
                 "/no-such-file.js"):
        assert client.get(path).status_code == 404, path


def test_missing_node_modules_fails_with_the_fix(tmp_path):
    web = tmp_path / "web"
    web.mkdir()
    shutil.copy(CHECKOUT_WEB / "index.html", web / "index.html")
    app = FastAPI()
    with pytest.raises(WebAssetsMissing, match=r"run `npm ci` in web/"):
        mount_web(app, web)
    assert not app.routes[len(FastAPI().routes):]  # nothing mounted half-way


def test_missing_dashboard_fails_clearly(tmp_path):
    with pytest.raises(WebAssetsMissing, match="index.html"):
        mount_web(FastAPI(), tmp_path)


@needs_npm
def test_a_web_dir_of_its_own(tmp_path):
    web = tmp_path / "web"
    (web / "node_modules" / "uplot").mkdir(parents=True)
    shutil.copytree(UPLOT / "dist", web / "node_modules" / "uplot" / "dist")
    (web / "index.html").write_text("<!doctype html><title>t</title>")
    app = FastAPI()
    mount_web(app, Path(web))
    c = TestClient(app)
    assert c.get("/").text == "<!doctype html><title>t</title>"
    assert c.get("/vendor/uplot/uPlot.min.css").status_code == 200


def test_a_checkout_serves_its_web_folder():
    assets = web_assets()  # this checkout has no packaged copy (setup.py builds it elsewhere)
    assert assets.root == CHECKOUT_WEB and not assets.packaged
    assert assets.uplot == UPLOT / "dist"
    assert not dashboard.PACKAGED_WEB.exists()


def test_an_installed_wheel_serves_its_packaged_copy(tmp_path, monkeypatch):
    """The layout setup.py puts into a wheel: web_dist/ with npm's files under vendor/."""
    web = tmp_path / "web_dist"
    (web / "vendor" / "uplot").mkdir(parents=True)
    (web / "index.html").write_text("<!doctype html><title>packaged</title>")
    (web / "vendor" / "uplot" / "uPlot.esm.js").write_text("export default 1;")
    monkeypatch.setattr(dashboard, "PACKAGED_WEB", Path(web))
    assets = web_assets()
    assert assets.packaged and assets.root == web and assets.uplot == web / "vendor" / "uplot"
    app = FastAPI()
    mount_web(app)
    c = TestClient(app)
    assert c.get("/").text == "<!doctype html><title>packaged</title>"
    assert c.get("/vendor/uplot/uPlot.esm.js").text == "export default 1;"
    (web / "vendor" / "uplot" / "uPlot.esm.js").unlink()
    with pytest.raises(WebAssetsMissing, match="rebuild the wheel after `npm ci` in web/"):
        mount_web(FastAPI())

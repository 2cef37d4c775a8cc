"""The wheel as a user builds and installs it, away from the checkout.

`python -m build --wheel` runs on a copy of the checkout (git's files, untracked ones not
ignored included, and web/node_modules from `npm ci`), so that neither build/ nor a stale
file of the checkout leaks in. The wheel's file list is checked; then it is installed with
pip into a fresh venv (its dependencies from PyPI, pip's cache making that quick), and
`tribo serve` is started from a folder that is not the checkout: the dashboard and uPlot
are served from the package, /docs renders in headless Chromium under the console's
Content-Security-Policy with every request to another origin aborted (and none tried),
and a short run completes. Slow: one build, one venv, one server for the whole module.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from playwright.sync_api import expect

from tests.liveserver import UP_TIMEOUT_S, free_port
from tests.waiting import wait_for, wait_until
from tests.web.conftest import CHROMIUM_FLAGS, SCREENSHOTS, chromium_path
from tribo.server.api.docs import SWAGGER_FILES
from tribo.server.api.security import CSP  # applied to /docs if the server sent none

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
WEB = ROOT / "web"
NPM = WEB / "node_modules"
MIGRATIONS = ROOT / "migrations"
PACKAGED = "tribo/server/web_dist/"
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 1.0},
                                    {"type": "lift_off"}]}
ENDED = {"completed", "failed", "aborted"}
RUN_TIMEOUT_S = 300.0
"""Generous: numba compiles the control loop on the first run of a fresh install."""


def _unavailable(message: str) -> None:
    """Under CI a missing prerequisite fails the test; on a developer machine it skips."""
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


def _clean_env() -> dict[str, str]:
    """The environment without what would let the checkout or its venv leak in."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    env["PIP_NO_INPUT"] = "1"
    return env


def _run(args: list[str | Path], log: Path, cwd: Path, timeout: float) -> None:
    """`args` run to completion, output in `log`; a failure shows the log's end."""
    with open(log, "w") as out:
        proc = subprocess.run([str(a) for a in args], cwd=cwd, env=_clean_env(), stdout=out,
                              stderr=subprocess.STDOUT, timeout=timeout, check=False)
    if proc.returncode:
        tail = "\n".join(log.read_text().splitlines()[-40:])
        pytest.fail(f"{' '.join(map(str, args))} exited {proc.returncode}:\n{tail}")


def _copy_checkout(dest: Path) -> None:
    """git's files of the checkout (tracked, and untracked ones not ignored), and
    web/node_modules, copied to `dest`."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                             "--exclude-standard"], cwd=ROOT, capture_output=True,
                            check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():  # not one deleted in the working tree
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    shutil.copytree(NPM, dest / "web" / "node_modules", symlinks=True)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    if not ((NPM / "uplot" / "dist").is_dir() and (NPM / "swagger-ui-dist").is_dir()):
        _unavailable("the wheel carries web/node_modules' files: run npm ci in web/ first")
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        _unavailable("the wheel is built from the checkout's git files: git or .git missing")
    tmp = tmp_path_factory.mktemp("wheel")
    source, out = tmp / "source", tmp / "dist"
    _copy_checkout(source)
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", out, source],
         tmp / "build.log", cwd=tmp, timeout=600)
    (built,) = out.glob("tribo-*.whl")
    return built


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed, and nothing of the checkout's."""
    tmp = tmp_path_factory.mktemp("venv")
    _run([sys.executable, "-m", "venv", tmp / "venv"], tmp / "venv.log", cwd=tmp, timeout=300)
    _run([tmp / "venv" / "bin" / "python", "-m", "pip", "install", wheel], tmp / "pip.log",
         cwd=tmp, timeout=1200)
    return tmp / "venv"


@pytest.fixture(scope="module")
def server(venv, tmp_path_factory) -> Iterator[str]:
    """`tribo serve --pace fast` of the venv, started from a folder outside the checkout."""
    here = tmp_path_factory.mktemp("serve")
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    log_path = here / "server.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [str(venv / "bin" / "tribo"), "serve", "--port", str(port), "--db",
             f"sqlite:///{here / 'x.db'}", "--pace", "fast"],
            cwd=here, env=_clean_env(), stdout=log, stderr=subprocess.STDOUT)
        try:
            def up() -> bool:  # the server answers, or it exited
                if proc.poll() is not None:
                    pytest.fail(f"tribo serve exited {proc.returncode}: {log_path.read_text()}")
                try:
                    return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
                except httpx.TransportError:
                    return False

            wait_until(up, UP_TIMEOUT_S, lambda: f"tribo serve up: {log_path.read_text()}",
                       interval_s=0.1)
            yield url
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    assert "Traceback" not in log_path.read_text(), log_path.read_text()


@pytest.fixture(scope="module")
def browser():
    """Debian's Chromium as tests/web drives it, for this module only."""
    path = chromium_path()
    if path is None:
        _unavailable("Chromium not found: install Debian's package (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, headless=True, args=CHROMIUM_FLAGS)
        yield b
        b.close()


def _source_of(name: str) -> Path:
    """The checkout's file that setup.py copied to `server/web_dist/<name>`."""
    if name.startswith("vendor/uplot/"):
        rest = name.removeprefix("vendor/uplot/")
        return NPM / "uplot" / ("LICENSE" if rest == "LICENSE" else f"dist/{rest}")
    if name.startswith("vendor/swagger-ui/"):
        return NPM / "swagger-ui-dist" / name.removeprefix("vendor/swagger-ui/")
    return WEB / name


def test_the_wheel_carries_the_migrations_and_the_dashboard(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        packaged = {n.removeprefix(PACKAGED): z.read(n) for n in names if n.startswith(PACKAGED)}
    migrations = {f"tribo/migrations/{p.relative_to(MIGRATIONS)}"
                  for p in [MIGRATIONS / "env.py", MIGRATIONS / "script.py.mako",
                            *(MIGRATIONS / "versions").glob("*.py")]}
    assert len(migrations) > 3 and migrations <= names, migrations - names
    dashboard = {"index.html", "style.css", "docs-init.js",
                 *(f"app/{p.name}" for p in (WEB / "app").glob("*.js")),
                 *(f"vendor/uplot/{p.name}" for p in (NPM / "uplot" / "dist").iterdir()),
                 "vendor/uplot/LICENSE",
                 *(f"vendor/swagger-ui/{n}" for n in SWAGGER_FILES),
                 "vendor/swagger-ui/LICENSE", "vendor/swagger-ui/NOTICE"}
    assert dashboard <= set(packaged), dashboard - set(packaged)
    for name, data in packaged.items():  # copies, byte for byte, of what the checkout serves
        assert data == _source_of(name).read_bytes(), name
    # one import package: nothing but tribo/ (and the metadata) at the top of site-packages
    assert {n.split("/")[0] for n in names} == {"tribo",
                                                wheel.name.split("-py3")[0] + ".dist-info"}
    assert {n.split("/")[1] for n in names if n.startswith("tribo/") and n.count("/") > 1} \
        == {"controller", "server", "migrations"}
    for name in names:
        parts = Path(name).parts
        assert "node_modules" not in parts and "tests" not in parts, name
        assert parts[-1] not in ("package.json", "package-lock.json", "setup.py"), name
        assert "__pycache__" not in parts and not name.endswith(".map"), name


def test_the_installed_package_serves_its_own_copy(venv, tmp_path):
    code = ("import tribo.server as server, tribo.server.api.dashboard as d; "
            "a = d.web_assets(); print(server.__file__); print(a.packaged, a.root)")
    out = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=tmp_path,
                         env=_clean_env(), capture_output=True, text=True, check=True).stdout
    module, where = out.splitlines()
    assert Path(module).is_relative_to(venv) and where.startswith("True ")
    assert Path(where.removeprefix("True ")).is_relative_to(venv)


@pytest.mark.parametrize("name", ["server", "controller", "migrations"])
def test_only_tribo_is_importable_from_the_installed_package(venv, tmp_path, name):
    """The folders are `tribo.<name>` once installed, never top-level packages of their own."""
    python = str(venv / "bin" / "python")
    bare = subprocess.run([python, "-c", f"import {name}"], cwd=tmp_path, env=_clean_env(),
                          capture_output=True, text=True, check=False)
    assert bare.returncode == 1 and f"No module named '{name}'" in bare.stderr, bare.stderr
    subprocess.run([python, "-c", f"import tribo.{name}"], cwd=tmp_path, env=_clean_env(),
                   check=True, timeout=120)


def test_dashboard_and_uplot_are_served(server):
    page = httpx.get(f"{server}/", timeout=30)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert page.text == (WEB / "index.html").read_text()
    assert '<script type="module" src="/app/main.js">' in page.text
    js = httpx.get(f"{server}/vendor/uplot/uPlot.esm.js", timeout=30)
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert js.content == (NPM / "uplot" / "dist" / "uPlot.esm.js").read_bytes()
    assert httpx.get(f"{server}/app/main.js", timeout=30).status_code == 200
    assert httpx.get(f"{server}/vendor/uplot/uPlot.min.css", timeout=30).status_code == 200


def test_docs_render_in_chromium_without_leaving_the_machine(server, browser):
    operations = sum(len(ops) for ops in httpx.get(f"{server}/openapi.json", timeout=30)
                     .json()["paths"].values())
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    refused: list[str] = []  # requests for anything but the console: aborted, and listed
    errors: list[str] = []

    def route(r) -> None:
        parts = urlsplit(r.request.url)
        if f"{parts.scheme}://{parts.netloc}" != server:
            refused.append(r.request.url)
            r.abort()
        elif r.request.resource_type == "document":
            response = r.fetch()
            headers = dict(response.headers)
            headers.setdefault("content-security-policy", CSP)
            r.fulfill(response=response, headers=headers)
        else:
            r.continue_()

    context.route("**/*", route)
    context.add_init_script("window.__csp = []; document.addEventListener("
                            "'securitypolicyviolation', e => window.__csp.push("
                            "e.violatedDirective + ' ' + e.blockedURI));")
    page = context.new_page()
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    try:
        page.goto(f"{server}/docs")
        page.locator(".opblock", has_text="/api/runs").first.wait_for(timeout=60_000)
        expect(page.locator(".opblock")).to_have_count(operations, timeout=30_000)
        expect(page.locator(".info .title")).to_contain_text("tribo console")
        paths = page.locator(".opblock-summary-path").all_inner_texts()
        assert "/api/runs" in {p.replace("\u200b", "") for p in paths}
        violations = page.evaluate("window.__csp")
    finally:
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "wheel_docs.png"))
        context.close()
    assert not refused, refused
    assert not violations, violations
    assert not errors, errors


def test_a_short_run_completes(server):
    r = httpx.post(f"{server}/api/runs", json={"recipe": SHORT}, timeout=30)
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    run = wait_for(f"run {run_id} to end",  # not for a time: the timeout only bounds a hang
                   lambda: httpx.get(f"{server}/api/runs/{run_id}", timeout=30).json(),
                   lambda run: run["status"] in ENDED, RUN_TIMEOUT_S, interval_s=0.2)
    assert run["status"] == "completed", run
    trace = httpx.get(f"{server}/api/runs/{run_id}/trace.csv", timeout=60)
    assert trace.status_code == 200 and trace.headers["content-type"].startswith("text/csv")
    assert len(trace.text.splitlines()) > 100

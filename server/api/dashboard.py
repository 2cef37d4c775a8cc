"""The browser dashboard: its files served at `/`, uPlot's distribution at `/vendor/uplot/`.

The dashboard is plain ES modules (no build step); its third-party code (uPlot here,
Swagger UI for /docs in `server.api.docs`) is installed from npm into `web/node_modules`
(`npm ci` in `web/`) and served from there, never copied into the repository. A wheel
carries its own copy, made when the wheel is built (setup.py), in `server/web_dist/` with
the npm files under `vendor/`: `web_assets()` is the one place that decides which is served.

The dashboard is mounted at `/`, last, so it is what answers a path no route took. A path
some route of the app takes with other methods (`GET /api/auth/login`, `PUT /api/estop`)
is not the dashboard's: it gets 405 with `Allow` listing every method the app serves there
(FastAPI's own 405 names only the first route's); a path nothing takes, 404. uPlot's
files at `/vendor/uplot/` follow the same rule: 405 for one of them asked with another
method than GET or HEAD, 404 for a path that is none of them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from fastapi import FastAPI
from starlette.exceptions import HTTPException
from starlette.responses import Response
from starlette.routing import BaseRoute, Match
from starlette.staticfiles import StaticFiles
from starlette.types import Receive, Scope, Send

CHECKOUT_WEB = Path(__file__).resolve().parents[2] / "web"
"""The dashboard in a checkout (a source or editable install): npm's files in node_modules/."""
PACKAGED_WEB = Path(__file__).resolve().parents[1] / "web_dist"
"""The copy an installed wheel carries (setup.py makes it): npm's files in vendor/."""
_HIDDEN = ("node_modules", "vendor", "package.json", "package-lock.json")
METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")
"""The methods a 405's `Allow` may list: every one a route of the app could serve."""
_STATIC_METHODS = ("GET", "HEAD")


class WebAssetsMissing(RuntimeError):
    """The dashboard or its npm dependencies are not installed."""


@dataclass(frozen=True)
class WebAssets:
    """Where the dashboard's own files and the npm packages' files it serves are."""

    root: Path
    """index.html, style.css, app/, docs-init.js."""
    uplot: Path
    """uPlot's dist/."""
    swagger_ui: Path
    """swagger-ui-dist's files (only those `server.api.docs` serves are packaged)."""
    packaged: bool

    @classmethod
    def checkout(cls, web: Path) -> WebAssets:
        """A web/ folder laid out as in the repository, `npm ci` run in it."""
        npm = web / "node_modules"
        return cls(web, npm / "uplot" / "dist", npm / "swagger-ui-dist", packaged=False)

    @classmethod
    def packaged_copy(cls, web: Path) -> WebAssets:
        """The copy setup.py puts into a wheel."""
        return cls(web, web / "vendor" / "uplot", web / "vendor" / "swagger-ui", packaged=True)

    def missing(self, what: Path) -> WebAssetsMissing:
        """The refusal for a missing npm file, with what fixes it."""
        if self.packaged:
            return WebAssetsMissing(f"the installed package is incomplete ({what} not found): "
                                    "rebuild the wheel after `npm ci` in web/")
        return WebAssetsMissing(f"the dashboard's npm dependencies are missing ({what} not "
                                f"found): run `npm ci` in web/ ({self.root})")


def web_assets(web_dir: Path | str | None = None) -> WebAssets:
    """The dashboard to serve: `web_dir` (laid out as web/ is) when given; otherwise the copy
    packaged in the wheel when installed from one, else the checkout's web/ (a source or
    editable install, which never has the packaged copy)."""
    if web_dir is not None:
        return WebAssets.checkout(Path(web_dir))
    if (PACKAGED_WEB / "index.html").is_file():
        return WebAssets.packaged_copy(PACKAGED_WEB)
    return WebAssets.checkout(CHECKOUT_WEB)


def allowed_methods(routes: Sequence[BaseRoute], scope: Scope) -> list[str]:
    """The methods (of `METHODS`, in that order) for which one of `routes` takes the path of
    `scope` (an HTTP request's): what a 405 for it lists in `Allow`. Asked of the routes
    themselves (`matches`, once per route: a route that takes the path gives its `methods`;
    only a router included in the app, which has none of its own, is asked again per
    method), so that routers included in routers and path convertors count as they do
    when a request is routed; a route that takes every method (a mount, this dashboard)
    says nothing about methods and is left out."""
    allowed: set[str] = set()
    for route in routes:  # one `matches` each: PARTIAL is the path without the method
        match = route.matches(scope)[0]
        if match is Match.NONE:
            continue
        methods = getattr(route, "methods", None)
        if methods:
            allowed |= set(methods)
        elif match is Match.PARTIAL:  # a router included in the app's (FastAPI keeps it
            # whole, its routes' methods its own): asked per method, this one route only
            taken = {method for method in METHODS
                     if route.matches({**scope, "method": method})[0] is Match.FULL}
            if len(taken) < len(METHODS):
                allowed |= taken
    return [method for method in METHODS if method in allowed]


class _Files(StaticFiles):
    """Static files whose path is nothing at all get 404 whatever the method; one of their
    files, asked with a method other than GET and HEAD, 405 with `Allow: GET, HEAD`."""

    async def get_response(self, path: str, scope: Scope) -> Response:
        if scope["method"] not in _STATIC_METHODS:
            await super().get_response(path, {**scope, "method": "GET"})  # 404 if nothing
            raise HTTPException(status_code=405, headers={"Allow": ", ".join(_STATIC_METHODS)})
        return await super().get_response(path, scope)


class _Dashboard(_Files):
    """The dashboard's folder without its npm files and manifests; always revalidated; a
    path that routes of the app take with other methods gets their 405."""

    def __init__(self, *, directory: Path, routes: Callable[[], Sequence[BaseRoute]]) -> None:
        super().__init__(directory=directory, html=True)
        self._routes = routes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        except HTTPException as exc:
            # not a file of the dashboard (asked only then: the dashboard's own files are
            # served without looking at every route): the app's path with another method?
            if exc.status_code in (404, 405) and scope["type"] == "http":
                allowed = allowed_methods(self._routes(), scope)
                if allowed:
                    raise HTTPException(status_code=405,
                                        headers={"Allow": ", ".join(allowed)}) from None
            raise

    async def get_response(self, path: str, scope: Scope) -> Response:
        first = Path(path).parts[0] if Path(path).parts else ""
        if first in _HIDDEN or first.startswith("."):
            raise HTTPException(status_code=404)
        response = await super().get_response(path, scope)
        response.headers.setdefault("cache-control", "no-cache")
        return response


def mount_web(app: FastAPI, web_dir: Path | str | None = None) -> None:
    """Serve the dashboard at `/` and uPlot at `/vendor/uplot/` (`web_assets(web_dir)`).

    Call it after every other route and mount of the app: the dashboard is mounted at
    `/`, so it answers every path no earlier route took (405 for a path a route takes with
    another method). Raises `WebAssetsMissing` when `index.html` or uPlot
    (`web/node_modules`, installed by `npm ci`) is missing.
    """
    assets = web_assets(web_dir)
    if not (assets.root / "index.html").is_file():
        raise WebAssetsMissing(f"the dashboard is missing: no {assets.root / 'index.html'}")
    if not (assets.uplot / "uPlot.esm.js").is_file():
        raise assets.missing(assets.uplot)
    app.mount("/vendor/uplot", _Files(directory=assets.uplot), name="vendor-uplot")
    app.mount("/", _Dashboard(directory=assets.root, routes=lambda: app.router.routes),
              name="web")

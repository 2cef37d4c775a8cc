"""The browser dashboard: `web/` served at `/`, uPlot's distribution at `/vendor/uplot/`.

The dashboard is plain ES modules (no build step); its only third-party code is uPlot,
installed from npm into `web/node_modules` (`npm ci` in `web/`) and served from there,
never copied into the repository.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

WEB_DIR = Path(__file__).resolve().parents[2] / "web"
UPLOT_DIST = Path("node_modules") / "uplot" / "dist"
_HIDDEN = ("node_modules", "package.json", "package-lock.json")


class WebAssetsMissing(RuntimeError):
    """The dashboard or its npm dependencies are not installed."""


class _Dashboard(StaticFiles):
    """`web/` without its npm folder and manifests; always revalidated by the browser."""

    async def get_response(self, path: str, scope: Scope) -> Response:
        first = Path(path).parts[0] if Path(path).parts else ""
        if first in _HIDDEN or first.startswith("."):
            raise HTTPException(status_code=404)
        response = await super().get_response(path, scope)
        response.headers.setdefault("cache-control", "no-cache")
        return response


def mount_web(app: FastAPI, web_dir: Path | str | None = None) -> None:
    """Serve the dashboard at `/` and uPlot at `/vendor/uplot/`.

    Call it after every other route and mount of the app: the dashboard is mounted at
    `/`, so it answers every path no earlier route took. Raises `WebAssetsMissing` when
    `web/index.html` or uPlot (`web/node_modules`, installed by `npm ci`) is missing.
    """
    web = Path(web_dir) if web_dir is not None else WEB_DIR
    if not (web / "index.html").is_file():
        raise WebAssetsMissing(f"the dashboard is missing: no {web / 'index.html'}")
    uplot = web / UPLOT_DIST
    if not (uplot / "uPlot.esm.js").is_file():
        raise WebAssetsMissing(
            f"the dashboard's npm dependencies are missing ({uplot} not found): "
            f"run `npm ci` in web/ ({web})")
    app.mount("/vendor/uplot", StaticFiles(directory=uplot), name="vendor-uplot")
    app.mount("/", _Dashboard(directory=web, html=True), name="web")

"""The browser dashboard: its files served at `/`, uPlot's distribution at `/vendor/uplot/`.

The dashboard is plain ES modules (no build step); its third-party code (uPlot here,
Swagger UI for /docs in `server.api.docs`) is installed from npm into `web/node_modules`
(`npm ci` in `web/`) and served from there, never copied into the repository. A wheel
carries its own copy, made when the wheel is built (setup.py), in `server/web_dist/` with
the npm files under `vendor/`: `web_assets()` is the one place that decides which is served.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fastapi import FastAPI, HTTPException
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

CHECKOUT_WEB = Path(__file__).resolve().parents[2] / "web"
"""The dashboard in a checkout (a source or editable install): npm's files in node_modules/."""
PACKAGED_WEB = Path(__file__).resolve().parents[1] / "web_dist"
"""The copy an installed wheel carries (setup.py makes it): npm's files in vendor/."""
_HIDDEN = ("node_modules", "vendor", "package.json", "package-lock.json")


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


class _Dashboard(StaticFiles):
    """The dashboard's folder without its npm files and manifests; always revalidated."""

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
    `/`, so it answers every path no earlier route took. Raises `WebAssetsMissing` when
    `index.html` or uPlot (`web/node_modules`, installed by `npm ci`) is missing.
    """
    assets = web_assets(web_dir)
    if not (assets.root / "index.html").is_file():
        raise WebAssetsMissing(f"the dashboard is missing: no {assets.root / 'index.html'}")
    if not (assets.uplot / "uPlot.esm.js").is_file():
        raise assets.missing(assets.uplot)
    app.mount("/vendor/uplot", StaticFiles(directory=assets.uplot), name="vendor-uplot")
    app.mount("/", _Dashboard(directory=assets.root, html=True), name="web")

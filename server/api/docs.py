"""The API's documentation at `/docs`: Swagger UI served by the console itself, not a CDN.

FastAPI's own page loads Swagger UI from a CDN (a blank page without internet) and starts
it with an inline script, which the console's Content-Security-Policy (`script-src 'self'`)
refuses. Here Swagger UI comes from npm's `swagger-ui-dist` (`npm ci` in web/; a wheel
carries a copy), only the files the page needs served at `/vendor/swagger-ui/`, and it is
started by our own `docs-init.js` (served at `/docs/init.js`), which reads the document's
URL from the page. The document stays at `/openapi.json`.
"""

from __future__ import annotations

from html import escape
from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse, HTMLResponse
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

from tribo.server.api.dashboard import WebAssets, WebAssetsMissing, web_assets
from tribo.server.auth.guard import PUBLIC

VENDOR_URL = "/vendor/swagger-ui"
INIT_URL = "/docs/init.js"
INIT_FILE = "docs-init.js"
SWAGGER_FILES = ("swagger-ui-bundle.js", "swagger-ui.css", "favicon-16x16.png",
                 "favicon-32x32.png")
"""What the page loads from swagger-ui-dist (setup.py packages these; keep the two alike).
The bundle loads nothing more: its icons are inline SVG, its only request the document."""

PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <meta name="viewport" content="width=device-width, initial-scale=1">
  <title>{title} - API documentation</title>
  <link rel="icon" type="image/png" sizes="32x32" href="{vendor}/favicon-32x32.png">
  <link rel="icon" type="image/png" sizes="16x16" href="{vendor}/favicon-16x16.png">
  <link rel="stylesheet" href="{vendor}/swagger-ui.css">
</head>
<body>
  <noscript>The API documentation needs JavaScript; the document itself is at
    <a href="{openapi}">{openapi}</a>.</noscript>
  <div id="swagger-ui" data-openapi-url="{openapi}"></div>
  <script src="{vendor}/swagger-ui-bundle.js"></script>
  <script src="{init}"></script>
</body>
</html>
"""


class _SwaggerFiles(StaticFiles):
    """swagger-ui-dist's folder, but only SWAGGER_FILES: not its demo index.html (which
    points at a public petstore) nor its manifest or source maps."""

    async def get_response(self, path: str, scope: Scope) -> Response:
        if path not in SWAGGER_FILES:
            raise HTTPException(status_code=404)
        return await super().get_response(path, scope)


def docs_page(title: str, openapi_url: str) -> str:
    """The /docs page: no inline script, every asset from the console."""
    return PAGE.format(title=escape(title), openapi=escape(openapi_url, quote=True),
                       vendor=VENDOR_URL, init=INIT_URL)


def install_docs(app: FastAPI, web_dir: Path | str | None = None) -> None:
    """Serve Swagger UI at `/docs` for the app's `/openapi.json`, from `web_assets(web_dir)`.

    Create the app with `docs_url=None, redoc_url=None`, and call this before `mount_web`
    (its `/` would take `/docs`). Raises `WebAssetsMissing` when a file is missing.
    """
    assets: WebAssets = web_assets(web_dir)
    init = assets.root / INIT_FILE
    if not init.is_file():
        raise WebAssetsMissing(f"the API documentation's start-up script is missing: no {init}")
    for name in SWAGGER_FILES:
        if not (assets.swagger_ui / name).is_file():
            raise assets.missing(assets.swagger_ui / name)
    if app.openapi_url is None:
        raise ValueError("the app serves no OpenAPI document (openapi_url=None)")
    page = docs_page(app.title, app.openapi_url)

    @app.get("/docs", include_in_schema=False, dependencies=[PUBLIC])
    async def docs() -> HTMLResponse:
        """On the event loop (no thread hop): the live benchmark's reference route."""
        return HTMLResponse(page, headers={"cache-control": "no-cache"})

    @app.get(INIT_URL, include_in_schema=False, dependencies=[PUBLIC])
    async def docs_init() -> FileResponse:
        return FileResponse(init, media_type="text/javascript",
                            headers={"cache-control": "no-cache"})

    app.mount(VENDOR_URL, _SwaggerFiles(directory=assets.swagger_ui), name="vendor-swagger-ui")

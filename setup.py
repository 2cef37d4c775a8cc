"""Build hook: a wheel carries the dashboard and the npm files it serves.

The dashboard (web/) and its npm dependencies (uPlot, Swagger UI for /docs; installed in
web/node_modules by `npm ci`, never in git) are copied into the wheel when it is built, as
`server/web_dist/` (npm's files under `vendor/`), into the build directory only, never into
the checkout: `server.api.dashboard.web_assets()` serves that copy when installed from a
wheel. An editable install (`pip install -e .`) copies nothing: it serves web/ itself.

The one import package: the repository keeps its top-level folders (controller/, server/,
migrations/), and the distribution installs them as `tribo.controller`, `tribo.server` and
`tribo.migrations` under `tribo` (tribo/), so nothing but `tribo` lands at the top of
site-packages (a `server` package of another distribution cannot collide with ours). The
editable install maps the same names onto the checkout's folders.
Everything else is in pyproject.toml.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py
from setuptools.errors import FileError

WEB = Path(__file__).resolve().parent / "web"
FOLDERS = {"tribo.controller": "controller", "tribo.server": "server",
           "tribo.migrations": "migrations"}
"""The repository's folders that are subpackages of `tribo` (tribo/ itself is the top)."""
PACKAGE_DIR = {"tribo": "tribo", **FOLDERS}
PACKAGES = ["tribo", *(f"{name}{sub[len(folder):]}" for name, folder in FOLDERS.items()
                      for sub in find_packages(include=[folder, f"{folder}.*"]))]
"""Every package under `tribo`: the folders with an __init__.py (migrations/versions/ is
package data, not a package)."""
PACKAGED = Path("tribo") / "server" / "web_dist"
DASHBOARD = ("index.html", "style.css", "docs-init.js", "app/*.js")
"""The dashboard's own files, as globs in web/."""
NPM = (("vendor/uplot", "uplot/dist", ("*",)),
       ("vendor/uplot", "uplot", ("LICENSE",)),
       ("vendor/swagger-ui", "swagger-ui-dist", ("swagger-ui-bundle.js", "swagger-ui.css",
                                                 "favicon-16x16.png", "favicon-32x32.png")),
       ("vendor/swagger-ui", "swagger-ui-dist", ("LICENSE", "NOTICE",
                                                 "swagger-ui-bundle.js.LICENSE.txt")))
"""Where npm's files go in the copy: (folder in the copy, folder in node_modules, globs).
The Swagger UI files are server.api.docs.SWAGGER_FILES (tests/packaging checks they agree);
each package's licence and notices go with it (MIT, Apache-2.0: shipping them requires it)."""


class BuildMissing(FileError):
    """A file the wheel needs is not there (setuptools prints it as `error: ...`)."""


def _copy(source: Path, patterns: tuple[str, ...], dest: Path) -> list[Path]:
    """The files of `source` matching `patterns`, copied to `dest` (keeping subfolders)."""
    copied = []
    for pattern in patterns:
        found = sorted(p for p in source.glob(pattern) if p.is_file())
        if not found:
            raise BuildMissing(f"no {source / pattern}")
        for path in found:
            target = dest / path.relative_to(source)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
            copied.append(target)
    return copied


def copy_web(dest: Path) -> list[Path]:
    """The dashboard and its npm files copied into `dest` (emptied first: no stale file)."""
    if not (WEB / "index.html").is_file():
        raise BuildMissing(f"{WEB} is missing (an sdist carries no dashboard): build the wheel "
                           "from the checkout with `python -m build --wheel`")
    if not (WEB / "node_modules").is_dir():
        raise BuildMissing(f"{WEB / 'node_modules'} is missing: run npm ci in web/ first "
                           "(the wheel carries the dashboard's npm packages)")
    shutil.rmtree(dest, ignore_errors=True)
    copied = _copy(WEB, DASHBOARD, dest)
    for folder, package, patterns in NPM:
        try:
            copied += _copy(WEB / "node_modules" / package, patterns, dest / folder)
        except BuildMissing as exc:
            raise BuildMissing(f"{exc}: run npm ci in web/ first") from None
    return copied


class BuildPyWithWeb(build_py):
    """build_py, then the dashboard's copy into the build directory (not for editable)."""

    def run(self) -> None:
        super().run()
        if not self.editable_mode:
            self._web = copy_web(Path(self.build_lib) / PACKAGED)

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        return [*super().get_outputs(include_bytecode),
                *(str(p) for p in getattr(self, "_web", []))]


setup(packages=PACKAGES, package_dir=PACKAGE_DIR, cmdclass={"build_py": BuildPyWithWeb})

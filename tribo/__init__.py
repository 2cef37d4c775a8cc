"""tribo: operator console and test sequencer for a servo-controlled pin-on-disk tribometer.

The one import package of the distribution. Its parts live in the repository's top-level
folders and are mapped under this name when installed (setup.py): `tribo.controller` is
controller/ (the simulated rig and the control system, pure), `tribo.server` is server/ (the
console: API, control process, storage, reports), `tribo.migrations` is migrations/ (the
database's Alembic revisions). Nothing else is put at the top of site-packages.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tribo")
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"

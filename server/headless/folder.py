"""The folder of a headless run (`tribo run --out DIR`): which files make it a run's.

Kept apart from `server.headless.run` so that the command line names them (--help, the
refusal) without loading the engine.
"""

from __future__ import annotations

from pathlib import Path

RUN_FILES = ("trace.csv", "summary.json", "profile.csv", "stribeck.csv", "report.html",
             "report.pdf")
"""What a headless run writes into its folder, and the report `tribo report` makes of it.
A folder holding any of them holds a run."""


def run_files(folder: Path) -> list[Path]:
    """The files of a run (RUN_FILES) that `folder` holds: a new run there would leave the
    old one's beside its own (a profile.csv the new run did not record, a stale report)."""
    return [folder / name for name in RUN_FILES
            if (folder / name).is_file() or (folder / name).is_symlink()]

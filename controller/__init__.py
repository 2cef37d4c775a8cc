"""The simulated tribometer and its control system: pure, deterministic, stepped at T.

The plant and sensor kernels are compiled by numba with an on-disk cache. Numba checks
only the file a cached function is defined in, not the files of the kernels it calls, so
the cache folder is keyed by a hash of every kernel source: any edit recompiles them all.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_KERNEL_SOURCES = ("rig_io.py", "stribeck.py", "sim/drive.py", "sim/surface.py", "sim/plant.py",
                   "sim/sensors.py")


def _kernel_cache_dir() -> Path:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in _KERNEL_SOURCES:
        digest.update((here / name).read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "tribo" / "numba" / digest.hexdigest()[:16]


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = str(_kernel_cache_dir())
    try:  # numba already imported elsewhere: its config read the environment already
        import sys

        if "numba" in sys.modules:
            sys.modules["numba"].core.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
    except AttributeError:
        pass

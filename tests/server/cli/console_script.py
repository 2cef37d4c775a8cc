"""The real `tribo` console script, run as a user runs it (its exit code and its lines)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def run_tribo(*args: str) -> subprocess.CompletedProcess:
    """`tribo ARGS...` in a process of its own, its output captured as text."""
    exe = Path(sys.executable).with_name("tribo")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)

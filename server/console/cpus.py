"""The server's threads stay off the control loop's CPU, where the OS allows."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from tribo.server.control.loop import CONTROL_CPU


def leave_control_cpu() -> set[int] | None:
    """Move the calling thread off CONTROL_CPU (Linux sets affinity per thread): the threads
    and processes it starts from then on inherit it, so the recorder, streaming and the 3D
    view never delay a period; threads started before keep their CPUs (the control
    process's heartbeat, asleep but for a pipe write every 0.2 s). Returns the CPUs it had
    before (None where affinity is not supported)."""
    try:
        before = os.sched_getaffinity(0)
        cpus = before - {CONTROL_CPU}
        if cpus:
            os.sched_setaffinity(0, cpus)
        return before
    except (AttributeError, OSError):
        return None


@contextlib.contextmanager
def thread_cpus(cpus: set[int] | None) -> Iterator[None]:
    """Run the block on `cpus` (this thread only, as Linux applies it): a process spawned
    inside inherits them, so a restarted control process may still claim CONTROL_CPU."""
    if not cpus:
        yield
        return
    try:
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, cpus)
    except (AttributeError, OSError):
        yield
        return
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)

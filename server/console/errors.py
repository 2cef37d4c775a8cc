"""What goes wrong in the console, and how it says so: a request that conflicts with its
state (the API's 409), a store write that failed (logged, the rest of the record still
goes in)."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

log = logging.getLogger("tribo.console")


class ConflictError(RuntimeError):
    """The request conflicts with the console's state (HTTP 409)."""


@contextlib.contextmanager
def logged(what: str) -> Iterator[None]:
    """Log (not raise) a store write that failed: the record's other parts still go in."""
    try:
        yield
    except Exception:
        log.exception("%s could not be stored", what)

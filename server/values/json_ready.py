"""JSON-ready values: what the store, the control process's messages and the headless
summary all hand out. JSON has no NaN, and the engine's figures are often numpy floats or
nan (a figure that could not be computed)."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Any

import numpy as np


def utcnow() -> datetime:
    """Now, timezone-aware in UTC: every timestamp the store writes comes from here."""
    return datetime.now(UTC)


def as_utc(value: datetime | str) -> datetime:
    """An aware UTC datetime from a datetime or an ISO 8601 string; naive means UTC."""
    if isinstance(value, str):
        value = datetime.fromisoformat(value)
    if not isinstance(value, datetime):
        raise TypeError(f"expected a datetime or an ISO 8601 string, got {type(value).__name__}")
    if value.tzinfo is None:
        return value.replace(tzinfo=UTC)
    return value.astimezone(UTC)


def json_ready(obj: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays become Python ones, NaN/inf become null.

    JSON has no NaN, and the engine's figures are often numpy floats or nan (a figure that
    could not be computed); storing them as-is would give text no strict parser reads.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, float):  # includes np.float64
        return obj if math.isfinite(obj) else None
    if isinstance(obj, int):
        return obj
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, np.generic):
        return json_ready(obj.item())
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, datetime):
        return as_utc(obj).isoformat()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable: {obj!r}")

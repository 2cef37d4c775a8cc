"""Column types that keep what the store hands out JSON-ready on every backend."""

from __future__ import annotations

from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.types import TypeDecorator

from tribo.server.values.json_ready import as_utc, json_ready, utcnow  # noqa: F401 - re-exported


def iso(value: datetime | None) -> str | None:
    """A stored timestamp as the store hands it out: ISO 8601 in UTC (None stays None)."""
    return None if value is None else as_utc(value).isoformat()


class JSONDoc(TypeDecorator):
    """JSON; Python None is SQL NULL, and values are made JSON-ready before they are stored."""

    impl = sa.JSON(none_as_null=True)
    cache_ok = True

    def process_bind_param(self, value: Any, dialect: sa.Dialect) -> Any:
        return json_ready(value)


class LenientJSONDoc(JSONDoc):
    """JSONDoc whose stored text, when it is not JSON (a row edited by hand), reads back as
    that text: the reader gets a value to refuse, not an exception that fails every query
    of the row."""

    cache_ok = True

    def result_processor(self, dialect: sa.Dialect, coltype: Any) -> Any:
        process = super().result_processor(dialect, coltype)
        if process is None:
            return None

        def lenient(value: Any) -> Any:
            try:
                return process(value)
            except ValueError:  # json.JSONDecodeError
                return value

        return lenient


class UTCDateTime(TypeDecorator):
    """A timestamp that is always an aware UTC datetime in Python, whatever the backend.

    SQLite keeps no time zone: values are stored as UTC and read back tagged as UTC.
    """

    impl = sa.DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: Any, dialect: sa.Dialect) -> datetime | None:
        return None if value is None else as_utc(value)

    def process_result_value(self, value: Any, dialect: sa.Dialect) -> datetime | None:
        return None if value is None else as_utc(value)

"""Trace rows as CSV text, each column with its own decimals (`controller.trace`).

`tribo run` writes a trace.csv of 1.8 million rows for an hour of recipe and the API
streams the same text, so formatting is a compiled kernel over blocks of rows: the same
characters as Python's ``"%.{d}f" % value`` (nan, inf, -0.000 included), about 30 times
faster. It rounds the exact binary value, as Python does: the encoders' steps make many
values lie within a rounding error of a decimal midpoint (0.0000005 mm a count), so the
product by 10**d is carried with its exact error (Dekker) and ties go to even. A value too
large for that (above 2**50 once scaled) sends its block through Python's formatting.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from tribo.controller.trace import COLUMNS, TRACE_COLUMNS

HEADER = ",".join(TRACE_COLUMNS) + "\n"
DECIMALS = np.array([c.decimals for c in COLUMNS], dtype=np.int64)
ROW_FORMAT = ",".join(f"%.{c.decimals}f" for c in COLUMNS) + "\n"
"""The same row through Python's formatting: the kernel's reference."""

_MAX_EXACT = 2.0**50  # below this a scaled value's fraction and error add without loss
_SPLIT = 134217729.0  # 2**27 + 1: Veltkamp's splitter for Dekker's exact product
_BYTES_PER_VALUE = 32


_POW10 = np.array([10**i for i in range(19)], dtype=np.int64)
_SCALE = np.array([10.0**i for i in range(19)])


@njit(cache=True)
def _write_fixed(out, pos, q, d):
    """Write q / 10**d with exactly d decimals (0 <= q < 10**18, d < 18): q's digits, zero
    padded to at least d + 1, written from the last, with a point before the last d."""
    n = d + 1
    while q >= _POW10[n]:
        n += 1
    end = pos + n + (1 if d > 0 else 0)
    i = end - 1
    for _ in range(d):
        out[i] = 48 + q % 10
        q //= 10
        i -= 1
    if d > 0:
        out[i] = 46  # .
        i -= 1
    while i >= pos:
        out[i] = 48 + q % 10
        q //= 10
        i -= 1
    return end


@njit(cache=True)
def _product_error(a, b, p):
    """The rounding error of p = a * b: a * b == p + error exactly (Dekker's two-product)."""
    c = _SPLIT * a
    a_hi = c - (c - a)
    a_lo = a - a_hi
    c = _SPLIT * b
    b_hi = c - (c - b)
    b_lo = b - b_hi
    return ((a_hi * b_hi - p) + a_hi * b_lo + a_lo * b_hi) + a_lo * b_lo


@njit(cache=True)
def _round_scaled(x, scale):
    """x * scale rounded to the nearest integer as the exact product would be, ties to
    even (what Python's float formatting does); -1 when the product is too large."""
    y = x * scale
    if y >= _MAX_EXACT:
        return -1
    whole = math.floor(y)
    # the sign of (exact product - whole - 0.5): y - whole is exact, and so is its
    # difference from 0.5 whenever it could come out near zero (Sterbenz)
    above = (y - whole - 0.5) + _product_error(x, scale, y)
    q = np.int64(whole)
    if above > 0.0 or (above == 0.0 and q % 2 == 1):
        q += 1
    return q


@njit(cache=True)
def _format_block(rows, decimals, out):
    """Format `rows` into `out`; the bytes written, or -1 when a value needs Python."""
    pos = 0
    n_rows, n_cols = rows.shape
    for r in range(n_rows):
        for c in range(n_cols):
            x = rows[r, c]
            d = decimals[c]
            if c:
                out[pos] = 44  # ,
                pos += 1
            if x != x:
                out[pos] = 110  # nan
                out[pos + 1] = 97
                out[pos + 2] = 110
                pos += 3
                continue
            if math.copysign(1.0, x) < 0.0:
                out[pos] = 45  # -
                pos += 1
                x = -x
            if x == math.inf:
                out[pos] = 105  # inf
                out[pos + 1] = 110
                out[pos + 2] = 102
                pos += 3
                continue
            q = _round_scaled(x, _SCALE[d])
            if q < 0:
                return -1
            pos = _write_fixed(out, pos, q, d)
        out[pos] = 10  # newline
        pos += 1
    return pos


def format_rows(rows: np.ndarray) -> bytes:
    """CSV lines of trace rows (n, len(TRACE_COLUMNS)), exactly as ROW_FORMAT prints."""
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(DECIMALS):
        raise ValueError(f"trace rows must be (n, {len(DECIMALS)}), got {rows.shape}")
    out = np.empty(rows.shape[0] * rows.shape[1] * _BYTES_PER_VALUE + rows.shape[0], np.uint8)
    n = _format_block(rows, DECIMALS, out)
    if n < 0:
        return "".join(ROW_FORMAT % tuple(r) for r in rows.tolist()).encode()
    return out[:n].tobytes()


STRIBECK_COLUMNS = ("sliding_speed_m_s", "friction_coefficient", "accelerating_mu",
                    "decelerating_mu")
"""A Stribeck curve's columns: at each speed bin the mean of the two branches (what the fit
is made on), then each branch (`controller.stribeck.process_stribeck`)."""
STRIBECK_HEADER = ",".join(STRIBECK_COLUMNS) + "\n"


def _fixed(value: float | None, decimals: int) -> str:
    return "nan" if value is None else f"{value:.{decimals}f}"


def stribeck_column(points: Mapping[str, Any], name: str) -> list[float | None]:
    """A Stribeck column of stored points, one value per speed, a number or None: a column
    a record does not keep (the branches of an older run) or keeps broken is all None, so
    no stored record can break a download or a report."""
    speeds = points.get("sliding_speed_m_s")
    if not isinstance(speeds, list):  # not a curve at all: no rows
        return []
    values = points.get(name)
    if not isinstance(values, list) or len(values) != len(speeds):
        return [None] * len(speeds)
    return [float(v) if isinstance(v, int | float) and not isinstance(v, bool)
            and math.isfinite(v) else None for v in values]


def stribeck_lines(points: Mapping[str, Any]) -> list[str]:
    """A Stribeck curve's CSV lines, header first, from its points (`StribeckCurve.as_dict`
    or the stored points); a stored NaN (null) prints as nan, and so do the branches of a
    curve stored before they were kept."""
    columns = [stribeck_column(points, name) for name in STRIBECK_COLUMNS]
    return [STRIBECK_HEADER] + [
        ",".join(_fixed(value, 6) for value in row) + "\n"
        for row in zip(*columns, strict=True)]

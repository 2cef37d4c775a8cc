"""Trace rows as CSV text, each column with its own decimals (`controller.trace`).

`tribo run` writes a trace.csv of 1.8 million rows for an hour of recipe and the API
streams the same text, so formatting is a compiled kernel over blocks of rows: the same
characters as Python's ``"%.{d}f" % value`` (nan, inf, -0.000 included), about 30 times
faster. A value the kernel cannot print exactly (a decimal tie, or more than 15
significant digits) sends its block through Python's formatting instead, so the text is
always the one ``%`` would give.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controller.trace import COLUMNS, TRACE_COLUMNS

HEADER = ",".join(TRACE_COLUMNS) + "\n"
DECIMALS = np.array([c.decimals for c in COLUMNS], dtype=np.int64)
ROW_FORMAT = ",".join(f"%.{c.decimals}f" for c in COLUMNS) + "\n"
"""The same row through Python's formatting: the kernel's reference."""

_MAX_EXACT = 2.0**53  # a scaled value up to this is an exact integer in float64
_BYTES_PER_VALUE = 32


@njit(cache=True)
def _write_digits(out, pos, value, width):
    """Write the non-negative integer `value` with at least `width` digits (zero padded)."""
    n = 0
    tmp = value
    while True:
        n += 1
        tmp //= 10
        if tmp == 0:
            break
    if n < width:
        n = width
    for i in range(n - 1, -1, -1):
        out[pos + i] = 48 + value % 10
        value //= 10
    return pos + n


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
            scale = 10.0 ** d
            y = x * scale
            if y >= _MAX_EXACT:
                return -1
            whole = math.floor(y)
            frac = y - whole
            if abs(frac - 0.5) <= y * 4e-16 + 1e-300:  # a tie, or too close to tell
                return -1
            q = np.int64(whole) + (1 if frac > 0.5 else 0)
            p = np.int64(scale)
            pos = _write_digits(out, pos, q // p, 1)
            if d > 0:
                out[pos] = 46  # .
                pos += 1
                pos = _write_digits(out, pos, q % p, d)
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


STRIBECK_HEADER = "sliding_speed_m_s,friction_coefficient\n"


def _fixed(value: float | None, decimals: int) -> str:
    return "nan" if value is None else f"{value:.{decimals}f}"


def stribeck_lines(sliding_speed_m_s: list[float | None],
                   friction_coefficient: list[float | None]) -> list[str]:
    """A Stribeck curve's CSV lines, header first (a stored NaN, null, prints as nan)."""
    return [STRIBECK_HEADER] + [
        f"{_fixed(v, 6)},{_fixed(mu, 6)}\n"
        for v, mu in zip(sliding_speed_m_s, friction_coefficient, strict=True)]

"""The trace's CSV text (server.results.csv_writer): the compiled formatter prints exactly what
Python's "%.{d}f" prints, and does it itself, without falling back to Python.

The encoders' steps put many trace values within a rounding error of a decimal midpoint
(the carrier position moves 0.0000005 mm a count, printed with 6 decimals); those are the
values the formatter must round as the exact binary value, not as its scaled product.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.simrun import run_recipe
from tribo.server.results.csv_writer import (
    _BYTES_PER_VALUE,
    DECIMALS,
    ROW_FORMAT,
    STRIBECK_HEADER,
    _format_block,
    format_rows,
    stribeck_lines,
)


def python_text(rows: np.ndarray) -> bytes:
    return "".join(ROW_FORMAT % tuple(r) for r in rows.tolist()).encode()


def compiled_text(rows: np.ndarray) -> bytes:
    """The kernel's own text; fails if it asked for Python's formatting instead."""
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    out = np.empty(rows.size * _BYTES_PER_VALUE + len(rows), np.uint8)
    n = _format_block(rows, DECIMALS, out)
    assert n >= 0, "the kernel fell back to Python's formatting"
    return out[:n].tobytes()


def near_midpoints(rng: np.random.Generator, n: int) -> np.ndarray:
    """Per column: values at, just above and just below decimal midpoints, encoder steps,
    exact binary ties (0.125 at 2 decimals), and plain values of many magnitudes."""
    cols = []
    for d in DECIMALS.tolist():
        k = rng.integers(-10**7, 10**7, n)
        mid = (k + 0.5) / 10.0**d
        counts = k * (2 * np.pi / 2e6) / (2 * np.pi * 1e3) * 1e3  # mm of encoder counts
        ties = rng.integers(-1000, 1000, n) / 2.0 ** rng.integers(0, 12, n)
        plain = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 6, n)
        cols.append(np.concatenate([mid, np.nextafter(mid, np.inf), np.nextafter(mid, -np.inf),
                                    counts, ties, plain]))
    return np.stack(cols, axis=1)


def test_values_at_decimal_midpoints_print_as_python_prints_them():
    rows = near_midpoints(np.random.default_rng(1), 20_000)
    rows[::97, 5] = np.nan
    rows[::101, 3] = -0.0
    rows[::103, 2] = np.inf
    rows[::107, 4] = -np.inf
    rows[::109, 6] = -1e-9  # prints -0.0000
    assert compiled_text(rows) == python_text(rows)


def test_a_runs_trace_is_formatted_by_the_kernel_as_python_would():
    rows = np.array(run_recipe({"name": "t", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "disk_speed", "rpm": 100, "duration_s": 1.0},
        {"type": "lift_off"}]}).rows, dtype=float)
    assert compiled_text(rows) == python_text(rows)
    assert format_rows(rows) == python_text(rows)


@pytest.mark.parametrize("value", [2.0**50, 1e300])
def test_values_too_large_for_the_kernel_go_through_python(value):
    rows = np.zeros((3, len(DECIMALS)))
    rows[1, 2] = value
    assert format_rows(rows) == python_text(rows)


def test_stribeck_lines_write_both_branches_and_nan_where_a_record_keeps_none():
    curve = {"sliding_speed_m_s": [0.1, 0.2], "friction_coefficient": [0.40, None],
             "accelerating_mu": [0.41, 0.37], "decelerating_mu": [0.39, float("nan")]}
    assert stribeck_lines(curve) == [
        STRIBECK_HEADER, "0.100000,0.400000,0.410000,0.390000\n", "0.200000,nan,0.370000,nan\n"]
    assert STRIBECK_HEADER == (
        "sliding_speed_m_s,friction_coefficient,accelerating_mu,decelerating_mu\n")
    # a run stored before the branches were kept, and one whose branch is broken
    older = {"sliding_speed_m_s": [0.1], "friction_coefficient": [0.4]}
    broken = {**older, "accelerating_mu": [0.4, 0.5], "decelerating_mu": "x"}
    for points in (older, broken):
        assert stribeck_lines(points)[1] == "0.100000,0.400000,nan,nan\n"
    # speeds that are not a list at all: a header and no row, never an exception
    for speeds in (None, 5, {"a": 1}, "0.1"):
        assert stribeck_lines({"sliding_speed_m_s": speeds}) == [STRIBECK_HEADER]

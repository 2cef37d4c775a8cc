"""The trace's columns are defined once: a producer whose row is laid out otherwise is
refused when its module is imported, naming the place and the columns."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tribo.controller.engine import ROW_LAYOUT
from tribo.controller.trace import TRACE_COLUMNS, TraceLayoutError, check_row_layout

ROOT = Path(__file__).resolve().parents[2]


def test_a_row_laid_out_as_the_columns_passes():
    assert check_row_layout(list(TRACE_COLUMNS), "here") == TRACE_COLUMNS


def test_two_columns_swapped_are_refused_at_the_first_one():
    names = list(TRACE_COLUMNS)
    names[3], names[4] = names[4], names[3]
    with pytest.raises(TraceLayoutError) as info:
        check_row_layout(names, "somewhere.py, a row")
    assert str(info.value).startswith(
        f"somewhere.py, a row: value 3 of its row is {TRACE_COLUMNS[4]!r} where COLUMNS "
        f"(controller/trace.py) has {TRACE_COLUMNS[3]!r}")


def test_a_column_missing_or_extra_is_refused_naming_it():
    n = len(TRACE_COLUMNS)
    with pytest.raises(TraceLayoutError) as info:
        check_row_layout(TRACE_COLUMNS[:-1], "p")
    assert (f"p: its row has {n - 1} values, COLUMNS (controller/trace.py) {n} (missing: "
            f"{TRACE_COLUMNS[-1]})") in str(info.value)
    with pytest.raises(TraceLayoutError) as info:
        check_row_layout((*TRACE_COLUMNS, "wear_um"), "p")
    assert f"its row has {n + 1} values, COLUMNS (controller/trace.py) {n} (extra: wear_um)" \
        in str(info.value)


def test_the_engines_row_is_checked_against_the_columns():
    assert ROW_LAYOUT == TRACE_COLUMNS


def test_the_engine_does_not_load_when_the_columns_change():
    """In a process of its own: COLUMNS one column longer than the engine's row."""
    code = ("import tribo.controller.trace as trace\n"
            "trace.TRACE_COLUMNS = (*trace.TRACE_COLUMNS, 'wear_um')\n"
            "import tribo.controller.engine\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode != 0
    assert ("TraceLayoutError: controller/engine.py, Engine.step: its row has "
            f"{len(TRACE_COLUMNS)} values") in out.stderr
    assert "(missing: wear_um)" in out.stderr

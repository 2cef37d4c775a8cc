"""Packing of trace blocks: t_s exact as float64, every other column as float32.

Layout of `data` for a block of n rows and c columns (little-endian, column-major):
    n x float64   column 0, t_s (exact: a window or a plot axis must not drift)
    n x float32   column 1
    ...
    n x float32   column c-1
That is 8n + 4n(c-1) bytes: about half of float64 throughout. float32 keeps ~7
significant digits, finer than any sensor on the rig; the int step column is exact up to
2**24 steps.
"""

from __future__ import annotations

import numpy as np

T_DTYPE = np.dtype("<f8")
VALUE_DTYPE = np.dtype("<f4")


def block_nbytes(n_rows: int, n_cols: int) -> int:
    """Size in bytes of a packed block of this shape."""
    return n_rows * (T_DTYPE.itemsize + VALUE_DTYPE.itemsize * (n_cols - 1))


def as_block(columns: np.ndarray) -> np.ndarray:
    """The caller's rows as a 2-D float64 array, refusing shapes the store cannot keep."""
    arr = np.asarray(columns, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"a trace block is a 2-D array (n_rows, n_cols), got shape {arr.shape}")
    n_rows, n_cols = arr.shape
    if n_rows < 1 or n_cols < 1:
        raise ValueError(f"a trace block needs at least one row and one column, got {arr.shape}")
    if not np.all(np.isfinite(arr[:, 0])):
        raise ValueError("column 0 (t_s) of a trace block must be finite")
    return arr


def pack(arr: np.ndarray) -> bytes:
    """Bytes of a block (see the module docstring for the layout)."""
    t = np.ascontiguousarray(arr[:, 0], dtype=T_DTYPE)
    values = np.ascontiguousarray(arr[:, 1:].T, dtype=VALUE_DTYPE)  # column-major
    return t.tobytes() + values.tobytes()


def unpack_times(data: bytes, n_rows: int, n_cols: int) -> np.ndarray:
    """Column 0 (t_s) of a packed block, without decoding the rest."""
    if len(data) != block_nbytes(n_rows, n_cols):
        raise ValueError(
            f"corrupt trace block: {len(data)} bytes for {n_rows} rows x {n_cols} columns "
            f"(expected {block_nbytes(n_rows, n_cols)})")
    return np.frombuffer(data, dtype=T_DTYPE, count=n_rows)


def unpack_rows(data: bytes, n_rows: int, n_cols: int,
                rows: np.ndarray | slice | None = None) -> np.ndarray:
    """Rows of a packed block as float64 (n, n_cols); `rows` selects some (default: all)."""
    t = unpack_times(data, n_rows, n_cols)
    values = np.frombuffer(data, dtype=VALUE_DTYPE, offset=n_rows * T_DTYPE.itemsize)
    values = values.reshape(n_cols - 1, n_rows)
    if rows is None:
        rows = slice(None)
    t_sel = t[rows]
    out = np.empty((t_sel.shape[0], n_cols), dtype=np.float64)
    out[:, 0] = t_sel
    out[:, 1:] = values[:, rows].T
    return out

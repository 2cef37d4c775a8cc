"""The shared-memory sample ring: exact rows and seqs, wrap-around, a slow reader skipped
ahead with the right count, torn rows never returned, attach from another process."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path

import numpy as np
import pytest

from tribo.controller.engine import TRACE_COLUMNS
from tribo.server.control.ring import (
    DEFAULT_CAPACITY,
    RING_COLUMNS,
    RUN_ID_COLUMN,
    SEQ_COLUMN,
    TRACE_SLICE,
    RingError,
    SampleRing,
)

ROOT = Path(__file__).resolve().parents[3]
WIDTH = len(RING_COLUMNS)


def _row(i: int, run_id: float = -1.0) -> tuple:
    """(run_id, *trace): trace column j holds i + j / 100."""
    return (run_id, *(i + j / 100 for j in range(len(TRACE_COLUMNS))))


def _expected(i: int, run_id: float = -1.0) -> np.ndarray:
    return np.array((float(i), *_row(i, run_id)))


@pytest.fixture
def ring():
    r = SampleRing(capacity=8)
    yield r
    r.close()
    r.unlink()


def test_layout_and_default_capacity():
    assert RING_COLUMNS[:2] == ("seq", "run_id") and RING_COLUMNS[2:] == TRACE_COLUMNS
    assert WIDTH == 2 + len(TRACE_COLUMNS) == 21
    assert DEFAULT_CAPACITY == 65536
    with SampleRing() as r:
        assert r.capacity == 65536 and r.width == WIDTH and r.count == 0
        assert r.latest() is None


def test_a_rows_seq_run_id_and_trace_are_where_the_indexes_say(ring):
    """The recorder and the live stream read a ring row by these indexes only."""
    assert (RING_COLUMNS[SEQ_COLUMN], RING_COLUMNS[RUN_ID_COLUMN]) == ("seq", "run_id")
    assert RING_COLUMNS[TRACE_SLICE] == TRACE_COLUMNS
    ring.write(_row(7, run_id=4))
    ring.write(_row(8, run_id=5))
    row = ring.latest()
    assert (row[SEQ_COLUMN], row[RUN_ID_COLUMN]) == (1.0, 5.0)
    np.testing.assert_array_equal(row[TRACE_SLICE], _row(8)[1:])


def test_write_then_read_gives_the_exact_rows_and_seqs(ring):
    for i in range(5):
        assert ring.write(_row(i, run_id=3)) == i
    rows, next_seq, dropped = ring.read_since(0)
    assert (next_seq, dropped) == (5, 0)
    assert rows.shape == (5, WIDTH)
    np.testing.assert_array_equal(rows, np.stack([_expected(i, 3) for i in range(5)]))
    rows, next_seq, dropped = ring.read_since(5)
    assert rows.shape == (0, WIDTH) and (next_seq, dropped) == (5, 0)
    rows, next_seq, dropped = ring.read_since(3)
    assert rows[:, 0].tolist() == [3.0, 4.0] and (next_seq, dropped) == (5, 0)
    np.testing.assert_array_equal(ring.latest(), _expected(4, 3))
    rows[:] = 0  # a copy: the ring is untouched
    np.testing.assert_array_equal(ring.latest(), _expected(4, 3))


def test_reads_across_the_wrap_around(ring):
    for i in range(5):
        ring.write(_row(i))
    _, seq, _ = ring.read_since(0)
    for i in range(5, 11):  # slots 5, 6, 7, 0, 1, 2
        ring.write(_row(i, run_id=i))
    rows, next_seq, dropped = ring.read_since(seq)
    assert (next_seq, dropped) == (11, 0)
    assert rows[:, 0].tolist() == [5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    np.testing.assert_array_equal(rows, np.stack([_expected(i, i) for i in range(5, 11)]))
    np.testing.assert_array_equal(ring.latest(), _expected(10, 10))


def test_a_slow_reader_is_skipped_ahead_and_told_what_it_missed():
    with SampleRing(capacity=16) as ring:
        for i in range(100):
            ring.write(_row(i))
        # the newest capacity - 1 = 15 rows are safe to read: seq 85..99
        rows, next_seq, dropped = ring.read_since(0)
        assert (next_seq, dropped, len(rows)) == (100, 85, 15)
        assert rows[:, 0].tolist() == [float(i) for i in range(85, 100)]
        np.testing.assert_array_equal(rows[-1], _expected(99))
        rows, next_seq, dropped = ring.read_since(80)
        assert (next_seq, dropped, len(rows)) == (100, 5, 15)
        rows, next_seq, dropped = ring.read_since(90)
        assert (next_seq, dropped, len(rows)) == (100, 0, 10)
        # a seq from the future (a ring recreated under the reader) starts over at now
        rows, next_seq, dropped = ring.read_since(1000)
        assert (next_seq, dropped, len(rows)) == (100, 0, 0)
        with pytest.raises(ValueError):
            ring.read_since(-1)


class _WriterLapsDuringCopy:
    """Stands in for the ring's count: at read_since's re-check (the second read, after the
    copy) the writer has written `extra` more rows."""

    def __init__(self, ring: SampleRing, extra: int) -> None:
        self.real, self.ring, self.extra, self.reads = ring._count_view, ring, extra, 0

    def __getitem__(self, i):
        self.reads += 1
        if self.reads == 2:
            self.ring._count_view = self.real
            for k in range(self.extra):
                self.ring.write(_row(100 + k))
        return self.real[i]

    def __setitem__(self, i, value):
        self.real[i] = value


def test_rows_the_writer_overwrote_during_the_copy_are_dropped_and_counted(ring):
    for i in range(7):
        ring.write(_row(i))
    ring._count_view = _WriterLapsDuringCopy(ring, extra=3)
    rows, next_seq, dropped = ring.read_since(0)
    # copied seq 0..6; meanwhile seq 7..9 went into the slots of 0..2 (and 3 was next)
    assert (next_seq, dropped) == (7, 3)
    assert rows[:, 0].tolist() == [3.0, 4.0, 5.0, 6.0]
    np.testing.assert_array_equal(rows, np.stack([_expected(i) for i in range(3, 7)]))
    rows, next_seq, dropped = ring.read_since(next_seq)
    assert (next_seq, dropped) == (10, 0) and rows[:, 0].tolist() == [7.0, 8.0, 9.0]


def test_attach_from_another_process_reads_and_writes_the_same_block():
    with SampleRing(capacity=64) as ring:
        for i in range(10):
            ring.write(_row(i, run_id=1))
        code = textwrap.dedent("""
            import sys
            from tribo.server.control.ring import SampleRing
            r = SampleRing.attach(sys.argv[1])
            rows, nxt, dropped = r.read_since(0)
            print(len(rows), nxt, dropped, rows[:, 0].sum(), rows[-1, 2])
            for i in range(10, 30):
                r.write((2.0, *([float(i)] * (r.width - 2))))
            r.close()
        """)
        out = subprocess.run([sys.executable, "-c", code, ring.name], cwd=ROOT,
                             capture_output=True, text=True, timeout=60, check=True)
        assert out.stdout.split() == ["10", "10", "0", "45.0", "9.0"]
        assert "leaked" not in out.stderr  # attaching did not hand the block to a tracker
        rows, next_seq, dropped = ring.read_since(10)
        assert (next_seq, dropped, len(rows)) == (30, 0, 20)
        assert rows[:, 0].tolist() == [float(i) for i in range(10, 30)]
        assert set(rows[:, 1].tolist()) == {2.0}
        np.testing.assert_array_equal(rows[:, 2], rows[:, 0])


def test_a_reader_racing_a_fast_writer_never_sees_a_torn_row():
    """Another process writes rows whose every column is the seq, as fast as it can, into a
    small ring; every row read must be whole, the seqs contiguous, and rows read + rows
    dropped must account for every row written."""
    total = 200_000
    with SampleRing(capacity=256) as ring:
        code = textwrap.dedent("""
            import sys
            from tribo.server.control.ring import SampleRing
            r = SampleRing.attach(sys.argv[1])
            for i in range(int(sys.argv[2])):
                r.write((float(i),) * (r.width - 1))
            r.close()
        """)
        writer = subprocess.Popen([sys.executable, "-c", code, ring.name, str(total)],
                                  cwd=ROOT)
        seq = read = dropped = 0
        partial_reads = 0
        try:
            while True:
                done = writer.poll() is not None
                rows, next_seq, lost = ring.read_since(seq)
                if len(rows):
                    assert np.all(rows == rows[:, :1]), "torn row"
                    np.testing.assert_array_equal(
                        rows[:, 0], np.arange(next_seq - len(rows), next_seq))
                read += len(rows)
                dropped += lost
                partial_reads += lost > 0
                assert read + dropped == next_seq
                seq = next_seq
                if done and seq == ring.count:
                    break
        finally:
            writer.wait(timeout=60)
        assert writer.returncode == 0
        assert seq == total and read + dropped == total
        assert read > 0
        print(f"racing reader: {read} rows read, {dropped} dropped in {partial_reads} reads")


def test_attach_refuses_a_block_that_is_not_a_ring():
    shm = SharedMemory(create=True, size=4096)
    try:
        with pytest.raises(RingError):
            SampleRing.attach(shm.name)
    finally:
        shm.close()
        shm.unlink()


def test_close_and_unlink_are_idempotent():
    ring = SampleRing(capacity=4)
    name = ring.name
    ring.write(_row(0))
    ring.close()
    ring.close()
    ring.unlink()
    ring.unlink()
    with pytest.raises(FileNotFoundError):
        SampleRing.attach(name)

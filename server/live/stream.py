"""`WS /ws/live`: the samples of the ring in frames at 25 frames/s, plus status changes.

One `LiveStream` task reads the ring for every client and encodes each frame once; the
clients share it. Each client has a short queue: a client that does not keep up has its
oldest samples frames dropped (the next frame it gets says how many rows it missed in
`skipped`; status frames are never dropped), so a slow client never slows the others, the
event loop, the recorder or the loop.

Paced (real time or a factor), every sample is sent. In `fast` pace the loop writes tens
of thousands of rows a second, more than a browser can draw: the stream is decimated to
about FAST_ROWS_PER_S rows a second (the frame's `every` says one row of how many is
sent); the recorder still stores every sample.

A new client first gets the last BACKLOG_S of samples from the ring (frames marked
``"backlog": true``, at most MAX_BATCH_ROWS rows each, sent at once), so a page opened in
the middle of a run shows its recent past straight away; live frames follow without a gap.

Frames: ``{"type": "hello", "columns": [...], "column_info": [...], "period_s",
"wall_period_s", "backlog_s", "decimated"}`` once; ``{"type": "samples", "skipped", "every",
"first_seq", "newest_seq", "newest_wall_s", "backlog", "rows": [[run_id, *trace]...]}``;
``{"type": "status", "active_run_id", "step_index", "step_type", "control_state",
"estop", "interlock", "trip", "tripped", "queued"}`` on every change (`interlock`: the trip's
reason, `trip`: the trip in full as GET /api/interlocks has it, `tripped`: the names of the
interlocks tripped since the last reset).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from tribo.controller.recipe import step_type
from tribo.controller.trace import COLUMNS
from tribo.server.console.supervisor import Console
from tribo.server.control.pace import parse_pace
from tribo.server.control.ring import RING_COLUMNS, RUN_ID_COLUMN, SEQ_COLUMN

log = logging.getLogger("tribo.live")

FRAME_S = 0.04  # 25 frames/s
MAX_BATCH_ROWS = 1000  # rows per backlog frame
BACKLOG_S = 10.0  # the live view's default window
QUEUE_FRAMES = 25  # a client more than 1 s behind loses its oldest frames
FAST_ROWS_PER_S = 500.0  # what the live view gets in fast pace (the real-time rate)
_SENT = slice(RUN_ID_COLUMN, None)
"""The ring columns a samples frame's rows carry: the run id and the trace row (the seq
goes in the frame's own members)."""

router = APIRouter()


def _clean(rows: list[list[float]]) -> list[list[float | None]]:
    """JSON has no NaN (friction_coefficient without load): send null."""
    return [[v if math.isfinite(v) else None for v in row] for row in rows]


@dataclass(frozen=True)
class Frame:
    """A samples frame, encoded once: only `skipped` differs between clients."""

    rows: int
    body: str  # the JSON object's members after "skipped"

    def text(self, skipped: int) -> str:
        return f'{{"type":"samples","skipped":{skipped},{self.body}}}'


def samples_frame(rows: np.ndarray, newest_wall_s: float | None, backlog: bool,
                  every: int = 1) -> Frame:
    """A frame of ring rows (seq, run_id, trace columns...), dated by the wall time of its
    newest row (None: not known)."""
    members = json.dumps({
        "every": every, "newest_seq": int(rows[-1, SEQ_COLUMN]),
        "first_seq": int(rows[0, SEQ_COLUMN]),
        "newest_wall_s": newest_wall_s, "backlog": backlog,
        "rows": _clean(rows[:, _SENT].tolist())})
    return Frame(len(rows), members[1:-1])


def status_frame(console: Console) -> str:
    """The console's state as the live view shows it."""
    state, records = console.state, console.records
    run_id, step = state.active_run_id, state.current_step
    run = records.run(run_id) if run_id is not None else None
    interlocks = console.latch.interlock_state()
    return json.dumps({
        "type": "status", "active_run_id": run_id, "step_index": step,
        "step_type": step_type(run["recipe_snapshot"], step) if run is not None else None,
        "control_state": state.control_state,
        "estop": console.latch.status(), "interlock": interlocks["interlock"],
        "trip": interlocks["trip"], "tripped": interlocks["tripped"],
        "queued": records.queued_ids()})


class Client:
    """One connection's queue of shared frames and status texts, in the order they came.

    At most QUEUE_FRAMES samples frames wait; beyond that the oldest samples frame goes (its
    rows counted in `skipped`). A status is never dropped: a newer one replaces one still
    waiting behind the same frames, so the client always learns the latest state."""

    def __init__(self) -> None:
        self.items: deque[Frame | str] = deque()
        self.frames = 0
        self.skipped = 0
        self._ready = asyncio.Event()

    def offer(self, item: Frame | str) -> None:
        """Queue without waiting (see the class docstring)."""
        if isinstance(item, Frame):
            if self.frames >= QUEUE_FRAMES:
                oldest = next(i for i, x in enumerate(self.items) if isinstance(x, Frame))
                self.skipped += self.items[oldest].rows
                del self.items[oldest]
                self.frames -= 1
            self.frames += 1
            self.items.append(item)
        elif self.items and isinstance(self.items[-1], str):
            self.items[-1] = item
        else:
            self.items.append(item)
        self._ready.set()

    async def next(self) -> Frame | str:
        while not self.items:
            self._ready.clear()
            await self._ready.wait()
        item = self.items.popleft()
        if isinstance(item, Frame):
            self.frames -= 1
        return item


class LiveStream:
    """The one reader of the ring for the live clients (an asyncio task)."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.factor = parse_pace(console.pace)
        self.cursor = console.host.ring.count
        self.clients: set[Client] = set()
        self.frames = 0
        self._version: int | None = None
        self._status: str | None = None
        self._task: asyncio.Task | None = None

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run(), name="tribo-live")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    @property
    def period_s(self) -> float:
        """The current rig's sampling period (a rig change may change it)."""
        return self.console.rig_setup.rig.sampling.period_s

    @property
    def wall_period_s(self) -> float | None:
        """Wall time per period when paced; None in fast pace."""
        return self.period_s / self.factor if self.factor else None

    def subscribe(self) -> tuple[Client, int]:
        """A new client, and the seq its first live frame starts at."""
        client = Client()
        self.clients.add(client)
        if self._status is not None:
            client.offer(self._status)
        return client, self.cursor

    def unsubscribe(self, client: Client) -> None:
        self.clients.discard(client)

    def hello(self) -> str:
        return json.dumps({
            "type": "hello", "columns": list(RING_COLUMNS[_SENT]),
            "column_info": [c.as_dict() for c in COLUMNS], "period_s": self.period_s,
            "wall_period_s": self.wall_period_s, "backlog_s": BACKLOG_S,
            "decimated": self.wall_period_s is None})

    def every(self, n_rows: int, span_s: float) -> int:
        """Decimation: 1 while paced; in fast pace one row of as many as keeps the stream
        at about FAST_ROWS_PER_S rows per second of wall time."""
        if self.wall_period_s is not None or n_rows == 0:
            return 1
        return max(1, math.ceil(n_rows / max(1.0, FAST_ROWS_PER_S * span_s)))

    def backlog(self, until_seq: int) -> list[Frame]:
        """The last BACKLOG_S of rows before `until_seq`, as backlog frames."""
        ring = self.console.host.ring
        start = max(0, until_seq - round(BACKLOG_S / self.period_s))
        wall_s = ring.newest_wall_time_s() or None
        rows, _, _ = ring.read_since(start)
        rows = rows[rows[:, SEQ_COLUMN] < until_seq]
        if not len(rows):
            return []
        every = self.every(len(rows), BACKLOG_S)
        rows = rows[::every]
        newest = ring.count - 1
        frames = []
        for i in range(0, len(rows), MAX_BATCH_ROWS):
            chunk = rows[i:i + MAX_BATCH_ROWS]
            older = newest - chunk[-1, SEQ_COLUMN]
            if wall_s is None or self.wall_period_s is None:
                chunk_wall = None if wall_s is None or older else wall_s
            else:
                chunk_wall = wall_s - older * self.wall_period_s
            frames.append(samples_frame(chunk, chunk_wall, True, every))
        return frames

    async def _run(self) -> None:
        """A frame every FRAME_S on a fixed grid of deadlines: a late frame carries more
        rows rather than the next one coming later too."""
        loop = asyncio.get_running_loop()
        last = deadline = loop.time()
        while True:
            deadline += FRAME_S
            now = loop.time()
            if deadline < now - 5 * FRAME_S:  # far behind (a stalled machine): re-anchor
                deadline = now
            await asyncio.sleep(max(0.0, deadline - now))
            try:
                now = loop.time()
                await self._tick(now - last)
                last = now
            except Exception:  # the stream must outlive a bad frame
                log.exception("live frame failed")

    async def _tick(self, span_s: float) -> None:
        console = self.console
        version = console.state.version  # before the ring: rows precede the status change
        ring = console.host.ring
        # read before the rows: the newest row is at least this recent, so dating the rows
        # from it can only overstate their age
        wall_s = ring.newest_wall_time_s() or None
        rows, self.cursor, dropped = ring.read_since(self.cursor)
        if len(rows) and self.clients:
            every = self.every(len(rows), span_s)
            kept = rows[::every] if every > 1 else rows
            frame = samples_frame(kept, wall_s, False, every)
            self.frames += 1
            for client in self.clients:
                client.skipped += dropped
                client.offer(frame)
        if version != self._version:
            # built in a worker thread: it reads the store, which must not hold up the loop
            self._status = await asyncio.to_thread(status_frame, console)
            self._version = version  # only once built: a failed one is built again
            for client in self.clients:
                client.offer(self._status)


@router.websocket("/ws/live")
async def live(ws: WebSocket) -> None:
    stream: LiveStream = ws.app.state.live
    await ws.accept()
    client, first_seq = stream.subscribe()
    try:
        await ws.send_text(stream.hello())
        for frame in stream.backlog(first_seq):
            await ws.send_text(frame.text(0))
        while True:
            item = await client.next()
            if isinstance(item, Frame):
                skipped, client.skipped = client.skipped, 0
                await ws.send_text(item.text(skipped))
            else:
                await ws.send_text(item)
    except (WebSocketDisconnect, RuntimeError, ConnectionError):
        return
    finally:
        stream.unsubscribe(client)

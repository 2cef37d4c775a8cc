"""`WS /ws/live`: every sample of the ring, in batches at 25 frames/s, plus status changes.

Each client reads the ring with its own cursor, so a slow client never slows the control
loop or the recorder: it gets larger batches, and one that falls more than `MAX_BATCH_ROWS`
behind is skipped ahead to the newest samples (the frame says how many it skipped).

A new client first gets the last `BACKLOG_S` of samples from the ring (frames marked
``"backlog": true``, at most `MAX_BATCH_ROWS` rows each, sent at once), so a page opened
in the middle of a run shows its recent past straight away; live frames follow without a
gap.
"""

from __future__ import annotations

import asyncio
import json
import math

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from controller.engine import TRACE_COLUMNS
from server.control_process import parse_pace

FRAME_S = 0.04  # 25 frames/s
MAX_BATCH_ROWS = 1000  # 2 s of samples: more than that and the client is skipped ahead
BACKLOG_S = 10.0  # the live view's default window

router = APIRouter()


def _clean(rows: list[list[float]]) -> list[list[float | None]]:
    """JSON has no NaN (friction_coefficient without load): send null."""
    return [[v if math.isfinite(v) else None for v in row] for row in rows]


def status_frame(console) -> dict:
    run = console.store.get_run(console.active_run_id) if console.active_run_id else None
    step_type = None
    if run is not None and console.current_step is not None:
        steps = run["recipe_snapshot"]["steps"]
        step_type = steps[console.current_step]["type"] if console.current_step < len(
            steps) else "safe_stop"
    return {"type": "status", "active_run_id": console.active_run_id,
            "current_step": console.current_step, "step_type": step_type,
            "interlock": console.interlock, "queued": [
                r["id"] for r in console.store.list_runs(status="queued")]}


def samples_frame(rows, skipped: int, newest_wall_s: float | None, backlog: bool) -> dict:
    """One frame of ring rows (seq, run_id, trace columns...), dated by the wall time of its
    newest row (None: not known)."""
    return {"type": "samples", "skipped": skipped, "newest_seq": int(rows[-1, 0]),
            "first_seq": int(rows[0, 0]), "newest_wall_s": newest_wall_s, "backlog": backlog,
            "rows": _clean(rows[:, 1:].tolist())}


@router.websocket("/ws/live")
async def live(ws: WebSocket) -> None:
    console = ws.app.state.console
    await ws.accept()
    ring = console.ring
    version = None
    period_s = console.rig.sampling.period_s
    factor = parse_pace(console.pace)
    wall_period_s = period_s / factor if factor else None
    cursor = max(0, ring.count - round(BACKLOG_S / period_s))
    backlog = True
    await ws.send_text(json.dumps({
        "type": "hello", "columns": ["run_id", *TRACE_COLUMNS], "period_s": period_s,
        "wall_period_s": wall_period_s, "backlog_s": BACKLOG_S}))
    try:
        while True:
            # the version is read before the ring: the rows of a run are in the ring before
            # the supervisor ends the run, so every row precedes the status that ends it
            seen = console.version
            # read before the rows: the newest row is at least this recent, so dating the
            # rows from it can only overstate their age
            wall_s = ring.newest_wall_time_s() or None  # 0: nothing written yet
            rows, cursor, dropped = ring.read_since(cursor)
            limit = len(rows) if backlog else MAX_BATCH_ROWS
            if len(rows) > limit:
                dropped += len(rows) - limit
                rows = rows[-limit:]
            # dating: the newest row was written at wall_s, and row i is (newest_seq -
            # seq_i) periods of wall time older (in paced modes; unknown in fast pace)
            newest_seq = rows[-1, 0] if len(rows) else 0
            for start in range(0, len(rows), MAX_BATCH_ROWS):
                chunk = rows[start:start + MAX_BATCH_ROWS]
                older = newest_seq - chunk[-1, 0]
                if wall_s is None or (older and wall_period_s is None):
                    chunk_wall_s = None
                else:
                    chunk_wall_s = wall_s - older * (wall_period_s or 0.0)
                await ws.send_text(json.dumps(samples_frame(
                    chunk, dropped if start == 0 else 0, chunk_wall_s, backlog)))
            backlog = False
            if seen != version:
                version = seen
                await ws.send_text(json.dumps(status_frame(console)))
            await asyncio.sleep(FRAME_S)
    except (WebSocketDisconnect, RuntimeError):
        return

"""The live stream: one reader and one encoding for every client, slow clients skipped
ahead without holding anyone up, a decimated stream in fast pace (issue 8, item 6)."""

from __future__ import annotations

import asyncio
import json
from types import SimpleNamespace

import numpy as np
import pytest

from tests.localclient import local_client
from tests.waiting import wait_until
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.api.app import create_app
from tribo.server.control.ring import SampleRing
from tribo.server.live.stream import QUEUE_FRAMES, Client, Frame, LiveStream, samples_frame
from tribo.server.storage import Store

WIDTH = len(TRACE_COLUMNS)
RUN = {"name": "run", "steps": [{"type": "disk_speed", "rpm": 30, "duration_s": 30.0}]}


class FakeConsole:
    """What the stream reads of the console: its ring, pace, rig, version and state."""

    def __init__(self, ring: SampleRing, pace) -> None:
        self.host = SimpleNamespace(ring=ring)
        self.pace = pace
        self.rig_setup = SimpleNamespace(rig=load_rig(None))
        self.state = SimpleNamespace(version=0)
        self.latch = SimpleNamespace(status=lambda: {"latched": False})


def write(ring: SampleRing, n: int) -> None:
    for _ in range(n):
        ring.write((-1.0, 0.0, *([0.0] * (WIDTH - 1))))


@pytest.fixture
def ring():
    with SampleRing(capacity=8192) as r:
        yield r


def test_a_frame_is_encoded_once_and_shared_by_every_client(ring, monkeypatch):
    stream = LiveStream(FakeConsole(ring, "realtime"))
    monkeypatch.setattr("tribo.server.live.stream.status_frame",
                        lambda console: '{"type":"status"}')
    clients = [stream.subscribe()[0] for _ in range(30)]
    write(ring, 20)
    asyncio.run(stream._tick(0.04))
    frames = [c.items.popleft() for c in clients]
    statuses = [c.items.popleft() for c in clients]
    assert all(f is frames[0] for f in frames)  # one object: encoded once
    assert isinstance(frames[0], Frame) and frames[0].rows == 20
    assert all(s is statuses[0] for s in statuses)
    message = json.loads(frames[0].text(0))
    assert message["type"] == "samples" and message["every"] == 1
    assert (message["first_seq"], message["newest_seq"], len(message["rows"])) == (0, 19, 20)


def test_a_client_that_does_not_keep_up_loses_its_oldest_frames_counted():
    client = Client()
    frame = samples_frame(np.zeros((10, WIDTH + 2)), None, False)
    for _ in range(QUEUE_FRAMES + 7):  # never blocks
        client.offer(frame)
    assert client.frames == len(client.items) == QUEUE_FRAMES
    assert client.skipped == 7 * 10


def test_a_status_is_never_dropped_and_keeps_its_place_after_the_rows_before_it():
    client = Client()
    frame = samples_frame(np.zeros((10, WIDTH + 2)), None, False)
    client.offer('{"type":"status","n":1}')
    for _ in range(QUEUE_FRAMES):
        client.offer(frame)
    client.offer('{"type":"status","n":2}')
    client.offer('{"type":"status","n":3}')  # replaces n 2: nothing came between them
    for _ in range(5):
        client.offer(frame)  # the five oldest frames go, the statuses stay
    kinds = [x if isinstance(x, str) else "frame" for x in client.items]
    assert kinds == ['{"type":"status","n":1}'] + ["frame"] * (QUEUE_FRAMES - 5) + [
        '{"type":"status","n":3}'] + ["frame"] * 5
    assert client.skipped == 5 * 10


def test_in_fast_pace_the_stream_is_decimated(ring, monkeypatch):
    stream = LiveStream(FakeConsole(ring, "fast"))
    monkeypatch.setattr("tribo.server.live.stream.status_frame",
                        lambda console: '{"type":"status"}')
    client, _ = stream.subscribe()
    write(ring, 4000)  # 40 ms of a fast loop: 100 000 rows/s
    asyncio.run(stream._tick(0.04))
    message = json.loads(client.items.popleft().text(0))
    assert message["every"] == 200  # about 500 rows/s: 20 rows of 4000
    assert len(message["rows"]) == 20
    assert (message["newest_seq"] - message["first_seq"]) == 19 * 200
    paced = LiveStream(FakeConsole(ring, 5.0))
    assert paced.every(4000, 0.04) == 1  # paced: every sample


@pytest.mark.parametrize("pace,decimated", [("fast", True), (5.0, False)])
def test_many_clients_on_a_real_server_all_get_frames(tmp_path, pace, decimated):
    app = create_app(Store(f"sqlite:///{tmp_path / 'tribo.db'}"), load_rig(None), pace)
    with local_client(app) as client:
        sockets = [client.websocket_connect("/ws/live") for _ in range(8)]
        try:
            hellos = [ws.__enter__().receive_json() for ws in sockets]
            assert all(h["decimated"] is decimated for h in hellos)
            assert hellos[0]["column_info"][0]["name"] == "t_s"
            run = client.post("/api/runs", json={"recipe": RUN}).json()
            everies = {i: set() for i in range(len(sockets))}
            seen_run = [False] * len(sockets)

            def every_client_saw_the_run() -> bool:  # one frame read from each client
                for i, ws in enumerate(sockets):
                    if seen_run[i]:
                        continue
                    msg = ws.receive_json()
                    if msg["type"] == "samples" and not msg["backlog"]:
                        everies[i].add(msg["every"])
                        seen_run[i] = any(r[0] == run["id"] for r in msg["rows"])
                return all(seen_run)

            wait_until(every_client_saw_the_run, 60, "a frame of the run on every client",
                       interval_s=0)
            assert client.get("/api/health").json()["control_process_alive"]
        finally:
            for ws in sockets:
                ws.__exit__(None, None, None)
        client.post("/api/estop")
    for values in everies.values():
        assert (max(values) > 1) is decimated


def test_the_stream_task_outlives_a_bad_frame(ring):
    stream = LiveStream(FakeConsole(ring, "realtime"))
    stream.console.records = None  # status_frame will fail on it

    async def run() -> int:
        stream.start()
        write(ring, 5)
        await asyncio.sleep(0.2)
        alive = not stream._task.done()
        await stream.stop()
        return alive

    assert asyncio.run(run())

"""Fixtures of the bridge's tests: `tribo plant` as a process, and a bridge the test plays
by hand (it answers only when the test says so, so no test races the machine)."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from tribo.controller.sim.rig_file import load_rig
from tribo.server.bridge.plant import PlantBridge
from tribo.server.bridge.protocol import CYCLE, Cycle, decode, header
from tribo.server.bridge.rig_io import UdpRigIO

ROOT = Path(__file__).resolve().parents[3]
START_TIMEOUT_S = 120.0  # numba's kernels load from the cache; a cold cache compiles


class PlantProcess:
    """`tribo plant --listen 127.0.0.1:0` in a process of its own."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tribo.server.cli", "plant", "--listen", "127.0.0.1:0", *args],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()  # printed once it listens, kernels loaded
        found = re.search(r"udp://(\S+):(\d+)", line)
        if found is None:
            self.proc.kill()
            raise RuntimeError(f"tribo plant did not start: {line!r} "
                               f"{self.proc.stderr.read()!r}")
        self.url = found.group(0)
        self.host, self.port = found.group(1), int(found.group(2))

    def stop(self) -> str:
        """SIGTERM, and what it printed after its first line."""
        if self.proc.poll() is None:
            self.proc.terminate()
        out, _ = self.proc.communicate(timeout=30)
        return out


@pytest.fixture
def plant() -> Iterator[PlantProcess]:
    """A running `tribo plant` (reference rig, seed 7)."""
    p = PlantProcess("--seed", "7")
    yield p
    p.stop()


class HandBridge:
    """A bridge socket the test drives: the simulated rig answers a request only when the
    test calls `answer` (a reply withheld is a miss; one sent after it, a late reply)."""

    def __init__(self) -> None:
        self.rig = load_rig(None)
        self.bridge = PlantBridge(self.rig, 0)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(30.0)  # a request the test waits for is always sent first
        self.port = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None

    def connect(self, **options) -> UdpRigIO:
        """A UdpRigIO on this bridge, the handshake answered by a thread."""
        replied = threading.Event()

        def answer_hello() -> None:
            data, self.peer = self.sock.recvfrom(2048)
            self.sock.sendto(self.bridge.handle(data), self.peer)
            replied.set()

        thread = threading.Thread(target=answer_hello)
        thread.start()
        io = UdpRigIO("127.0.0.1", self.port, options.pop("rig", self.rig), **options)
        thread.join()
        assert replied.is_set()
        return io

    def request(self) -> bytes:
        """The next cycle request (a repeated hello, if any, is dropped)."""
        while True:
            data, _ = self.sock.recvfrom(2048)
            if header(data)[1] == CYCLE:
                return data

    def cycle(self) -> Cycle:
        msg = decode(self.request())
        assert isinstance(msg, Cycle)
        return msg

    def answer(self, request: bytes) -> bytes:
        """Step the rig for `request` and send its reply."""
        reply = self.bridge.handle(request)
        self.send(reply)
        return reply

    def send(self, datagram: bytes) -> None:
        self.sock.sendto(datagram, self.peer)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def hand_bridge() -> Iterator[HandBridge]:
    b = HandBridge()
    yield b
    b.close()


class AutoBridge:
    """A bridge that answers every request at once, in a thread (the simulated rig of the
    reference rig, seed 0), unless the test sets `drop`: then it reads and drops them (a
    link that is down)."""

    def __init__(self) -> None:
        self.rig = load_rig(None)
        self.bridge = PlantBridge(self.rig, 0)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)  # how often the thread looks at `_stop`
        self.port = self.sock.getsockname()[1]
        self.drop = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, peer = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            if self.drop:
                continue
            reply = self.bridge.handle(data)
            if reply is not None:
                self.sock.sendto(reply, peer)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


@pytest.fixture
def auto_bridge() -> Iterator[AutoBridge]:
    b = AutoBridge()
    yield b
    b.close()

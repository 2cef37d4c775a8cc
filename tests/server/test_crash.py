"""A server killed with SIGKILL during a real-time run: the control process notices the
lost heartbeat and leaves by itself; a restarted server finds the run `interrupted` with
its trace kept up to about the last second."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 60, "duration_s": 600}]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(db: str, port: int) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("tribo")
    return subprocess.Popen([str(exe), "serve", "--db", db, "--port", str(port),
                             "--pace", "realtime"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _wait_up(base: str, proc: subprocess.Popen, timeout_s: float = 60.0) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, "server exited"
        try:
            return httpx.get(f"{base}/api/health", timeout=1).json()
        except httpx.HTTPError:
            time.sleep(0.1)
    raise AssertionError("server did not come up")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie child of the killed server counts as gone
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_sigkill_of_the_server_leaves_no_orphan_and_keeps_the_data(tmp_path):
    db = f"sqlite:///{tmp_path / 'tribo.db'}"
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    server = _serve(db, port)
    try:
        health = _wait_up(base, server)
        control_pid = health["control_process_pid"]
        run = httpx.post(f"{base}/api/runs", json={"recipe": LONG}, timeout=5).json()
        time.sleep(4.0)  # real time: about 4 s of samples
        state = httpx.get(f"{base}/api/runs/{run['id']}", timeout=5).json()
        assert state["status"] == "running"
        os.kill(server.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        server.wait()
        while _alive(control_pid) and time.monotonic() - killed_at < 5:
            time.sleep(0.05)
        gone_after = time.monotonic() - killed_at
        print(f"\ncontrol process gone {gone_after:.2f} s after the SIGKILL")
        assert not _alive(control_pid)
        assert gone_after < 3.0
    finally:
        if server.poll() is None:
            server.kill()
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    again = _serve(db, port)
    try:
        _wait_up(base, again)
        after = httpx.get(f"{base}/api/runs/{run['id']}", timeout=5).json()
        assert after["status"] == "interrupted"
        rows = httpx.get(f"{base}/api/runs/{run['id']}/trace.csv", timeout=30).text.splitlines()
        recorded_s = (len(rows) - 1) * 0.002
        print(f"trace kept: {len(rows) - 1} rows = {recorded_s:.2f} s of about 4 s")
        assert 2.5 <= recorded_s <= 4.6  # up to about the last second before the kill
        t = [float(r.split(",")[0]) for r in rows[1:]]
        assert all(abs(b - a - 0.002) < 1e-9 for a, b in zip(t, t[1:], strict=False))
    finally:
        again.terminate()
        again.wait(timeout=20)

"""A server killed with SIGKILL during a real-time run: the control process notices the
lost heartbeat and leaves by itself; a restarted server finds the run `interrupted` with
its trace kept up to about the last second."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from tests.liveserver import LiveServer
from tests.waiting import wait_until

LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 60, "duration_s": 600}]}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie child of the killed server counts as gone
    try:  # the state follows the command name in parentheses, which may hold spaces
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_sigkill_of_the_server_leaves_no_orphan_and_keeps_the_data(tmp_path):
    server = LiveServer(tmp_path, pace="realtime")
    try:
        control_pid = server.api("GET", "/api/health").json()["control_process_pid"]
        run = server.api("POST", "/api/runs", json={"recipe": LONG}).json()

        def stored_rows() -> int:
            return len(server.api("GET", f"/api/runs/{run['id']}/trace.csv").text
                       .splitlines()) - 1

        # three 1 s blocks of the run are in the database
        stored = wait_until(lambda: (n := stored_rows()) >= 1500 and n, 60,
                            "the run's trace stored")
        assert server.api("GET", f"/api/runs/{run['id']}").json()["status"] == "running"
        sample_t = server.api("GET", "/api/rig").json()["sample"]["t_s"]
        os.kill(server.proc.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        server.proc.wait()
        # it notices by itself: nobody else could stop it
        wait_until(lambda: not _alive(control_pid), 30, "the control process gone")
        gone_after = time.monotonic() - killed_at
        print(f"\ncontrol process gone {gone_after:.2f} s after the SIGKILL")
    finally:
        server.stop()
    again = LiveServer(tmp_path, pace="realtime")  # the same database
    try:
        after = again.api("GET", f"/api/runs/{run['id']}").json()
        assert after["status"] == "interrupted"
        rows = again.api("GET", f"/api/runs/{run['id']}/trace.csv").text.splitlines()
        recorded_s = (len(rows) - 1) * 0.002
        print(f"trace kept: {len(rows) - 1} rows = {recorded_s:.2f} s, {sample_t:.2f} s "
              "had run just before the kill")
        # every block stored before the kill is kept; what was still pending (under 1 s)
        # may be lost
        assert len(rows) - 1 >= stored
        t = [float(r.split(",")[0]) for r in rows[1:]]
        assert t[0] == 0.0  # from the run's start, each sample once, none missing
        assert all(abs(b - a - 0.002) < 1e-9 for a, b in zip(t, t[1:], strict=False))
    finally:
        again.stop()

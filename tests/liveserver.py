"""Test helper: `tribo serve` as a user starts it, on a free loopback port."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import httpx

from tests.waiting import wait_until

UP_TIMEOUT_S = 360.0
"""How long a server may take to answer: longer than the console's own wait for its first
control process (FIRST_START_TIMEOUT_S: a fresh install compiles its kernels then)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def db_url(tmp: Path) -> str:
    """The database a LiveServer started in `tmp` uses (`tribo user add --db` before it)."""
    return f"sqlite:///{tmp / 'tribo.db'}"


def _niced(nice: int):
    """The child's start-up hook giving it `nice` (None: nothing to change)."""
    if nice == 0 or (nice < 0 and os.geteuid() != 0):
        return None
    return lambda: os.nice(nice)


class _PortTaken(Exception):
    """The server could not bind its port: another program took it first."""


def _parent_of(pid: int) -> int | None:
    """The parent process of `pid` (Linux's /proc), None if it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    return next((int(line.split()[1]) for line in status.splitlines()
                 if line.startswith("PPid:")), None)


def started_by(pid: int, ancestor: int, generations: int = 2) -> bool:
    """Whether `ancestor` started `pid`, directly or through a process it started (the
    control process is forked by the server's forkserver: the server's grandchild)."""
    for _ in range(generations):
        parent = _parent_of(pid)
        if parent is None or parent <= 1:
            return False
        if parent == ancestor:
            return True
        pid = parent
    return False


class LiveServer:
    """`tribo serve` on a free loopback port with its own database."""

    PORT_TRIES = 5
    """A free port can be taken by another program before the server binds it (a second test
    run on the machine): the server is started again on another port that often."""

    def __init__(self, tmp: Path, pace: str = "5", args: tuple[str, ...] = (),
                 nice: int = 0) -> None:
        """`args`: more options of `tribo serve` (e.g. `--forwarded-allow-ips`); `nice`: the
        server's niceness (its control process inherits it); a raise of its priority (a
        negative one) only where this process may (root), else left at its own."""
        exe = Path(sys.executable).with_name("tribo")
        self.log_path = tmp / "server.log"
        for attempt in range(self.PORT_TRIES):
            self.port = free_port()
            self.url = f"http://127.0.0.1:{self.port}"
            self.log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
            self.proc = subprocess.Popen(
                [str(exe), "serve", "--db", db_url(tmp), "--port", str(self.port),
                 "--pace", pace, *args], stdout=self.log, stderr=subprocess.STDOUT,
                preexec_fn=_niced(nice))
            try:
                wait_until(self._up, UP_TIMEOUT_S, "the server up (it answers /api/health)",
                           interval_s=0.1)
                return
            except _PortTaken:
                self.log.close()
                if attempt == self.PORT_TRIES - 1:
                    raise RuntimeError(f"no free port in {self.PORT_TRIES} tries: "
                                       f"{self.log_path.read_text()}") from None
            except AssertionError:
                self.stop()  # not left running behind the failure
                raise

    def _up(self) -> bool:
        """Ours answers: /api/health names a control process this server started (another
        program on the port answers too, until this server fails to bind it)."""
        if self.proc.poll() is not None:
            text = self.log_path.read_text()
            if "address already in use" in text:
                raise _PortTaken
            raise RuntimeError(f"server exited: {text}")
        try:
            health = httpx.get(f"{self.url}/api/health", timeout=1).json()
        except (httpx.HTTPError, ValueError):
            return False
        pid = health.get("control_process_pid") if isinstance(health, dict) else None
        return pid is not None and started_by(pid, self.proc.pid)

    def api(self, method: str, path: str, **kw) -> httpx.Response:
        return httpx.request(method, self.url + path, timeout=30, **kw)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()

"""What authentication costs per request (issue 11's target: under 1 ms at p99), for a
session cookie and an API token, on the console's database (SQLite by default).

The console runs in this process under uvicorn on a loopback port; one keep-alive client
asks `GET /api/trace/columns` (a small read-only route) in interleaved rounds:

- `none`: the route's role check overridden to let everyone through (FastAPI's
  dependency_overrides), so the request does everything but authenticate;
- `cookie`: a viewer's session cookie, looked up in the database;
- `token`: a viewer's API token, likewise.

It prints p50/p99 of each and what authentication adds (p99 with it minus p99 without),
all measured in the same run so that the machine's load cancels out of the difference.

    .venv/bin/python benchmarks/bench_auth.py [--requests 2000] [--rounds 5] [--db URL]
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import threading
import time

import httpx
import numpy as np
import uvicorn

from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.auth.config import SESSION_COOKIE, AuthConfig
from tribo.server.auth.guard import VIEWER
from tribo.server.auth.passwords import hash_password
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts

PATH = "/api/trace/columns"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def timed(client: httpx.Client, headers: dict[str, str], n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = client.get(PATH, headers=headers)
        out.append(time.perf_counter() - t0)
        assert r.status_code == 200, r.text
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=2000, help="per kind and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--db", help="SQLAlchemy URL (default: a SQLite file in a temp folder)")
    args = ap.parse_args()
    url = args.db or f"sqlite:///{tempfile.mkdtemp()}/bench.db"
    store = Store(url)
    store.upgrade()
    accounts = Accounts(store.engine)
    user = accounts.add_user("bench-viewer", "viewer", hash_password("bench-password"))
    cookie = {"cookie": f"{SESSION_COOKIE}={accounts.open_session(user['id'], 3600)}"}
    token = {"authorization": f"Bearer {accounts.create_token('bench-viewer')[1]}"}
    app = create_app(store, load_rig(None), "fast", auth=AuthConfig(local_mode=False))
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    times: dict[str, list[float]] = {"none": [], "cookie": [], "token": []}
    with httpx.Client(base_url=f"http://127.0.0.1:{port}") as client:
        timed(client, token, 200)  # warm up: connections, caches, the thread pool
        for _ in range(args.rounds):
            app.dependency_overrides[VIEWER.dependency] = lambda: None
            times["none"] += timed(client, {}, args.requests)
            app.dependency_overrides.clear()
            times["cookie"] += timed(client, cookie, args.requests)
            times["token"] += timed(client, token, args.requests)
    server.should_exit = True
    thread.join(timeout=30)
    store.close()
    print(f"database {url.split(':')[0]}, {args.rounds} rounds x {args.requests} requests "
          f"of GET {PATH} per kind")
    p99 = {}
    for kind, values in times.items():
        ms = np.array(values) * 1e3
        p99[kind] = float(np.percentile(ms, 99))
        print(f"  {kind:6s}: p50 {np.percentile(ms, 50):.3f} ms, p99 {p99[kind]:.3f} ms")
    for kind in ("cookie", "token"):
        added = p99[kind] - p99["none"]
        print(f"  authentication by {kind} adds {added:.3f} ms at p99 (target < 1 ms): "
              + ("met" if added < 1.0 else "MISSED"))


if __name__ == "__main__":
    main()

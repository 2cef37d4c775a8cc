"""The emergency stop under load (issue 18), shared by tests/server/api/test_estop_under_load.py
and benchmarks/bench_estop.py: a real `tribo serve` on loopback with a stored one-hour run,
the hostile tester's load from processes of their own, and timed presses of the E-STOP.

The load, each part bounded in count (threads) and in time (it stops when the presses end):
- LOGIN_SENDERS threads post a 1.8 MB body of 600 000 empty objects (the worst JSON for a
  parser per byte) to the public `POST /api/auth/login`, one after another;
- DOWNLOADERS threads download the one-hour run's `bundle.zip` again and again (a viewer's
  token): the first ones wait for its build, the others are served from the cache;
- STORM_THREADS threads ask the API (reads, and a queueing that the latch refuses) as fast
  as the console answers (an operator's token).
Each kind runs in a process of its own, so the presser's own timing is never held up by
the load generators' interpreter lock. The presses use a viewer's token: anyone signed in
can stop.

A press is timed from before its request to its answer on a kept-alive connection
(`time.monotonic`, CLOCK_MONOTONIC); the console numbers each stop (`sequence`) and the
control loop reports when it took it (`GET /api/estop` -> receipts, the same clock).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from tests.waiting import wait_until

# the load's processes import this module: its heavy imports are in the functions that need
# them (prepare, serve), so that a load process starts in a fraction of a second

LOGIN_SENDERS = 3
DOWNLOADERS = 6
STORM_THREADS = 20
PRESSES = 200
PRESS_INTERVAL_S = 0.05
"""The pause between two presses: 200 presses span about 10 s plus their answers."""
WORST_LOGIN_BODY = b"[" + b",".join([b"{}"] * 600_000) + b"]"
"""1.8 MB of empty objects: the body that cost 1.4 s of the event loop's CPU."""
LOAD_SETTLE_S = 2.0
"""How long the load runs before the first press (every generator connected)."""
MAX_LOADED_S = 120.0
"""The loaded presses end by then, downloads finished or not."""
INDEX = {"logins": 0, "login_errors": 1, "bundles": 2, "bundle_bytes": 3, "storm": 4,
         "storm_errors": 5, "bundle_errors": 6, "refused_429": 7, "bundles_asked": 8}


def prepare(tmp: Path) -> tuple[int, dict[str, str]]:
    """A database in `tmp` with a one-hour run (ended) and a viewer's and an operator's
    token: (the run's id, {"viewer": token, "operator": token})."""
    from benchmarks.bench_report import make_run
    from tests.liveserver import db_url
    from tribo.server.auth.passwords import hash_password
    from tribo.server.storage import Store
    from tribo.server.storage.accounts import Accounts

    store = Store(db_url(tmp))
    store.upgrade()
    run_id = make_run(store)
    accounts = Accounts(store.engine)
    tokens = {}
    for name, role in (("vera", "viewer"), ("otto", "operator")):
        accounts.add_user(name, role, hash_password(f"{name}-password-long-enough"))
        tokens[role] = accounts.create_token(name, "load")[1]
    store.close()
    return run_id, tokens


def _bearer(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


def _logins(base: str, stop, counts) -> None:
    def send() -> None:
        while not stop.is_set():
            try:
                with httpx.Client(base_url=base, timeout=30) as http:
                    r = http.post("/api/auth/login", content=WORST_LOGIN_BODY,
                                  headers={"content-type": "application/json"})
                ok = r.status_code in (401, 413, 422)
            except httpx.HTTPError:  # refused before the body was all sent: a closed socket
                ok = True
            with counts.get_lock():
                counts[INDEX["logins" if ok else "login_errors"]] += 1

    _threads(LOGIN_SENDERS, send)


def _bundles(base: str, token: str, run_id: int, stop, counts) -> None:
    def download() -> None:
        with httpx.Client(base_url=base, timeout=300, headers=_bearer(token)) as http:
            while not stop.is_set():
                size = 0
                with counts.get_lock():
                    counts[INDEX["bundles_asked"]] += 1
                try:
                    with http.stream("GET", f"/api/runs/{run_id}/bundle.zip") as r:
                        for chunk in r.iter_bytes(1 << 20):
                            size += len(chunk)
                            if stop.is_set():
                                break
                        status = r.status_code
                except httpx.HTTPError:
                    status = 0
                with counts.get_lock():
                    if status == 200 and not stop.is_set():
                        counts[INDEX["bundles"]] += 1
                        counts[INDEX["bundle_bytes"]] += size
                    elif status == 429:
                        counts[INDEX["refused_429"]] += 1
                    elif not stop.is_set():
                        counts[INDEX["bundle_errors"]] += 1
                if status == 429:
                    stop.wait(1.0)

    _threads(DOWNLOADERS, download)


STORM = [("GET", "/api/state"), ("GET", "/api/runs?limit=50"), ("GET", "/api/estop"),
         ("GET", "/api/health"), ("GET", "/api/recipes"), ("GET", "/api/events"),
         ("GET", "/api/rig"), ("GET", "/api/interlocks"), ("POST", "/api/runs")]
QUEUED = {"recipe": {"name": "storm", "steps": [{"type": "touchdown", "force_n": 50},
                                                {"type": "lift_off"}]}}


def _storm(base: str, token: str, run_id: int, stop, counts) -> None:
    def ask(k: int) -> None:
        with httpx.Client(base_url=base, timeout=30, headers=_bearer(token)) as http:
            i = k
            while not stop.is_set():
                method, path = STORM[i % len(STORM)]
                i += 1
                try:
                    r = (http.post(path, json=QUEUED) if method == "POST"
                         else http.get(path))
                    ok = r.status_code < 500
                except httpx.HTTPError:
                    ok = False
                with counts.get_lock():
                    counts[INDEX["storm" if ok else "storm_errors"]] += 1

    _threads(STORM_THREADS, ask, indexed=True)


LOAD_NICE = 10
"""The load generators' niceness: they stand for clients on other machines, whose work
would not share this machine's CPUs with the console (the kernel gives a nice-10 process
about a tenth of a nice-0 one's share when both want a CPU)."""


def _threads(n: int, target, indexed: bool = False) -> None:
    os.nice(LOAD_NICE)
    pool = [threading.Thread(target=target, args=(k,) if indexed else (), daemon=True)
            for k in range(n)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()


@dataclass
class Load:
    """The load's processes, started on `base`; `stop()` ends them and returns the counts."""

    base: str
    run_id: int
    tokens: dict[str, str]
    procs: list = field(default_factory=list)

    def __post_init__(self) -> None:
        ctx = mp.get_context("spawn")
        self._stop = ctx.Event()
        self.counts = ctx.Array("q", len(INDEX))
        for target, args in ((_logins, (self.base,)),
                             (_bundles, (self.base, self.tokens["viewer"], self.run_id)),
                             (_storm, (self.base, self.tokens["operator"], self.run_id))):
            p = ctx.Process(target=target, args=(*args, self._stop, self.counts), daemon=True)
            p.start()
            self.procs.append(p)

    def count(self, name: str) -> int:
        return self.counts[INDEX[name]]

    def wait_running(self, timeout_s: float = 180.0) -> bool:
        """True once every kind of load has reached the console (a login refused, a storm
        request answered, every download asked), then LOAD_SETTLE_S more."""
        try:
            wait_until(lambda: (self.count("logins") >= LOGIN_SENDERS
                                and self.count("storm") >= STORM_THREADS
                                and self.count("bundles_asked") >= DOWNLOADERS),
                       timeout_s, "every kind of load at the console")
        except AssertionError:  # the callers say what the load did meanwhile
            return False
        time.sleep(LOAD_SETTLE_S)
        return True

    def stop(self) -> dict[str, int]:
        self._stop.set()
        for p in self.procs:
            p.join(timeout=60)
            if p.is_alive():
                p.terminate()
        return {name: self.counts[i] for name, i in INDEX.items()}


@dataclass
class Presses:
    latency_ms: list[float]
    answered_s: dict[int, float]  # by the stop's sequence
    receipts: dict[int, dict]
    asked_s: dict[int, float] = field(default_factory=dict)  # by the stop's sequence

    def split_ms(self) -> tuple[list[float], list[float]]:
        """Each press's time to the console's send (arrival, role check) and from the send
        to the answer (bookkeeping, the answer's way back), ms."""
        before, after = [], []
        for seq, answered in self.answered_s.items():
            sent = (self.receipts.get(seq) or {}).get("sent_s")
            if sent is not None:
                before.append((sent - self.asked_s[seq]) * 1e3)
                after.append((answered - sent) * 1e3)
        return sorted(before), sorted(after)

    def p99_ms(self) -> float:
        ordered = sorted(self.latency_ms)
        return ordered[math.ceil(0.99 * len(ordered)) - 1]

    def to_loop_ms(self) -> list[float]:
        """For each press, the loop's receipt minus the press's answer, ms (inf: never
        received); negative: the loop had it before the answer arrived."""
        out = []
        for seq, answered in self.answered_s.items():
            got = (self.receipts.get(seq) or {}).get("received_s")
            out.append(math.inf if got is None else (got - answered) * 1e3)
        return out

    def summary(self) -> str:
        lat = sorted(self.latency_ms)
        loop = sorted(self.to_loop_ms())
        before, after = self.split_ms()

        def p(v: list[float], q: float) -> float:
            return v[math.ceil(q * len(v)) - 1] if v else math.nan

        return (f"{len(lat)} presses: p50 {lat[len(lat) // 2]:.1f} ms, p99 {self.p99_ms():.1f}"
                f" ms, max {lat[-1]:.1f} ms (to the send p50/p99 {p(before, .5):.1f}/"
                f"{p(before, .99):.1f} ms, from the send to the answer {p(after, .5):.1f}/"
                f"{p(after, .99):.1f} ms); the loop took each stop at most {loop[-1]:.2f} "
                f"ms after its answer (median {loop[len(loop) // 2]:.2f} ms, "
                f"{sum(v > 10 for v in loop)} later than 10 ms)")


def press(base: str, token: str, n: int = PRESSES, interval_s: float = PRESS_INTERVAL_S,
          until=None, max_s: float = MAX_LOADED_S) -> Presses:
    """Press the E-STOP `n` times (and on while `until()` is false, up to `max_s`), each
    timed; then read the loop's receipts."""
    latency, answered, receipts, asked = [], {}, {}, {}
    end = time.monotonic() + max_s

    def read_receipts(http: httpx.Client) -> None:  # the console keeps the last 256
        receipts.update((r["sequence"], r) for r in http.get("/api/estop").json()["receipts"])

    with httpx.Client(base_url=base, timeout=30, headers=_bearer(token)) as http:
        http.get("/api/health")  # connected before the first timed press
        while len(latency) < n or (until is not None and not until()
                                   and time.monotonic() < end):
            t0 = time.monotonic()
            r = http.post("/api/estop")
            t1 = time.monotonic()
            r.raise_for_status()
            body = r.json()
            latency.append((t1 - t0) * 1e3)
            answered[body["sequence"]] = t1
            asked[body["sequence"]] = t0
            time.sleep(interval_s)
            if len(latency) % 100 == 0:
                read_receipts(http)
        time.sleep(0.1)  # the last receipt's message on its way (the loop sends at once)
        read_receipts(http)
    return Presses(latency, answered, receipts, asked)


CONSOLE_NICE = -10
"""The console's priority over the machine's other work, as a deployment gives it (README,
Safety): the promise is about the console's own load (the clients' requests, reports,
bundles), not about other programs taking its CPUs. Applied where the tests may (root)."""


def serve(tmp: Path):
    """`tribo serve` at real time on the database `prepare` made in `tmp` (a LiveServer),
    at CONSOLE_NICE."""
    from tests.liveserver import LiveServer

    return LiveServer(tmp, pace="realtime", nice=CONSOLE_NICE)

"""Reports and bundles built in worker processes, at most `workers` at once, cached per run.

A one-hour run's bundle is minutes of CPU (1.8 million rows of CSV, zipped, and the PDF's
plots); built in the server's own process it would share the interpreter with the event
loop, and six of them delayed an emergency stop by a second. Here each build runs in a
worker process (its own interpreter: no lock shared with the server; niced, so the
console's own processes have the CPU first) that opens the store from its URL and writes
the file into the cache directory; the route then sends the file (`FileResponse`).

- The same file asked for again while it is being built waits for that build; once built,
  it is served from the cache until the run's record changes (the key holds a digest of
  the record) or it is evicted (at most CACHE_FILES files, oldest first).
- At most `workers` builds run at once and `queue` more wait; beyond that the request gets
  `Busy` (HTTP 429 with Retry-After), not an unbounded line.
- A store the workers cannot open (an in-memory SQLite database) is built in threads of
  this process instead, bounded the same way.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import logging
import os
import shutil
import tempfile
from collections import OrderedDict
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from concurrent.futures.thread import BrokenThreadPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tribo.server.console.cpus import leave_control_cpu
from tribo.server.storage import Store

log = logging.getLogger("tribo.reports")
BrokenExecutor = (BrokenProcessPool, BrokenThreadPool)

KINDS = ("report.html", "report.pdf", "bundle.zip")
REPORT_WORKERS = 2
"""Builds at once (`tribo serve --report-workers`): one per core of a small lab PC, beside
the control process's own core; a third build would only share those cores."""
REPORT_QUEUE = 8
"""Builds that may wait for a worker; more get 429: a queue that long is minutes of work
already (an hour's bundle takes tens of seconds)."""
RETRY_AFTER_S = 30
"""What a refused request is told to wait: about one one-hour bundle's build."""
CACHE_FILES = 16
"""Files kept in the cache (an hour's bundle is about 60 MB): the reports of the last few
runs, which is what a lab downloads again."""
WORKER_NICE = 10
"""The workers' niceness: the console's own processes get the CPU first (the kernel gives
a nice-10 process about a tenth of the share of a nice-0 one when both want it)."""


class Busy(Exception):
    """Every worker is busy and the queue is full (HTTP 429)."""

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


_stores: dict[tuple[str, str], Store] = {}  # the worker's own, opened once


def _worker_init() -> None:
    """Run in each worker process as it starts: nice, off the control loop's CPU."""
    try:
        os.nice(WORKER_NICE)
    except OSError:
        pass
    leave_control_cpu()


def _build_in(store: Store, run_id: int, kind: str, path: str) -> int:
    """Write `kind` of run `run_id` to `path` (atomically: a partial file never has its
    name); its size in bytes."""
    # lazy: the builders (matplotlib, reportlab) load in the workers, not in the server
    from tribo.server.report.bundle import write_bundle
    from tribo.server.report.content import build_content, from_store
    from tribo.server.report.html import render_html
    from tribo.server.report.pdf import render_pdf

    part = f"{path}.{os.getpid()}.part"
    try:
        with open(part, "wb") as f:
            if kind == "bundle.zip":
                write_bundle(store, run_id, f)
            elif kind == "report.html":
                f.write(render_html(build_content(from_store(store, run_id))).encode())
            else:
                f.write(render_pdf(build_content(from_store(store, run_id))))
        os.replace(part, path)
    finally:
        if os.path.exists(part):
            os.unlink(part)
    return os.path.getsize(path)


def _build(url: str, rig_name: str, run_id: int, kind: str, path: str) -> int:
    """In a worker process: the store opened from its URL (once per worker)."""
    store = _stores.get((url, rig_name))
    if store is None:
        store = _stores[(url, rig_name)] = Store(url, rig_name=rig_name)
    return _build_in(store, run_id, kind, path)


def _openable_elsewhere(store: Store) -> bool:
    url = store.engine.url
    return not (url.get_backend_name() == "sqlite" and url.database in (None, "", ":memory:"))


class ReportPool:
    """The builds of one console's store (see the module docstring). Async methods run on
    the server's event loop, which alone touches the pool's state."""

    def __init__(self, store: Store, workers: int = REPORT_WORKERS,
                 queue: int = REPORT_QUEUE, cache_files: int = CACHE_FILES) -> None:
        if workers < 1 or queue < 0 or cache_files < 1:
            raise ValueError("workers and cache_files must be at least 1, queue at least 0")
        self.store = store
        self.workers = workers
        self.queue = queue
        self.cache_files = cache_files
        self.in_process = not _openable_elsewhere(store)
        self._executor: Executor | None = None
        self._dir: Path | None = None
        self._jobs: dict[tuple, asyncio.Future] = {}
        self._cache: OrderedDict[tuple, Path] = OrderedDict()
        self.built = 0  # builds finished (tests: a cached file is not built again)

    def _start(self) -> Executor:
        if self._executor is None:
            self._dir = Path(tempfile.mkdtemp(prefix="tribo-reports-"))
            if self.in_process:
                self._executor = ThreadPoolExecutor(self.workers,
                                                    thread_name_prefix="tribo-report")
            else:
                self._executor = ProcessPoolExecutor(self.workers, get_context("spawn"),
                                                     initializer=_worker_init)
        return self._executor

    @staticmethod
    def key(run: dict[str, Any], kind: str) -> tuple:
        """The cache key of `kind` of `run` (a stored run's record): a changed record is
        a new key."""
        record = json.dumps(run, sort_keys=True, default=str).encode()
        return (run["id"], kind, hashlib.sha256(record).hexdigest()[:16])

    async def file(self, run: dict[str, Any], kind: str) -> Path:
        """`kind` (KINDS) of `run` (its record, ended), built or from the cache; Busy when
        the workers and the queue are full."""
        if kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}")
        key = self.key(run, kind)
        path = self._cache.get(key)
        if path is not None and path.exists():
            self._cache.move_to_end(key)
            return path
        job = self._jobs.get(key)
        if job is None:
            if len(self._jobs) >= self.workers + self.queue:
                raise Busy(f"{len(self._jobs)} reports or bundles are being built or wait "
                           f"(at most {self.workers} at once and {self.queue} waiting): "
                           f"try again in {RETRY_AFTER_S} s", RETRY_AFTER_S)
            executor = self._start()
            target = str(self._path(key))
            if self.in_process:
                future = executor.submit(_build_in, self.store, run["id"], kind, target)
            else:
                url = self.store.engine.url.render_as_string(hide_password=False)
                future = executor.submit(_build, url, self.store.rig_name, run["id"], kind,
                                         target)
            job = asyncio.wrap_future(future)
            self._jobs[key] = job
            job.add_done_callback(lambda f, k=key, p=Path(target): self._done(k, p, f))
        await asyncio.shield(job)  # a client that leaves does not cancel the others' build
        return self._path(key)

    def _path(self, key: tuple) -> Path:
        run_id, kind, digest = key
        return self._dir / f"run-{run_id}-{digest}-{kind}"

    def _done(self, key: tuple, path: Path, job: asyncio.Future) -> None:
        self._jobs.pop(key, None)
        if job.cancelled() or job.exception() is not None:
            if isinstance(job.exception(), BrokenExecutor) and self._executor is not None:
                self._executor.shutdown(wait=False, cancel_futures=True)  # a worker died:
                self._executor = None  # the next request starts new ones
            return
        self.built += 1
        self._cache[key] = path
        while len(self._cache) > self.cache_files:
            _, old = self._cache.popitem(last=False)
            old.unlink(missing_ok=True)  # a download still reading it keeps its open file

    def busy(self) -> int:
        """Builds running or waiting now."""
        return len(self._jobs)

    def close(self) -> None:
        """Stop the workers (a build in progress is abandoned) and remove the cache."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

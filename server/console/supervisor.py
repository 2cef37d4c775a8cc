"""The console: the facade the app and the routes hold, and the supervisor thread.

Who decides what (controller.lifecycle): the console decides what happens before a run
reaches the control process (queued, cancelled, cleared) and which queued run is offered
next; the control process decides whether it starts it, how it ends, and whether the
emergency-stop latch holds. The console records what the control process reports, in the
order it reports it, and never marks a run that the control process may already be
running: a run it has offered (`starting_run_id`) is left to the control process's answer.

Its parts, each owning its own state (the shared view, `ConsoleState`, under one lock):

- `host` (`ControlHost`): the control process and the ring: spawn, restart, requests;
- `queue` (`RunQueue`): queue, cancel, clear, and the offer of the next run;
- `latch` (`EstopLatch`): the emergency stop, the reset, the trips, the stops' receipts;
- `runs` (`RunRecords`): what a run's life records, its abort, the recorder;
- `rig_setup` (`RigSetup`): the rig and the rig-model version that tunes its runs;
- `sim` (`Simulation`): the simulated rig's faults and recovery;
- `records` (`Records`), `recipes` (`Recipes`): what the API reads of the store, and the
  saved recipes.

One thread (`_loop`) takes the control process's messages as they come (a reply is acted
on within milliseconds, `Dispatcher`), records the ring, offers the next queued run
whenever the rig is idle and the latch released, and replaces a control process that
exited unasked (the run it had ended, the queue cleared, the new one latched if the
console was). The API's threads call the parts' commands.
"""

from __future__ import annotations

import logging
import threading
import time

from tribo.controller.sim.rig_file import RigConfig
from tribo.server.console.dispatch import Dispatcher
from tribo.server.console.host import ControlHost
from tribo.server.console.latch import EstopLatch
from tribo.server.console.queue import RunQueue
from tribo.server.console.recipes import Recipes
from tribo.server.console.records import Records
from tribo.server.console.rig_setup import RigSetup
from tribo.server.console.runs import RunRecords
from tribo.server.console.simulation import Simulation
from tribo.server.console.state import ConsoleState
from tribo.server.storage import Store

log = logging.getLogger("tribo.console")

TICK_S = 0.02  # the supervisor looks at least this often
MIN_TICK_S = 0.002  # and at most this often (a busy fast run sends many messages)
CHECKPOINT_S = 5.0  # how often the supervisor checkpoints the database's log


class Console:
    """The console on `store` and `rig` at `pace`, its rig I/O `io` ("sim" or a bridge's
    udp:// URL): its parts, started and stopped together."""

    def __init__(self, store: Store, rig: RigConfig, pace: str | float = "realtime",
                 io: str = "sim") -> None:
        self.store = store
        self.pace = pace
        self.state = ConsoleState()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.host = ControlHost(self.state, store, pace, io, rig=lambda: self.rig_setup.rig,
                                stopping=self._stop)
        self.rig_setup = RigSetup(self.state, self.host, store, rig)
        self.runs = RunRecords(self.state, self.host, store)
        self.queue = RunQueue(self.state, self.host, self.rig_setup, self.runs, store)
        self.latch = EstopLatch(self.state, self.host, self.queue, store)
        self.sim = Simulation(self.state, self.host, self.latch, store)
        self.records = Records(store)
        self.recipes = Recipes(store)
        self.dispatch = Dispatcher(self.state, self.host, self.rig_setup, self.runs,
                                   self.queue, self.latch, store)

    def start(self) -> None:
        """Runs left unfinished are marked interrupted, the active model loaded, the ring
        and its recorder opened, the control process started, then the supervisor."""
        self.rig_setup.load()
        self.runs.start(self.host.open_ring())
        self.host.start()
        self._thread = threading.Thread(target=self._loop, name="tribo-supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:  # a restart in progress gives up within 0.5 s
            self._thread.join(timeout=15)
        self.runs.stop()
        self.host.stop()

    def tick(self) -> None:
        """Take the control process's messages, record the ring, offer the next run."""
        self.dispatch.take(self.host.control)
        with self.state.lock:
            self.queue.offer_next()

    def _loop(self) -> None:
        last = 0.0
        checkpointed = time.monotonic()
        while not self._stop.is_set():
            try:
                self.host.control.wait_readable(TICK_S)
                wait = MIN_TICK_S - (time.monotonic() - last)
                if wait > 0:
                    time.sleep(wait)
                last = time.monotonic()
                self.tick()
                if last - checkpointed >= CHECKPOINT_S:
                    checkpointed = last
                    self.store.checkpoint()
                if not self.host.control.is_alive() and not self._stop.is_set():
                    self.host.restart(self.dispatch.exited)
            except Exception:  # keep supervising: a failed tick must not stop recording
                log.exception("supervisor tick failed")
                time.sleep(TICK_S)

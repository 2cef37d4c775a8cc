"""The emergency stops' receipts: each stop sent is numbered, and the control loop reports
when it took it (`StopReceived`, CLOCK_MONOTONIC): the software stop's latency to the loop,
measured (`GET /api/estop`).

A stop asked by someone is "unbooked" until its bookkeeping (the console's latch and the
queue's clearing) is done: no reset is accepted meanwhile, or the bookkeeping would latch
again behind it. Its own lock is never held while waiting for anything, so the stop's
path (`EstopLatch.stop_now`) takes it without delay.
"""

from __future__ import annotations

import itertools
import threading
import time
from typing import Any

from tribo.server.control.messages import StopReceived

STOP_RECEIPTS = 256
"""How many stops' receipts are kept: more than a benchmark's presses in one go, a few kB."""


class StopReceipts:
    """The last STOP_RECEIPTS stops sent, oldest first."""

    def __init__(self) -> None:
        self._sequence = itertools.count(1)  # next() is atomic: stops from any thread
        self._receipts: dict[int, dict[str, Any]] = {}  # by sequence, oldest first
        self._unbooked: set[int] = set()
        self._lock = threading.Lock()  # never held while waiting for anything

    def sending(self, asked: bool) -> dict[str, Any]:
        """The receipt of a stop about to be sent (before the send: the loop's receipt may
        come at once); `asked`: its bookkeeping follows."""
        receipt = {"sequence": next(self._sequence), "sent_s": time.monotonic(),
                   "received_s": None}
        with self._lock:
            self._receipts[receipt["sequence"]] = receipt
            if asked:
                self._unbooked.add(receipt["sequence"])
            while len(self._receipts) > STOP_RECEIPTS:
                self._receipts.pop(next(iter(self._receipts)))
        return receipt

    def unsent(self, sequence: int) -> None:
        """The stop could not be sent (no control process runs): no receipt."""
        with self._lock:
            self._receipts.pop(sequence, None)
            self._unbooked.discard(sequence)

    def booked(self, sequence: int) -> None:
        with self._lock:
            self._unbooked.discard(sequence)

    def unbooked(self) -> bool:
        """An asked stop's bookkeeping is still to come: no reset until it is done."""
        with self._lock:
            return bool(self._unbooked)

    def received(self, msg: StopReceived) -> None:
        with self._lock:
            receipt = self._receipts.get(msg.sequence)
            if receipt is not None:
                receipt["received_s"] = msg.received_s

    def listed(self) -> list[dict[str, Any]]:
        """When each stop was sent and when the loop took it (`received_s`, None until it
        reports it), oldest first."""
        with self._lock:
            return [dict(r) for r in self._receipts.values()]

"""The control process's rig backend and the session it is on.

The loop holds one backend (`controller.rig_backend`) for its life and opens a session
for what comes next: the idle rig at start, each run (with the run's seed: a rig that can
reset restarts with it, so a run gives the numbers it gives anywhere), a rig change, and
the simulated rig's recovery. A session that cannot be opened refuses what asked for it.

A backend with a link (`Capability.LINK`) may lose it: the engine trips on the fault
(drives off, the run failed with the reason), and while idle the loop tries a new session
every LINK_RETRY_S, so that the latch's `resettable` follows a rig that is back (a
restarted bridge refuses every cycle of an old session); a latch reset first tries too.

The faults of a backend that takes them (`Capability.FAULT_INJECTION`: the simulation)
are changed here: the active run's rig's at once, or with no run active those the next
run's session starts with (`next_faults`).
"""

from __future__ import annotations

from pydantic import ValidationError

from tribo.controller.faults import MAX_FAULTS, Fault
from tribo.controller.rig_backend import BackendError, Capability, CapabilityError, RigBackend
from tribo.controller.sim.fault_injection import validated
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.control.messages import CommandRefused, RefusalCause, first_error

SESSION_TIMEOUT_S = 0.5  # a run's handshake: the loop waits, so not long (LAN: < 1 ms)
LINK_RETRY_S = 1.0
"""How often an idle loop whose link is down tries a new session (chosen: the latch's
`resettable` follows a rig that is back within a second, and a bridge that is still down
costs the idle loop one short wait a second)."""
LINK_PROBE_TIMEOUT_S = 0.005
"""How long such a try waits for the rig's answer (chosen: 2.5 periods at 2 ms, five
times a LAN round trip; an answer that comes later is discarded and the next try is a
second later)."""
RECOVERY = frozenset({Capability.FAULT_INJECTION, Capability.RESET})
"""What the recovery needs: it ends every fault and restarts the plant."""


def without_faults(rig: RigConfig) -> RigConfig:
    """`rig` with no faults: an idle rig's (a rig file's faults are a run's, timed from its
    start; the idle rig between runs would latch itself on them)."""
    return rig.model_copy(update={"faults": []})


class RigSession:
    """The loop's `backend` and its session: `rig`, the rig file the session was opened
    on (its faults included). Opens the idle session on `rig` at once; a rig that does not
    answer leaves a link down (`faults()` says so) and runs refused until it does."""

    def __init__(self, backend: RigBackend, rig: RigConfig) -> None:
        self.backend = backend
        self.rig = without_faults(rig)
        self.has_link = Capability.LINK in backend.capabilities  # a link does not come and go
        self.next_faults: list[Fault] = []  # injected while idle: the next run's
        self._tried_ns = 0
        try:
            backend.open(self.rig)
        except BackendError:
            pass

    def _open(self, rig: RigConfig | None, seed: int | None, timeout_s: float) -> str | None:
        """A new session; why it failed, or None."""
        try:
            self.backend.open(rig, seed, timeout_s=timeout_s)
        except BackendError as exc:
            return str(exc)
        if rig is not None:
            self.rig = rig
        return None

    def open_run(self, rig: RigConfig, seed: int) -> str | None:
        """The session of a run on `rig` with noise `seed`, its faults the rig file's and
        the next run's, the drives on; why it failed, or None."""
        run_rig = rig.model_copy(update={"faults": [*rig.faults, *self.next_faults]})
        error = self._open(run_rig, seed, SESSION_TIMEOUT_S)
        if error is None:
            self.next_faults = []
            self.backend.enable()
        return error

    def open_idle(self, rig: RigConfig) -> str | None:
        """An idle session on `rig` (a rig change), the rig taken as it is where it goes
        on; why it failed, or None."""
        return self._open(without_faults(rig), None, SESSION_TIMEOUT_S)

    def link_down(self) -> bool:
        """The backend has a link and reports a fault: a new session may bring it back."""
        return self.has_link and bool(self.backend.faults())

    def reconnect(self, timeout_s: float = SESSION_TIMEOUT_S) -> bool:
        """A new session on the rig as it is, its drives left as they are (off after a
        trip, until a run); whether it opened."""
        return self._open(None, None, timeout_s) is None

    def retry(self, now_ns: int) -> bool:
        """Idle with the link down: a new session once every LINK_RETRY_S (`now_ns` the
        period's start); whether one opened."""
        if not self.link_down() or now_ns - self._tried_ns < LINK_RETRY_S * 1e9:
            return False
        self._tried_ns = now_ns
        return self.reconnect(LINK_PROBE_TIMEOUT_S)

    # --- the simulated rig's faults ----------------------------------------------------
    def fault_list(self, run_active: bool) -> dict[str, object]:
        """The rig's faults, each with its `scope`: "run" (the active run's rig),
        "idle_rig" (no run active: the rig the idle loop steps, the last run's, whose faults
        go on acting until they end or are cleared) or "next_run" (the next run's, from its
        start); `t_s` the active run's time (0 while idle). CapabilityError on a backend
        that takes no faults."""
        injection = self.backend.fault_injection()
        states = injection.fault_states()
        if run_active:
            return {"t_s": injection.t_s, "faults": [f | {"scope": "run"} for f in states]}
        return {"t_s": 0.0, "faults": [f | {"scope": "idle_rig"} for f in states] + [
            f.model_dump(mode="json") | {"state": "pending", "scope": "next_run"}
            for f in self.next_faults]}

    def change_faults(self, add: tuple[dict, ...], clear: bool,
                      run_active: bool) -> dict[str, object]:
        """Clear the faults if `clear` (the rig's as it is, an idle one's too, and the next
        run's), then add `add`: to the active run's rig, or with no run active to the next
        run's. The fault list after it; CommandRefused naming why nothing changed."""
        try:
            injection = self.backend.fault_injection()
        except CapabilityError as exc:
            raise CommandRefused(RefusalCause.INVALID, str(exc)) from None
        try:
            faults = [validated(f) for f in add]
        except ValidationError as exc:
            raise CommandRefused(RefusalCause.INVALID,
                                 f"fault refused: {first_error(exc)}") from None
        if not run_active:
            live = 0 if clear else len(self.next_faults)
        else:
            live = 0 if clear else sum(f["state"] != "ended" for f in injection.fault_states())
        if live + len(faults) > MAX_FAULTS:
            raise CommandRefused(RefusalCause.BUSY, f"fault refused: the simulated rig has "
                                 f"{live} faults pending or active, at most {MAX_FAULTS}")
        if clear:
            injection.clear_faults()
            self.next_faults = []
        if not run_active:
            self.next_faults += faults
        else:
            for fault in faults:
                injection.inject(fault)
        return self.fault_list(run_active)

    def check_recovery(self) -> None:
        """CommandRefused unless the backend can be recovered (`RECOVERY`)."""
        if not RECOVERY <= self.backend.capabilities:
            raise CommandRefused(RefusalCause.INVALID, "the recovery restarts the in-process "
                                 "simulated rig; this console's rig I/O is "
                                 f"{self.backend.description}: bring the rig to its safe "
                                 "state and reset the latch")

    def recover(self, seed: int) -> list[dict]:
        """Idle: every fault ended (the idle rig's and the next run's) and the plant
        restarted on the same rig file, seeded by `seed` (specimen lifted, disk at rest).
        The faults that were pending or active."""
        self.check_recovery()
        cleared = [f for f in self.fault_list(False)["faults"] if f["state"] != "ended"]
        error = self._open(without_faults(self.rig), seed, SESSION_TIMEOUT_S)
        if error is not None:
            raise CommandRefused(RefusalCause.FAILED, f"the recovery failed: {error}")
        self.next_faults = []
        return cleared

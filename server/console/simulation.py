"""Simulation only: the simulated rig's faults and its recovery, asked of the control
process (its in-process simulated rig takes them at the rig I/O seam; a console on a
bridge is refused: a bridge's rig takes its faults from its own rig file).
"""

from __future__ import annotations

from typing import Any

from tribo.controller.lifecycle import ConsoleEventKind
from tribo.server.console.errors import ConflictError, logged
from tribo.server.console.host import ControlHost, check_answer, unanswered
from tribo.server.console.latch import EstopLatch
from tribo.server.console.state import ConsoleState
from tribo.server.control.commands import RecoverSim, SimFaults
from tribo.server.control.messages import RefusalCause, Refused
from tribo.server.storage import Store


class FaultRefused(ValueError):
    """The control process refused a simulated fault (HTTP 422)."""


class Simulation:
    """The simulated rig's faults and recovery, on a console whose rig I/O (`host.io`) is
    the simulation."""

    def __init__(self, state: ConsoleState, host: ControlHost, latch: EstopLatch,
                 store: Store) -> None:
        self.state = state
        self.host = host
        self.latch = latch
        self.store = store

    def faults(self, add: tuple[dict[str, Any], ...] = (), clear: bool = False
               ) -> dict[str, Any]:
        """Clear the simulated rig's faults if `clear`, then add `add` (validated fault
        dicts); the faults with their states and the rig's run time, as the control
        process answers. 409 on a bridge (the control process refuses it), or when it does
        not answer; FaultRefused when it refuses a fault."""
        with self.state.lock:
            request = self.host.ask(lambda rid: SimFaults(rid, tuple(add), clear))
        answer = request.wait()
        if answer is None:
            raise unanswered("GET /api/sim/faults")
        if isinstance(answer, Refused):
            if answer.cause is RefusalCause.INVALID and self.host.io == "sim":
                raise FaultRefused(answer.message)
            raise ConflictError(answer.message)
        return answer.data or {"t_s": 0.0, "faults": []}

    def recover(self, by: str | None = None) -> dict[str, Any]:
        """No run active: get a simulated console out of a latched state it cannot reset
        (a fault that outlived its run, a rig left pressed by a drive an interlock switched
        off). The control process ends every simulated fault and replaces the idle rig by a
        new simulated rig of the same rig file (specimen lifted, disk at rest); then the
        latch, if one holds, is reset as `EstopLatch.reset` does (the same check, on the new
        rig). A console event (`sim_recover`) says who did it and what it cleared. 409 on a
        bridge, during a run, or when the control process does not answer."""
        if self.host.io != "sim":
            raise ConflictError("the recovery restarts the in-process simulated rig; this "
                                "console's rig I/O is a bridge: bring the rig to its safe "
                                "state and reset the latch")
        state = self.state
        with state.lock:
            run = state.running()
            if run is not None:
                raise ConflictError(f"run {run} is active: abort it (or wait for its safe "
                                    "stop) before the recovery")
            held = state.latched.reason if state.latched is not None else None
            request = self.host.ask(lambda rid: RecoverSim(rid))
        answer = check_answer(request.wait())
        data = answer.data or {}
        cleared = data.get("faults_cleared", [])
        released, refusal = False, None
        if held is not None and state.latched is not None:
            try:
                self.latch.reset(by)
                released = True
            except ConflictError as exc:
                refusal = str(exc)
        text = (f"simulated rig recovered by {by or 'the operator'}: {len(cleared)} faults "
                "cleared, the idle rig restarted (specimen lifted, disk at rest)"
                + (f"; the {held} reset" if released else "")
                + (f"; the {held} still latched: {refusal}" if refusal else ""))
        with logged("the recovery's console event"):
            self.store.add_console_event(ConsoleEventKind.SIM_RECOVER, text, data={
                "by": by, "faults_cleared": cleared, "latch": held,
                "latch_released": released})
        with state.lock:
            state.changed()
        return {"faults_cleared": cleared, "latch": held, "latch_released": released,
                "refusal": refusal, "estop": self.latch.status()}

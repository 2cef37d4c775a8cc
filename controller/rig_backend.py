"""A rig backend: the rig I/O seam (`controller.rig_io.RigIO`) with a life of its own.

The control loop holds one backend for the life of its process and never asks which one
it is. In the manner of ros2_control's hardware interfaces, a backend is

1. configured: built for a rig file, it knows where its rig is (nothing is opened yet);
2. opened for a session (`open(rig, seed)`): a run, a rig change, a link brought back;
   a UDP bridge's handshake happens here, a simulation builds its plant here;
3. read and written once a period (`RigIO.read`, `RigIO.write`), for as many sessions as
   are opened one after the other;
4. closed (`close()`): for good, it cannot be opened again.

What is not the same for every backend is declared (`capabilities`, a set of
`Capability`), never guessed from its type: a loop asks for what it needs, and asking a
backend for what it does not declare raises `CapabilityError` naming what is missing.
Each backend passes one contract suite (tests/controller/backend_contract.py).
"""

from __future__ import annotations

from enum import StrEnum
from typing import Protocol, runtime_checkable

from tribo.controller.faults import Fault
from tribo.controller.rig_facts import RigFacts
from tribo.controller.rig_io import RigIO

OPEN_TIMEOUT_S = 2.0
"""Default time `open` may wait for the rig to answer (a bridge may be starting)."""


class Capability(StrEnum):
    """What a backend may be able to do besides reading and writing its rig."""

    LINK = "link"
    """The rig is reached over a link that can be lost: a lost link is a fault
    (`faults()`), a new session may bring the rig back, and the link's statistics
    (`link_stats()`) are worth keeping with a run."""
    REAL_TIME = "real_time"
    """The rig moves by its own clock, not by the writes: a loop drives it paced (a
    simulation advances one period per write, whenever it comes)."""
    RESET = "reset"
    """A session opened with a seed restarts the plant from its initial state, its noise
    seeded by that seed: the same seed and commands give the same readings."""
    FAULT_INJECTION = "fault_injection"
    """Faults can be added to the rig and cleared while it runs (`fault_injection()`)."""
    TRUTH = "truth"
    """The plant's hidden state can be read (`truth()`): for tests (a run's end reports
    it), never for the controllers."""


class BackendError(Exception):
    """A session could not be opened: the rig did not answer, refused, or does not match
    the rig file. A backend with a link stays usable with its link down (`faults()` says
    why)."""


class BackendClosed(RuntimeError):
    """The backend was used with no session to use: after `close()` (or, for a backend
    without a link, before its first `open()`)."""


class CapabilityError(LookupError):
    """A backend was asked for what it does not declare in its `capabilities`."""


class FaultInjection(Protocol):
    """The faults of a rig that can be given some while it runs (`Capability.
    FAULT_INJECTION`): `t_s` is its run time, the clock a fault's `at_s` is on."""

    @property
    def t_s(self) -> float: ...

    def inject(self, fault: Fault | dict) -> Fault:
        """Add a fault (a model, or a dict validated as one); an `at_s` already reached
        begins at the next period."""
        ...

    def clear_faults(self) -> None:
        """Every fault ends now."""
        ...

    def fault_states(self) -> list[dict]:
        """Each fault's fields with its "state": "pending", "active" or "ended"."""
        ...


@runtime_checkable
class RigBackend(RigIO, Protocol):
    """A `RigIO` that is opened for sessions, closed, and says what else it can do.

    - `kind` names it in `link_stats()` ("sim", "udp"); `description` is how a refusal
      names it to the operator ("a bridge");
    - `open(rig, seed, timeout_s=...)` begins a new session on the rig of `rig` (None: the
      rig of the last session): with `Capability.RESET` and a `seed` the plant restarts
      seeded by it; otherwise the rig is taken as it is. Raises `BackendError` when the
      rig cannot be reached within `timeout_s`, does not match `rig` or refuses; a
      backend with a link is then still there with its link down;
    - `unmeasured` says why the readings are not yet a measurement of this session's rig
      (None: they are): a bridge's first readings of a session have speeds of 0 by
      construction, so a rig must not be judged at rest on them;
    - `link_stats()` is the link's state and counters, JSON-ready, with at least
      "backend" (the `kind`), "answering" and "faults" (a simulation: a perfect link);
    - `fault_injection()` and `truth()` serve their capabilities, and raise
      `CapabilityError` on a backend that does not declare them;
    - `close()` ends the last session for good; closing again does nothing; reading,
      writing or opening afterwards raises `BackendClosed`.
    """

    kind: str
    description: str

    @property
    def capabilities(self) -> frozenset[Capability]: ...

    def open(self, rig: RigFacts | None = None, seed: int | None = None, *,
             timeout_s: float = OPEN_TIMEOUT_S) -> None: ...

    @property
    def unmeasured(self) -> str | None: ...

    def link_stats(self) -> dict[str, object]: ...

    def fault_injection(self) -> FaultInjection: ...

    def truth(self) -> dict[str, float | bool]: ...

    def close(self) -> None: ...


def lacking(backend: RigBackend, capability: Capability, why: str = "") -> CapabilityError:
    """The error for asking `backend` for a capability it does not declare (`why`, if
    given, replaces the generic message: what the operator can do instead)."""
    return CapabilityError(why or f"the {backend.kind} backend ({backend.description}) has "
                           f"no {capability.value.replace('_', ' ')}")

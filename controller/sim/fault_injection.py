"""Faults of the simulated rig (`controller.faults`), acted out at the rig I/O seam.

A `FaultInjector` keeps the timeline of a `SimulatedRigIO`'s faults in periods of its
clock and alters what a real rig's failure would alter: the readings it publishes (load
cell channels, encoder counts, stale readings), the torques its drives make, the plant's
parameters (a jam's friction, a broken specimen's stiffness) and the faults its drives
report. The control system meets a fault only through `read()`, `write()`, `faults()` and
`enabled`, as it would meet a real one.

A fault is active for the periods k with start <= k < end (k: periods written, so the
reading of period k and the torques written in it). Events are rare, so the work is done
at them (`_recompute`); between them a period costs a comparison against the next one,
plus the alterations of the faults that are active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pydantic import TypeAdapter

from tribo.controller.faults import Fault
from tribo.controller.rig_io import DEFAULT_MAX_MISSED_PERIODS, angle_and_speed
from tribo.controller.sim.plant import DAMP, DCOUL, STIFF, VCOUL, SimulatedRig
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.sim.sensors import _COUNTS, _NOISE, D_STEP, M_STEP, V_STEP, SensorSuite

VERTICAL_DRIVE_FAULT = "vertical drive fault"
DISK_DRIVE_FAULT = "disk drive fault"
"""The drives' fault names: those of the bridge protocol's fault bits, so that a fault
reads the same in process and over a bridge (the controller does not import the server)."""

FAULT_ADAPTER: TypeAdapter[Any] = TypeAdapter(Fault)
"""Validates a fault given as a dict (a command's, a test's)."""

_NEVER = 1 << 62  # a period no run reaches
_ENCODERS = {"vertical": 0, "disk_motor": 1, "disk": 2}  # also their Measurement pairs
_CHANNELS = {"normal": (0,), "tangential": (1,), "both": (0, 1)}
_WINS = {"load_cell_stuck": 0, "load_cell_saturated": 1, "load_cell_dropout": 2}
"""On one channel a dropout wins over a saturation, and that over a stuck value."""


def io_lost_message(periods: int) -> str:
    """`faults()` of a rig that has not answered for `periods`."""
    return f"rig I/O: no reply for {periods} periods"


def periods_until(t_s: float, period_s: float) -> int:
    """The first period at or after run time `t_s` (within rounding of the division)."""
    x = t_s / period_s
    n = round(x)
    return n if abs(x - n) <= 1e-9 * max(1.0, x) else math.ceil(x)


@dataclass
class _Record:
    fault: Fault
    start: int  # the first period it acts in
    end: int  # the first period it no longer acts in (_NEVER: to the end of the run)
    state: str = "pending"  # "pending" | "active" | "ended"
    held: Any = None  # what it began with: a stuck reading, a frozen count, stale readings

    @property
    def lost(self) -> int:
        """io_timeout: the period from which the link counts as lost."""
        return self.start + DEFAULT_MAX_MISSED_PERIODS


class FaultInjector:
    """The fault timeline of one simulated rig: its plant and sensors, its clock at
    `periods` (periods written), `published` the readings of the current period."""

    def __init__(self, rig: RigConfig, plant: SimulatedRig, sensors: SensorSuite,
                 periods: int, published: tuple[float, ...]) -> None:
        self._period_s = rig.sampling.period_s
        self._ranges = (rig.load_cell.normal_range_n, rig.load_cell.tangential_range_n)
        self._plant = plant
        self._sensors = sensors
        self._p = plant.buffer[plant.state.size:]  # parameters first: DCOUL, STIFF, DAMP
        self._base = {i: float(self._p[i]) for i in (DCOUL, VCOUL, STIFF, DAMP)}
        self._counts = sensors.buffer[_COUNTS:_NOISE]  # the last counts, as published
        cfg = sensors.buffer
        self._rad_per_count = (float(cfg[V_STEP]), float(cfg[M_STEP]), float(cfg[D_STEP]))
        self.records: list[_Record] = []
        self.k = periods
        self.published = published  # the readings of period k, as published
        self.true = published  # ... as the sensors took them
        self._true_counts: tuple[float, ...] | None = None  # of period k, if altered
        self.next_event = _NEVER
        self.busy = False  # a fault is pending or active: the rig takes the faulted path
        self.vertical_off = self.disk_off = False
        self.disk_offset_nm = 0.0  # disk_runaway's torque, added to the command
        self.names: tuple[str, ...] = ()
        self.stale: tuple[float, ...] | None = None
        self._load: tuple[tuple[int, float], ...] = ()
        self._encoders: tuple[tuple[int, float | None, int], ...] = ()
        self.alters = False

    # --- the timeline -------------------------------------------------------------------
    def add(self, fault: Fault, now: bool) -> None:
        """Schedule `fault`. `now`: at construction, where period k's readings are still to
        be faulted; otherwise an `at_s` already reached begins at the next period."""
        # the ended ones go (a console that injects and clears for hours keeps no history)
        self.records = [r for r in self.records if r.state != "ended"]
        start = periods_until(fault.at_s, self._period_s)
        start = max(start, self.k if now else self.k + 1)
        end = _NEVER if fault.duration_s is None else (
            start + max(1, periods_until(fault.duration_s, self._period_s)))
        self.records.append(_Record(fault, start, end))
        self.next_event = min(self.next_event, start)
        self.busy = True

    def clear(self) -> None:
        """Every fault ends now; the current readings become the sensors' own again."""
        for r in self.records:
            r.state = "ended"
        self._recompute()
        if self._true_counts is not None:
            self._counts[:] = self._true_counts
            self._true_counts = None
        self.published = self.true

    def states(self) -> list[dict]:
        return [r.fault.model_dump(mode="json") | {"state": r.state} for r in self.records]

    def events(self, sample: tuple[float, ...]) -> None:
        """Begin and end the faults due at period k, whose readings the sensors just took
        (`sample`; the counts the sensors' buffer holds are its true ones)."""
        k = self.k
        for r in self.records:
            if r.state == "pending" and r.start <= k:
                r.state = "active"
                r.held = self._capture(r.fault, sample)
            if r.state == "active" and r.end <= k:
                r.state = "ended"
        self._recompute()

    def _capture(self, fault: Fault, sample: tuple[float, ...]) -> Any:
        kind = fault.type
        if kind == "load_cell_stuck":
            return {i: sample[i] for i in _CHANNELS[fault.channel]}
        if kind == "encoder_frozen":
            return float(self._counts[_ENCODERS[fault.encoder]])
        if kind == "io_timeout":  # the last readings the rig gave (at the start: its first)
            return self.published
        return None

    def _recompute(self) -> None:
        """What the active faults do, from scratch: drives, plant, readings, reports."""
        k = self.k
        active = [r for r in self.records if r.state == "active"]
        kinds = [r.fault.type for r in active]
        drives = {r.fault.drive for r in active if r.fault.type == "drive_fault"}
        timeouts = [r for r in active if r.fault.type == "io_timeout"]
        self.vertical_off = "vertical" in drives or "vertical_torque_lost" in kinds or (
            bool(timeouts))
        self.disk_off = "disk" in drives or bool(timeouts)
        names = [name for drive, name in (("vertical", VERTICAL_DRIVE_FAULT),
                                          ("disk", DISK_DRIVE_FAULT)) if drive in drives]
        if any(r.lost <= k for r in timeouts):
            names.append(io_lost_message(DEFAULT_MAX_MISSED_PERIODS))
        self.names = tuple(names)
        p, base = self._p, self._base
        jams = [r.fault.torque_nm for r in active if r.fault.type == "disk_jam"]
        p[DCOUL] = base[DCOUL] + sum(jams) if jams else base[DCOUL]
        jams = [r.fault.torque_nm for r in active if r.fault.type == "vertical_jam"]
        p[VCOUL] = base[VCOUL] + sum(jams) if jams else base[VCOUL]
        self.disk_offset_nm = sum(r.fault.torque_nm for r in active
                                  if r.fault.type == "disk_runaway")
        factors = [r.fault.stiffness_factor for r in active if r.fault.type == "specimen_break"]
        factor = math.prod(factors)
        p[STIFF] = base[STIFF] * factor if factors else base[STIFF]
        p[DAMP] = base[DAMP] * factor if factors else base[DAMP]
        load: dict[int, tuple[int, float]] = {}
        for r in active:
            f = r.fault
            if f.type not in _WINS:
                continue
            for i in _CHANNELS[f.channel]:
                if f.type == "load_cell_stuck":
                    value = r.held[i]
                elif f.type == "load_cell_dropout":
                    value = 0.0
                else:
                    value = self._ranges[i] if f.direction == "positive" else -self._ranges[i]
                if i not in load or _WINS[f.type] > load[i][0]:
                    load[i] = (_WINS[f.type], value)
        self._load = tuple((i, value) for i, (_, value) in sorted(load.items()))
        encoders: dict[int, list] = {}
        for r in active:
            f = r.fault
            if f.type in ("encoder_frozen", "encoder_jump"):
                e = encoders.setdefault(_ENCODERS[f.encoder], [None, 0])
                if f.type == "encoder_frozen":
                    e[0] = r.held if e[0] is None else e[0]
                else:
                    e[1] += f.counts
        self._encoders = tuple((i, held, jump) for i, (held, jump) in sorted(encoders.items()))
        self.stale = timeouts[0].held if timeouts else None
        self.alters = bool(self._load or self._encoders or timeouts)
        upcoming = [r.start for r in self.records if r.state == "pending"]
        upcoming += [r.end for r in active if r.end != _NEVER]
        upcoming += [r.lost for r in timeouts if r.lost > k]
        self.next_event = min(upcoming, default=_NEVER)
        self.busy = bool(active) or any(r.state == "pending" for r in self.records)

    # --- a period -----------------------------------------------------------------------
    def write(self, vertical_torque_nm: float, disk_torque_nm: float,
              powered: tuple[bool, bool] = (True, True)) -> tuple[float, ...]:
        """The period under the torques (as the faulted drives make them), then the next
        period's readings, as the faulted sensors give them. `powered`: which power stages
        are on (one switched off makes no torque, a runaway's neither)."""
        # a runaway's torque adds to the command (the amplifier clips the sum); a drive
        # that is off makes none
        if self.vertical_off or not powered[0]:
            vertical_torque_nm = 0.0
        disk_torque_nm = 0.0 if self.disk_off or not powered[1] else (
            disk_torque_nm + self.disk_offset_nm)
        k = self.k + 1
        previous = (tuple(self._counts.tolist())
                    if self._encoders or self.next_event <= k else None)
        sample = self._sensors.advance_and_sample(self._plant, vertical_torque_nm,
                                                  disk_torque_nm)
        self.k = k
        if k >= self.next_event:
            self.events(sample)
        self.published = self.alter(sample, previous)
        return self.published

    def alter(self, sample: tuple[float, ...],
              previous: tuple[float, ...] | None) -> tuple[float, ...]:
        """The readings of the current period as the active faults make them; `previous`
        are the counts published a period before (needed only while an encoder is
        faulted)."""
        self.true = sample
        self._true_counts = None
        if not self.alters:
            return sample
        out = list(sample)
        for i, value in self._load:
            out[i] = value
        if self._encoders:
            counts = self._counts
            self._true_counts = tuple(counts.tolist())
            period_s = self._period_s
            for e, held, jump in self._encoders:
                count = (counts[e] if held is None else held) + jump
                out[2 + 2 * e], out[3 + 2 * e] = angle_and_speed(
                    count, previous[e], self._rad_per_count[e], period_s)
                counts[e] = count
        if self.stale is not None:
            return self.stale
        return tuple(out)


def validated(fault: Fault | dict) -> Fault:
    """A fault model from a model or a dict (pydantic's ValidationError when invalid)."""
    return FAULT_ADAPTER.validate_python(fault)



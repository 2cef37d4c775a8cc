"""The bridge side: the simulated rig behind the UDP protocol (`tribo plant`).

The plant is stepped once per new `Cycle` request and never paces itself: the console's
loop is the clock, as it would be for a bridge whose real-time target follows the
supervisor. The simulation is `controller.sim.SimulatedRigIO` itself, so a run over the
bridge computes the same numbers as a run in process; what the bridge sends are its
sensors' raw values (encoder counts, the load cell's newtons, the thermocouples' degC as
the simulated rig reads them, lag and noise included).

Sessions: a hello with a new session number opens a session (and resets a simulated rig
when asked); a repeated hello of the current session is answered again, changing nothing.
A cycle of another session is refused (a console superseded by another one learns it).
Sequencing within the session: a cycle newer than the last one steps the plant and is
answered; a repeat of the last one is answered again from the stored reply without
stepping; an older one is ignored (counted). A cycle whose torque is not a finite
number is refused without stepping. A datagram of another version is answered with a
`Refused` naming the versions spoken; one that is not this protocol at all is ignored.

Faults (the rig file's `faults`, simulation only) are the simulated rig's own, by its
clock: each reset starts them again from run time 0. The counts sent are the faulted
encoders', a drive fault sets its fault bit, and while an io_timeout is active the bridge
answers no cycle (it still steps them, so the fault ends on time): the console sees the
missing replies itself, as it would see a real link fail. Hellos are always answered.
"""

from __future__ import annotations

import errno
import gc
import math
import os
import signal
import socket
from dataclasses import dataclass

from tribo.controller.rig_io import angle_and_speed
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.bridge.protocol import (
    CAN_RESET,
    DISK_DRIVE,
    FAULT_BITS,
    HELLO_RESET,
    KIND_NAMES,
    VERSION,
    VERTICAL_DRIVE,
    Cycle,
    Hello,
    ProtocolError,
    RawReadings,
    Readings,
    Refused,
    VersionMismatch,
    Welcome,
    decode,
    header,
    newer,
)

RECEIVE_BYTES = 2048  # larger than any datagram of the protocol: an oversized one is seen
FIFO_PRIORITY = 10  # the control loop's: the bridge only runs while the loop waits for it


@dataclass
class BridgeCounters:
    """What the bridge saw, for its log line and the tests."""

    cycles: int = 0  # cycles that stepped the plant
    repeats: int = 0  # repeats of the last cycle, answered without stepping
    stale: int = 0  # cycles older than the last one, ignored
    hellos: int = 0  # sessions opened (a repeated hello is not counted)
    refused: int = 0  # datagrams answered with Refused
    ignored: int = 0  # datagrams that are not this protocol
    timeouts: int = 0  # cycles left unanswered: the simulated rig's io_timeout


class PlantBridge:
    """The simulated rig of `rig` (noise seeded by `seed`) answering the protocol's
    requests; `handle` is the whole bridge, without a socket."""

    def __init__(self, rig: RigConfig, seed: int = 0) -> None:
        self.rig = rig
        self.counters = BridgeCounters()
        _warm_up(rig)
        self.reset(seed)

    def reset(self, seed: int) -> None:
        """The rig as it starts: a fresh simulation with its noise seeded by `seed`."""
        self.seed = seed
        self.io = SimulatedRigIO(self.rig, seed)
        self.bridge_periods = 0
        self.session = 0  # no session yet: every cycle is refused until a hello
        self.last_sequence = 0
        self.last_reply: bytes | None = None
        self.drive_status = VERTICAL_DRIVE | DISK_DRIVE
        self._readings = self._sample()

    def _sample(self) -> RawReadings:
        m = self.io.read()
        v, dm, d = self.io.counts
        faults = self.io.faults()
        bits = sum(bit for bit, name in FAULT_BITS.items() if name in faults) if faults else 0
        return RawReadings(self.drive_status, bits, self.bridge_periods, v, dm, d,
                           m.normal_force_n, m.tangential_force_n, m.specimen_temp_c,
                           m.disk_temp_c, m.load_cell_temp_c)

    # --- requests -----------------------------------------------------------------------
    def handle(self, data: bytes) -> bytes | None:
        """The reply to one request datagram (None: no reply)."""
        try:
            msg = decode(data)
        except VersionMismatch as exc:
            return self._refuse(data, f"this bridge speaks protocol version {VERSION}, "
                                f"not {exc.version}")
        except ProtocolError as exc:
            try:
                header(data)
            except ProtocolError:  # not this protocol: no answer to strangers
                self.counters.ignored += 1
                return None
            return self._refuse(data, str(exc))
        if isinstance(msg, Cycle):
            return self._cycle(msg)
        if isinstance(msg, Hello):
            return self._hello(msg)
        return self._refuse(data, f"a bridge does not take {KIND_NAMES[msg.KIND]} datagrams")

    def _refuse(self, data: bytes, reason: str) -> bytes:
        self.counters.refused += 1
        sequence = int.from_bytes(data[8:12], "little") if len(data) >= 12 else 0
        return Refused(sequence, VERSION, VERSION, reason).pack()

    def _hello(self, msg: Hello) -> bytes:
        if msg.session == 0:
            return self._refuse(msg.pack(), "session 0 is not a session: choose another")
        if msg.session != self.session:  # a repeat of the current session's changes nothing
            self.counters.hellos += 1
            if msg.flags & HELLO_RESET:
                self.reset(msg.seed)
            self.session = msg.session
            self.last_sequence = msg.sequence
            self.last_reply = None
        rig = self.rig
        return Welcome(msg.sequence, msg.session, CAN_RESET, rig.sampling.period_s,
                       rig.vertical.encoder_counts_per_rev,
                       rig.disk.motor_encoder_counts_per_rev,
                       rig.disk.disk_encoder_counts_per_rev, self._readings).pack()

    def _cycle(self, msg: Cycle) -> bytes | None:
        if msg.session != self.session:
            return self._refuse(msg.pack(), "session superseded: another console said hello"
                                if self.session else "no session: say hello first")
        if msg.sequence == self.last_sequence:
            if self.last_reply is None and not self.io.answering:  # a repeat, unanswered
                self.counters.timeouts += 1
            elif self.last_reply is None:  # the hello's own sequence: nothing to repeat
                self.counters.stale += 1
            else:
                self.counters.repeats += 1
            return self.last_reply
        if not newer(msg.sequence, self.last_sequence):
            self.counters.stale += 1
            return None
        if not (math.isfinite(msg.vertical_torque_nm) and math.isfinite(msg.disk_torque_nm)):
            # not stepped: a torque that is not a number is a console's fault, not a command
            return self._refuse(msg.pack(), "a torque command is not a finite number")
        enable = msg.drive_enable
        # a disabled power stage makes no torque, whatever it is told
        vertical = msg.vertical_torque_nm if enable & VERTICAL_DRIVE else 0.0
        disk = msg.disk_torque_nm if enable & DISK_DRIVE else 0.0
        self.io.write(vertical, disk)
        self.bridge_periods += 1
        self.drive_status = enable & (VERTICAL_DRIVE | DISK_DRIVE)
        self.last_sequence = msg.sequence
        self.counters.cycles += 1
        if not self.io.answering:  # the rig's io_timeout: stepped, never answered
            self.last_reply = None
            self.counters.timeouts += 1
            return None
        self._readings = self._sample()
        self.last_reply = Readings(msg.sequence, msg.session, self._readings).pack()
        return self.last_reply


def _warm_up(rig: RigConfig) -> None:
    """The compiled kernels loaded before the first request, on a throwaway simulation
    (and the count conversion a faulted encoder needs)."""
    SimulatedRigIO(rig, 0).write(0.0, 0.0)
    angle_and_speed(0.0, 0.0, 1.0, 1.0)


def bind(host: str, port: int) -> socket.socket:
    """A UDP socket bound to (host, port); port 0 takes a free one."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    sock.bind((host, port))
    return sock


def try_realtime() -> bool:
    """SCHED_FIFO where allowed: the bridge answers within the console's period even on a
    busy host. It never spins (it blocks on the socket), so it cannot starve the host."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        return os.sched_getscheduler(0) == os.SCHED_FIFO
    except (AttributeError, OSError):
        return False


def serve(sock: socket.socket, bridge: PlantBridge) -> None:
    """Answer requests until the process is told to stop (an exception from a signal
    handler ends it). Replies go to whoever asked."""
    gc.collect()
    gc.freeze()  # the simulation's and numba's objects out of the collector's scans
    buf = bytearray(RECEIVE_BYTES)
    view = memoryview(buf)
    recv, send, handle = sock.recvfrom_into, sock.sendto, bridge.handle
    while True:
        try:
            n, addr = recv(buf)
        except ConnectionRefusedError:  # an ICMP error about an earlier reply: harmless
            continue
        reply = handle(bytes(view[:n]))
        if reply is not None:
            try:
                send(reply, addr)
            except OSError as exc:  # the console went away: it will ask again, or not
                if exc.errno not in (errno.ECONNREFUSED, errno.EHOSTUNREACH,
                                     errno.ENETUNREACH):
                    raise


class _Stopped(Exception):
    """SIGTERM: leave the serving loop."""


def _stop(signum: int, frame: object) -> None:
    raise _Stopped


def run(sock: socket.socket, bridge: PlantBridge, rig_name: str) -> int:
    """`tribo plant`'s body: say where it listens, serve until SIGTERM or Ctrl-C, say what
    it served. Returns the exit code (0)."""
    host, port = sock.getsockname()[:2]
    address = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    fifo = try_realtime()
    print(f"tribo plant listening on udp://{address} (protocol version {VERSION}; "
          f"{rig_name}, seed {bridge.seed}; "
          f"{'SCHED_FIFO' if fifo else 'normal scheduling'}); stepped once per request",
          flush=True)
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        serve(sock, bridge)
    except (_Stopped, KeyboardInterrupt):
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        sock.close()
    c = bridge.counters
    print(f"tribo plant stopped: {c.cycles} periods stepped ({bridge.bridge_periods} since "
          f"the last reset), {c.repeats} repeated, {c.stale} stale, {c.hellos} hellos, "
          f"{c.refused} refused, {c.ignored} ignored, {c.timeouts} unanswered "
          "(io_timeout)", flush=True)
    return 0

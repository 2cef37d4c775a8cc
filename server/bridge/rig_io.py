"""The console side: `UdpRigIO`, a rig backend (`controller.rig_backend.RigBackend`) over
the bridge protocol: a session is a handshake (`open`, `handshake`), a period a request
and its reply; it declares a link (`Capability.LINK`) and real time, and a reset when the
bridge says it can (a simulated bridge, `tribo plant`).

`write()` sends the period's `Cycle` (the torques, the enable bits, the next sequence
number); `read()` takes the bridge's `Readings` answering it, waiting at most until the
request's send time + `reply_timeout_s` (and at least a quarter period from the read, so
a loop the host held up does not blame the link), and turns the counts into angles and speeds with
the rig's facts (`controller.rig_io.angle_and_speed`, the one definition every backend
uses). The thermocouples' temperatures are taken as sent, NaN (not fitted) included. In
the paced loop the next `read()` comes a period after the `write()`, so a reply has the
whole period's slack; unpaced, `read()` follows `write()` at once and waits for the round
trip.

A malformed reply (one with a temperature no thermocouple reads, say) is discarded and
counted (`malformed_replies`): its period's reply is missing. A reply not there in time is
a miss: the period gets the last good readings again, the miss is counted
(`missed_replies`, and `consecutive_missed_replies` in a row), and a reply that turns up
later for an old sequence is discarded (`late_replies`). After `max_missed_periods` misses
in a row `faults()` reports the link as lost, e.g. "bridge 127.0.0.1:9000: no reply for 25
periods" (with the reason when the last reply was malformed), until a reply comes again;
the control loop trips into its safe state on a fault. A speed after a gap is the count
difference over the periods the bridge actually stepped (its own period count), not over
one period.
"""

from __future__ import annotations

import math
import platform
import secrets
import select
import socket
import struct
import sys
import time

import numpy as np

from tribo.controller.model import RigModel
from tribo.controller.rig_backend import (
    BackendClosed,
    BackendError,
    Capability,
    FaultInjection,
    lacking,
)
from tribo.controller.rig_io import DEFAULT_MAX_MISSED_PERIODS, Measurement, angle_and_speed
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.units import TWO_PI
from tribo.server.bridge.protocol import (
    BOTH_DRIVES,
    CAN_RESET,
    DISK_DRIVE,
    HELLO_RESET,
    READINGS,
    REFUSED,
    SEQUENCE_MODULUS,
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
    fault_names,
    header,
    newer,
)

REPLY_TIMEOUT_PERIODS = 1.0
"""Default reply deadline after a request is sent, in periods (2 ms at T = 2 ms): what the
paced loop gives a reply anyway (it reads a period after it wrote), and the same rule
unpaced; a loopback or LAN round trip takes a tenth of it."""
REPLY_GRACE_PERIODS = 0.25
"""A reply is also waited for this long (in periods, 0.5 ms at 2 ms; never longer than the
reply timeout) from the moment the loop asks for it: a loop that was itself held up (the
host stalled both it and the bridge) does not count the link's reply missed for it."""
MAX_MISSED_PERIODS = DEFAULT_MAX_MISSED_PERIODS
"""Default misses in a row before `faults()` reports the link lost (the seam's
`DEFAULT_MAX_MISSED_PERIODS`, under the name this module always had): 50 ms at T = 2 ms,
long enough to ride out a hiccup of the host (a page fault, a scheduling delay), short
enough that the controllers have not acted long on frozen readings (the disk turns 2.75 deg
at 33 rpm, the force loop's bandwidth is about 10 Hz)."""
HELLO_TIMEOUT_S = 2.0
"""Default time the handshake waits for the bridge to answer (it may be starting)."""
HELLO_RETRY_S = 0.1
"""A hello unanswered for this long is sent again (UDP may lose it)."""
RTT_WINDOW = 5000
"""Round trips in the rolling statistics (`link_stats`): 10 s at 2 ms."""
RECEIVE_BYTES = 2048
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", (
    35 if sys.platform.startswith("linux")
    and platform.machine() in ("x86_64", "aarch64", "arm64", "i686", "armv7l") else None))
"""The kernel's receive time of a datagram (Linux; asm-generic value): a round trip is
then measured to the reply's arrival, not to the period that takes it."""
_STAMP = struct.Struct("@qq")  # struct timespec
_ANCILLARY_BYTES = socket.CMSG_SPACE(_STAMP.size)
_POLL_SLACK_NS = 1_000_000  # poll()'s resolution is 1 ms: the last millisecond is spun


_CAPABILITIES = frozenset({Capability.LINK, Capability.REAL_TIME})
"""What every bridge declares; one whose welcome says CAN_RESET declares RESET besides."""
NOT_MEASURED = "the bridge has not yet answered a cycle of its new session"
NO_FAULT_INJECTION = ("fault injection needs the in-process simulated rig; this console's "
                      "rig I/O is a bridge (give a bridge's simulated rig its faults in its "
                      "rig file)")


class BridgeError(BackendError):
    """The bridge did not answer the handshake, or refused it, or does not match the rig."""


class UdpRigIO:
    """The rig behind the bridge at udp://`host`:`port`, as the rig model (or rig file)
    `rig` describes it. The handshake is done here: a bridge that does not answer within
    `hello_timeout_s`, speaks another version or reports other encoders or another period
    than `rig` is refused (`BridgeError`). `reset_seed` asks a simulated bridge to restart
    its rig with that noise seed (None: take the rig as it is).

    `connect=False` skips the handshake: the link starts down (`faults()` says so, the
    readings are NaN, nothing is sent) until a `handshake` (or `open`) succeeds; the
    control process uses it so that a bridge that is down when it starts refuses runs
    instead of stopping the process."""

    kind = "udp"
    description = "a bridge"

    def __init__(self, host: str, port: int, rig: RigModel | RigConfig, *,
                 reply_timeout_s: float | None = None,
                 max_missed_periods: int = DEFAULT_MAX_MISSED_PERIODS,
                 hello_timeout_s: float = HELLO_TIMEOUT_S,
                 reset_seed: int | None = None, connect: bool = True) -> None:
        if max_missed_periods < 1:
            raise ValueError(f"max_missed_periods must be at least 1, got {max_missed_periods}")
        self.address = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        self._explicit_timeout_s = reply_timeout_s
        self.max_missed_periods = max_missed_periods
        self._use_rig(rig)
        self.sessions = 0  # handshakes that succeeded
        self.can_reset = False  # the bridge's Welcome said CAN_RESET
        self.connected = False  # a handshake succeeded (the link may have been lost since)
        self.refusal: str | None = None  # the bridge's last Refused reason, if any
        self.drive_status = 0  # the drives the bridge reports enabled
        self._rtts = np.zeros(RTT_WINDOW)
        self._zero_counters()
        self._enable = BOTH_DRIVES
        self._sequence = 0
        self._session = 0
        self._pending = False
        self._sent_ns = 0
        self._sent_wall_ns = 0
        self._bridge_faults = 0
        self._link_lost = False
        self._down: str | None = "not connected: no handshake yet"
        self._faults: tuple[str, ...] = ()
        self._meas = Measurement()
        self._last: tuple[float, ...] = (math.nan,) * 11  # nothing known of the rig yet
        self._counts = (0.0, 0.0, 0.0)
        self._bridge_periods = 0
        self._buf = bytearray(RECEIVE_BYTES)
        self._view = memoryview(self._buf)
        self._closed = False
        self._update_faults()
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise BridgeError(f"bridge {self.address}: unknown host ({exc.strerror})") from None
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        try:
            self._sock.connect(info[4])  # only the bridge's datagrams reach this socket
            self._sock.setblocking(False)
            self._stamped = False
            if _SO_TIMESTAMPNS is not None:
                try:
                    self._sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                    self._stamped = True
                except OSError:
                    pass
            self._poller = select.poll()
            self._poller.register(self._sock.fileno(), select.POLLIN | select.POLLERR)
            if connect:
                self.handshake(reset_seed, hello_timeout_s)
        except BaseException:
            self._sock.close()
            raise

    def _use_rig(self, rig: RigModel | RigConfig) -> None:
        """The rig's facts the readings are converted with and the bridge is checked
        against."""
        self._period_s = rig.sampling.period_s
        self.reply_timeout_s = (REPLY_TIMEOUT_PERIODS * self._period_s
                                if self._explicit_timeout_s is None
                                else self._explicit_timeout_s)
        self._rad_per_count = (TWO_PI / rig.vertical.encoder_counts_per_rev,
                               TWO_PI / rig.disk.motor_encoder_counts_per_rev,
                               TWO_PI / rig.disk.disk_encoder_counts_per_rev)
        self._expected = (rig.sampling.period_s, rig.vertical.encoder_counts_per_rev,
                          rig.disk.motor_encoder_counts_per_rev,
                          rig.disk.disk_encoder_counts_per_rev)

    def _zero_counters(self) -> None:
        """The link's counters start again with each session (a run is one session)."""
        self.requests_sent = 0
        self.replies = 0  # replies taken in time
        self.missed_replies = 0  # periods whose reply did not come in time, in all
        self.consecutive_missed_replies = 0  # ... in a row, up to now
        self.max_consecutive_missed = 0  # the longest such gap of the session
        self.late_replies = 0  # replies to an old sequence of this session, discarded
        self.stray_replies = 0  # of another session, or a sequence never sent, discarded
        self.malformed_replies = 0  # not a valid datagram of this version, discarded
        self.send_errors = 0  # requests the network refused to send (bridge unreachable)
        self.last_round_trip_s = 0.0  # send to uptake of the last reply taken in time
        self._rtt_n = 0
        self._malformed: str | None = None  # why the last reply was, since the last good one

    # --- the handshake --------------------------------------------------------------------
    def handshake(self, reset_seed: int | None = None,
                  timeout_s: float = HELLO_TIMEOUT_S, *,
                  rig: RigModel | RigConfig | None = None,
                  require_reset: bool = True) -> None:
        """Open a new session with the bridge (the constructor does it once): check its
        version and facts (against `rig` from now on, if given), take its current
        readings; `reset_seed` restarts a simulated bridge's rig with that seed (a bridge
        that cannot reset is refused, unless `require_reset` is False: then it is taken as
        it is). Replies of the old session are discarded from now on; the counters start
        again. Blocks for a round trip (up to `timeout_s` when the bridge does not
        answer); on failure the link is down (`faults()`), BridgeError says why, and the
        rig's facts are still the last ones a handshake was made with (a rig the bridge
        does not match is not kept: the next handshake without `rig` checks the old)."""
        previous = (self._period_s, self.reply_timeout_s, self._rad_per_count,
                    self._expected)
        if rig is not None:
            self._use_rig(rig)
        self._pending = False
        self._sequence = (self._sequence + 1) % SEQUENCE_MODULUS  # older replies: older
        self._session = secrets.randbits(32) or 1  # 0 is no session
        flags, seed = (0, 0) if reset_seed is None else (HELLO_RESET, reset_seed)
        hello = Hello(self._sequence, self._session, flags, seed).pack()
        try:
            msg = self._exchange_hello(hello, timeout_s)
            self._welcome(msg, reset_seed if require_reset else None)
        except BridgeError as exc:
            (self._period_s, self.reply_timeout_s, self._rad_per_count,
             self._expected) = previous
            self.connected = False
            self._session = 0  # nothing is sent until a handshake succeeds
            self._down = str(exc).removeprefix(f"bridge {self.address}").lstrip(": ")
            self._update_faults()
            raise

    def _exchange_hello(self, hello: bytes, timeout_s: float) -> Welcome:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                self._sock.send(hello)
            except OSError:  # nobody listens yet (ICMP): the bridge may be starting
                pass
            retry = min(end, time.monotonic() + HELLO_RETRY_S)
            while (remaining := retry - time.monotonic()) > 0:
                if not self._poller.poll(max(1, int(remaining * 1000))):
                    continue
                msg = self._receive_hello()
                if msg is not None:
                    return msg
        raise BridgeError(f"bridge {self.address}: no answer to the handshake within "
                          f"{timeout_s:g} s (is `tribo plant` or the rig's bridge running "
                          "there?)")

    def _receive_hello(self) -> Welcome | None:
        try:
            data = self._sock.recv(RECEIVE_BYTES)
        except OSError:  # nothing yet, or an ICMP error (refused, unreachable): no answer
            return None
        try:
            msg = decode(data)
        except VersionMismatch as exc:
            raise BridgeError(f"bridge {self.address} speaks protocol version {exc.version}; "
                              f"this console speaks version {VERSION}") from None
        except ProtocolError as exc:
            raise BridgeError(f"bridge {self.address} answered the handshake with a bad "
                              f"datagram: {exc}") from None
        if isinstance(msg, Refused) and msg.sequence == self._sequence:
            versions = (f"version {msg.min_version}" if msg.min_version == msg.max_version
                        else f"versions {msg.min_version} to {msg.max_version}")
            raise BridgeError(f"bridge {self.address} (protocol {versions}) refused the "
                              f"handshake: {msg.reason}")
        if isinstance(msg, Welcome) and msg.session == self._session:
            return msg
        return None  # a reply of an earlier session, a cycle's late reply

    def _welcome(self, msg: Welcome, reset_seed: int | None) -> None:
        if reset_seed is not None and not msg.capabilities & CAN_RESET:
            raise BridgeError(f"bridge {self.address} cannot reset its rig (it is not a "
                              "simulated rig): connect without a seed")
        names = ("sampling period (s)", "vertical motor encoder (counts/rev)",
                 "disk motor encoder (counts/rev)", "disk encoder (counts/rev)")
        theirs = (msg.period_s, msg.vertical_counts_per_rev, msg.disk_motor_counts_per_rev,
                  msg.disk_counts_per_rev)
        wrong = [f"{name}: the bridge has {b:g}, the rig file {a:g}"
                 for name, a, b in zip(names, self._expected, theirs, strict=True) if a != b]
        if wrong:
            raise BridgeError(f"bridge {self.address} does not match the rig file: "
                              + "; ".join(wrong))
        self.can_reset = bool(msg.capabilities & CAN_RESET)
        self.connected = True
        self.sessions += 1
        self._zero_counters()
        r = msg.readings
        self._counts = (float(r.vertical_motor_counts), float(r.disk_motor_counts),
                        float(r.disk_counts))  # speed 0 on the first reading: no difference yet
        self._bridge_periods = r.bridge_periods
        self._bridge_faults = r.faults
        self._take(r, 1)
        self._link_lost = False
        self._down = None
        self.refusal = None
        self._update_faults()

    # --- RigIO ----------------------------------------------------------------------------
    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def enabled(self) -> bool:
        """Both drives on."""
        return self._enable == BOTH_DRIVES

    def enable(self) -> None:
        """Both drives on from the next request on."""
        self._enable = BOTH_DRIVES

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        """The named drives off from the next request on (the bridge then makes no torque
        with them)."""
        if vertical:
            self._enable &= ~VERTICAL_DRIVE
        if disk:
            self._enable &= ~DISK_DRIVE

    def faults(self) -> tuple[str, ...]:
        return self._faults

    @property
    def answering(self) -> bool:
        """The last read() brought the bridge's reply to the last cycle (False: it missed,
        the readings repeat the last ones received)."""
        return self.consecutive_missed_replies == 0 and self._session != 0

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None:
        if not self._session:  # the link is down until a handshake: nothing to send to
            if self._closed:
                raise BackendClosed(f"bridge {self.address}: closed")
            return
        self._sequence = (self._sequence + 1) % SEQUENCE_MODULUS
        datagram = Cycle(self._sequence, self._session, self._enable, vertical_torque_nm,
                         disk_torque_nm).pack()
        self._pending = True
        self._sent_wall_ns = time.time_ns()  # the kernel stamps replies in this clock
        self._sent_ns = time.perf_counter_ns()
        self.requests_sent += 1
        try:
            self._sock.send(datagram)
        except OSError:  # e.g. ICMP port unreachable from an earlier request: a dead bridge
            self.send_errors += 1

    def read(self) -> Measurement:
        if self._closed:
            raise BackendClosed(f"bridge {self.address}: closed")
        if self._pending:
            self._await_reply()
        m = self._meas
        (m.normal_force_n, m.tangential_force_n, m.vertical_angle_rad, m.vertical_speed_rad_s,
         m.disk_motor_angle_rad, m.disk_motor_speed_rad_s, m.disk_angle_rad,
         m.disk_speed_rad_s, m.specimen_temp_c, m.disk_temp_c, m.load_cell_temp_c) = self._last
        return m

    # --- RigBackend ------------------------------------------------------------------------
    @property
    def capabilities(self) -> frozenset[Capability]:
        """A link, real time, and a reset once a welcome said CAN_RESET."""
        return (_CAPABILITIES | {Capability.RESET}) if self.can_reset else _CAPABILITIES

    def open(self, rig: RigModel | RigConfig | None = None, seed: int | None = None, *,
             timeout_s: float = HELLO_TIMEOUT_S) -> None:
        """A new session (`handshake`): the rig restarted with `seed` if the bridge can
        reset, taken as it is otherwise."""
        if self._closed:
            raise BackendClosed(f"bridge {self.address}: closed, it opens no session")
        self.handshake(seed, timeout_s, rig=rig, require_reset=False)

    @property
    def unmeasured(self) -> str | None:
        """Until a cycle of the session is answered: the welcome's speeds are 0 (there is
        no count difference yet)."""
        return None if self.replies else NOT_MEASURED

    def fault_injection(self) -> FaultInjection:
        raise lacking(self, Capability.FAULT_INJECTION, NO_FAULT_INJECTION)

    def truth(self) -> dict[str, float | bool]:
        raise lacking(self, Capability.TRUTH, f"bridge {self.address}: a plant's hidden "
                      "state is the in-process simulation's, a bridge sends only readings")

    def close(self) -> None:
        """The socket closed (again: nothing); the link's counters stay readable."""
        self._closed = True
        self._session = 0
        self._pending = False
        self._sock.close()

    def link_stats(self) -> dict[str, object]:
        """The link's state and this session's counters, JSON-ready (`GET /api/rig`, a
        run's summary): round trips in ms over the last RTT_WINDOW replies."""
        n = min(self._rtt_n, RTT_WINDOW)
        if n:
            p50, p99 = np.percentile(self._rtts[:n], (50.0, 99.0)) * 1e3
            rtt = {"rtt_p50_ms": float(p50), "rtt_p99_ms": float(p99),
                   "rtt_max_ms": float(self._rtts[:n].max() * 1e3)}
        else:
            rtt = {"rtt_p50_ms": None, "rtt_p99_ms": None, "rtt_max_ms": None}
        return {"backend": self.kind, "address": self.address, "connected": self.connected,
                "answering": self.answering,
                "can_reset": self.can_reset, "sessions": self.sessions,
                "max_missed_periods": self.max_missed_periods,
                "reply_timeout_ms": self.reply_timeout_s * 1e3,
                "requests": self.requests_sent, "replies": self.replies,
                "missed_replies": self.missed_replies,
                "consecutive_missed_replies": self.consecutive_missed_replies,
                "max_consecutive_missed": self.max_consecutive_missed,
                "late_replies": self.late_replies, "stray_replies": self.stray_replies,
                "malformed_replies": self.malformed_replies, "send_errors": self.send_errors,
                "rtt_window": n, **rtt, "faults": list(self._faults)}

    def __enter__(self) -> UdpRigIO:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- replies --------------------------------------------------------------------------
    def _await_reply(self) -> None:
        """Take the reply to the last request, or count the period missed at the deadline."""
        perf = time.perf_counter_ns
        timeout_ns = int(self.reply_timeout_s * 1e9)
        grace_ns = min(int(REPLY_GRACE_PERIODS * self._period_s * 1e9), timeout_ns)
        deadline = max(self._sent_ns + timeout_ns, perf() + grace_ns)
        stamped = self._stamped
        recv = self._sock.recvmsg_into
        buffers = [self._buf]
        while True:
            try:
                n, ancillary, _, _ = recv(buffers, _ANCILLARY_BYTES)
            except BlockingIOError:
                remaining = deadline - perf()
                if remaining <= 0:
                    break
                if remaining > _POLL_SLACK_NS:
                    self._poller.poll((remaining - _POLL_SLACK_NS) // 1_000_000)
                continue
            except OSError:  # ICMP port unreachable: nobody listens, nothing will come
                break
            if self._accept(self._view[:n]):
                rtt_ns = perf() - self._sent_ns
                if stamped and ancillary:
                    sec, nsec = _STAMP.unpack_from(ancillary[0][2])
                    arrived = sec * 1_000_000_000 + nsec - self._sent_wall_ns
                    if 0 <= arrived <= rtt_ns:  # a wall clock that jumped is not used
                        rtt_ns = arrived
                rtt = self.last_round_trip_s = rtt_ns * 1e-9
                self._rtts[self._rtt_n % RTT_WINDOW] = rtt
                self._rtt_n += 1
                return
        self._miss()

    def _accept(self, data: memoryview) -> bool:
        """Whether `data` is the awaited reply (then taken); anything else is counted."""
        try:
            version, kind = header(data)
            if kind == READINGS and version == VERSION and len(data) == Readings.LAYOUT.size:
                sequence = int.from_bytes(data[8:12], "little")
                session = int.from_bytes(data[12:16], "little")
                if sequence != self._sequence or session != self._session:
                    if session == self._session and newer(self._sequence, sequence):
                        self.late_replies += 1
                    else:
                        self.stray_replies += 1
                    return False
            msg = decode(data)
        except ProtocolError as exc:
            self.malformed_replies += 1
            self._malformed = str(exc)
            return False
        if isinstance(msg, Readings):
            self._malformed = None
            r = msg.readings
            periods = r.bridge_periods - self._bridge_periods
            self._bridge_periods = r.bridge_periods
            self._take(r, periods if periods >= 1 else 1)
            self._pending = False
            self.replies += 1
            if self.consecutive_missed_replies or self._link_lost or self.refusal:
                self.consecutive_missed_replies = 0
                self._link_lost = False
                self.refusal = None
                self._update_faults()
            return True
        if msg.KIND == REFUSED and msg.sequence == self._sequence:
            self.refusal = msg.reason
            self._update_faults()
        else:  # a repeated welcome, an old refusal
            self.stray_replies += 1
        return False

    def _take(self, r: RawReadings, periods: int) -> None:
        """The readings of `r`, the speeds over the `periods` the bridge stepped since the
        last reading taken; the temperatures as sent (`decode` checked them)."""
        dt = self._period_s if periods == 1 else self._period_s * periods
        v_step, m_step, d_step = self._rad_per_count
        pv, pm, pd = self._counts
        v_angle, v_speed = angle_and_speed(r.vertical_motor_counts, pv, v_step, dt)
        m_angle, m_speed = angle_and_speed(r.disk_motor_counts, pm, m_step, dt)
        d_angle, d_speed = angle_and_speed(r.disk_counts, pd, d_step, dt)
        self._counts = (float(r.vertical_motor_counts), float(r.disk_motor_counts),
                        float(r.disk_counts))
        self._last = (r.normal_force_n, r.tangential_force_n, v_angle, v_speed, m_angle,
                      m_speed, d_angle, d_speed, r.specimen_temp_c, r.disk_temp_c,
                      r.load_cell_temp_c)
        self.drive_status = r.drive_status
        if r.faults != self._bridge_faults:
            self._bridge_faults = r.faults
            self._update_faults()

    def _miss(self) -> None:
        self._pending = False
        self.missed_replies += 1
        self.consecutive_missed_replies += 1
        if self.consecutive_missed_replies > self.max_consecutive_missed:
            self.max_consecutive_missed = self.consecutive_missed_replies
        if not self._link_lost and self.consecutive_missed_replies >= self.max_missed_periods:
            self._link_lost = True
            self._update_faults()

    def _update_faults(self) -> None:
        faults = []
        if self._down is not None:
            faults.append(f"bridge {self.address}: {self._down}")
        elif self._link_lost:
            why = ("" if self._malformed is None
                   else f" (the last reply was malformed: {self._malformed})")
            faults.append(f"bridge {self.address}: no reply for {self.max_missed_periods} "
                          f"periods{why}")
        faults += [f"bridge {self.address}: {name}" for name in
                   fault_names(self._bridge_faults)]
        if self.refusal is not None:
            faults.append(f"bridge {self.address} refused a request: {self.refusal}")
        self._faults = tuple(faults)

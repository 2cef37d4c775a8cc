"""The bridge protocol: one UDP datagram each way per control period (docs/udp-protocol.md).

Every datagram is little-endian, of a fixed size for its kind, and begins with the same
8-byte header in every version: the magic b"TRBO", the protocol version (u16) and the
kind (u16). So a peer can always tell which version it was sent, and the refusal
(`Refused`, whose layout is frozen too) can always be read.

- `Hello` (console -> bridge) opens a session: a session number of the console's choosing
  (random, not 0), the sequence the cycles continue from, and optionally a reset of a
  simulated rig with a seed; a newer session supersedes an older one;
- `Welcome` (bridge -> console) answers it: the rig's facts the console checks against
  its own (sampling period, encoder resolutions) and the current readings;
- `Cycle` (console -> bridge), one per period: the session, the sequence number, the
  drives' enable bits and the two torque commands;
- `Readings` (bridge -> console), the answer to a cycle: the session and sequence it
  answers, the raw readings taken after that cycle's period (encoder counts, the load
  cell's two channels in N, the three thermocouples in degC), the drives' status and
  fault bits, the bridge's count of periods;
- `Refused` (bridge -> console): a request the bridge will not serve, with its reason.

Values are raw, as a real bridge gives them: the console turns counts into angles and
speeds itself (`controller.rig_io.angle_and_speed`), the one definition of every backend.
Torques, forces and temperatures are float64: the console computes in double, and a
bridge that narrows them does so on its side. A thermocouple that is not fitted (or that a
bridge cannot read: open circuit, out of its range) is sent as NaN; any other temperature
must be a number from MIN_TEMP_C to MAX_TEMP_C, or the datagram is malformed.

Version 2 added the thermocouples to `Readings` and `Welcome`; version 1 had none.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import ClassVar

MAGIC = b"TRBO"
VERSION = 2
"""The protocol version this console and this bridge speak (2: with the thermocouples)."""

SEQUENCE_MODULUS = 2**32
"""Sequence numbers are u32 and wrap (after 99 days at 2 ms)."""

HEADER = struct.Struct("<4sHH")
"""magic, version, kind: the first 8 bytes of every datagram, in every version."""

# kinds
HELLO, WELCOME, CYCLE, READINGS, REFUSED = 1, 2, 3, 4, 5

# Hello.flags
HELLO_RESET = 1 << 0
"""Restart the simulated rig from its initial state, its noise seeded by `Hello.seed`."""

# Welcome.capabilities
CAN_RESET = 1 << 0
"""The bridge runs a simulated rig and honours HELLO_RESET (a real rig cannot)."""

# Cycle.drive_enable and Readings.drive_status
VERTICAL_DRIVE = 1 << 0
DISK_DRIVE = 1 << 1
BOTH_DRIVES = VERTICAL_DRIVE | DISK_DRIVE

# Readings.faults: what the bridge reports wrong; the names are the console's messages
FAULT_BITS: dict[int, str] = {
    1 << 0: "vertical drive fault",
    1 << 1: "disk drive fault",
    1 << 2: "load cell fault",
    1 << 3: "encoder fault",
}

REASON_BYTES = 64
"""The length of `Refused.reason` (UTF-8, NUL-padded)."""

MIN_TEMP_C = -273.15
"""The lowest temperature a reading may carry, degC: absolute zero."""
MAX_TEMP_C = 2000.0
"""The highest, degC: above the top of every standard thermocouple type (type B reads to
1820 degC, type K to 1372 degC), so a number beyond it is no reading but a broken one."""
TEMPERATURE_FIELDS = ("specimen_temp_c", "disk_temp_c", "load_cell_temp_c")
"""The thermocouples, in the order they are sent (`controller.rig_io.Measurement`'s names)."""


class ProtocolError(ValueError):
    """A datagram that is not a valid one of this protocol's kinds (the reason says why)."""


class VersionMismatch(ProtocolError):
    """A datagram of this protocol in a version this side does not speak."""

    def __init__(self, version: int, kind: int) -> None:
        self.version = version
        self.kind = kind
        super().__init__(f"protocol version {version}; this side speaks version {VERSION}")


def newer(sequence: int, than: int) -> bool:
    """Whether `sequence` comes after `than`, modulo the wrap (serial-number arithmetic)."""
    return 0 < (sequence - than) % SEQUENCE_MODULUS < SEQUENCE_MODULUS // 2


@dataclass(frozen=True, slots=True)
class RawReadings:
    """One sample as the bridge takes it: counts and newtons, nothing converted."""

    drive_status: int  # VERTICAL_DRIVE | DISK_DRIVE: the drives that are enabled
    faults: int  # FAULT_BITS
    bridge_periods: int  # periods the bridge has stepped since its start (or reset)
    vertical_motor_counts: int
    disk_motor_counts: int
    disk_counts: int
    normal_force_n: float
    tangential_force_n: float
    # thermocouples, degC; NaN: not fitted (or not readable)
    specimen_temp_c: float = math.nan
    disk_temp_c: float = math.nan
    load_cell_temp_c: float = math.nan


def check_temperatures(values: tuple[float, ...], kind: str) -> None:
    """ProtocolError unless each of the thermocouple `values` of a `kind` datagram is NaN
    (not fitted) or a temperature a thermocouple can read: a broken value is never taken
    for a reading."""
    for name, value in zip(TEMPERATURE_FIELDS, values, strict=True):
        if not (math.isnan(value) or MIN_TEMP_C <= value <= MAX_TEMP_C):
            raise ProtocolError(f"a {kind} datagram's {name} is {value!r}: a thermocouple "
                                f"reads NaN (not fitted) or {MIN_TEMP_C:g} to {MAX_TEMP_C:g} "
                                "degC")


@dataclass(frozen=True, slots=True)
class Hello:
    KIND: ClassVar[int] = HELLO
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<4sHHIIIIQ")  # 32 bytes
    sequence: int  # the cycles that follow carry sequence + 1, + 2, ...
    session: int  # the console's choice, not 0; a repeated hello carries the same
    flags: int = 0  # HELLO_RESET
    seed: int = 0  # the simulated rig's noise seed, with HELLO_RESET

    def pack(self) -> bytes:
        return self.LAYOUT.pack(MAGIC, VERSION, HELLO, self.sequence, self.session,
                                self.flags, 0, self.seed)


@dataclass(frozen=True, slots=True)
class Welcome:
    KIND: ClassVar[int] = WELCOME
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<4sHHIIII4dHHIQ3q5d")  # 136 bytes
    sequence: int  # the hello's
    session: int  # the hello's
    capabilities: int  # CAN_RESET
    period_s: float
    vertical_counts_per_rev: float
    disk_motor_counts_per_rev: float
    disk_counts_per_rev: float
    readings: RawReadings  # the current sample: the console's first reading

    def pack(self) -> bytes:
        r = self.readings
        return self.LAYOUT.pack(
            MAGIC, VERSION, WELCOME, self.sequence, self.session, self.capabilities, 0,
            self.period_s, self.vertical_counts_per_rev, self.disk_motor_counts_per_rev,
            self.disk_counts_per_rev, r.drive_status, r.faults, 0, r.bridge_periods,
            r.vertical_motor_counts, r.disk_motor_counts, r.disk_counts, r.normal_force_n,
            r.tangential_force_n, r.specimen_temp_c, r.disk_temp_c, r.load_cell_temp_c)


@dataclass(frozen=True, slots=True)
class Cycle:
    KIND: ClassVar[int] = CYCLE
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<4sHHIIII2d")  # 40 bytes
    sequence: int
    session: int
    drive_enable: int  # VERTICAL_DRIVE | DISK_DRIVE: a disabled drive makes no torque
    vertical_torque_nm: float
    disk_torque_nm: float

    def pack(self) -> bytes:
        return self.LAYOUT.pack(MAGIC, VERSION, CYCLE, self.sequence, self.session,
                                self.drive_enable, 0, self.vertical_torque_nm,
                                self.disk_torque_nm)


@dataclass(frozen=True, slots=True)
class Readings:
    KIND: ClassVar[int] = READINGS
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<4sHHIIHHIQ3q5d")  # 96 bytes
    sequence: int  # the cycle this answers
    session: int  # the cycle's
    readings: RawReadings  # taken at the end of that cycle's period

    def pack(self) -> bytes:
        r = self.readings
        return self.LAYOUT.pack(
            MAGIC, VERSION, READINGS, self.sequence, self.session, r.drive_status, r.faults,
            0, r.bridge_periods, r.vertical_motor_counts, r.disk_motor_counts, r.disk_counts,
            r.normal_force_n, r.tangential_force_n, r.specimen_temp_c, r.disk_temp_c,
            r.load_cell_temp_c)


@dataclass(frozen=True, slots=True)
class Refused:
    """Frozen in every version, so that a console of any version can read why."""

    KIND: ClassVar[int] = REFUSED
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f"<4sHHIHH{REASON_BYTES}s")  # 80 bytes
    sequence: int  # of the refused request (0 when it could not be read)
    min_version: int  # the versions the bridge speaks
    max_version: int
    reason: str
    version: int = VERSION  # the header's: the refusing bridge's own version

    def pack(self) -> bytes:
        reason = self.reason.encode()[:REASON_BYTES]
        while True:  # cut at a character's boundary
            try:
                reason.decode()
                break
            except UnicodeDecodeError:
                reason = reason[:-1]
        return self.LAYOUT.pack(MAGIC, self.version, REFUSED, self.sequence, self.min_version,
                                self.max_version, reason)


Message = Hello | Welcome | Cycle | Readings | Refused
_KINDS: dict[int, type] = {HELLO: Hello, WELCOME: Welcome, CYCLE: Cycle, READINGS: Readings,
                           REFUSED: Refused}
KIND_NAMES = {HELLO: "HELLO", WELCOME: "WELCOME", CYCLE: "CYCLE", READINGS: "READINGS",
              REFUSED: "REFUSED"}


def header(data: bytes | memoryview) -> tuple[int, int]:
    """(version, kind) of a datagram of this protocol; ProtocolError for anything else."""
    if len(data) < HEADER.size:
        raise ProtocolError(f"a datagram of {len(data)} bytes is shorter than the "
                            f"{HEADER.size}-byte header")
    magic, version, kind = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"not this protocol: magic {bytes(magic)!r}, expected {MAGIC!r}")
    return version, kind


def decode(data: bytes | memoryview) -> Message:
    """The message in `data`. Raises VersionMismatch for another version (a `Refused` is
    read whatever its version), ProtocolError for anything malformed (a temperature that
    is neither NaN nor one a thermocouple can read, too)."""
    version, kind = header(data)
    cls = _KINDS.get(kind)
    if cls is None and version == VERSION:
        raise ProtocolError(f"unknown kind {kind}")
    if kind != REFUSED and version != VERSION:
        raise VersionMismatch(version, kind)
    layout = cls.LAYOUT
    if len(data) != layout.size:
        raise ProtocolError(f"a {KIND_NAMES[kind]} datagram has {layout.size} bytes, "
                            f"got {len(data)}")
    f = layout.unpack_from(data)[3:]
    if cls is Hello:  # reserved fields (always 0 when sent) are not read
        return Hello(f[0], f[1], f[2], f[4])
    if cls is Welcome:
        check_temperatures(f[-3:], KIND_NAMES[kind])
        return Welcome(*f[:3], *f[4:8], RawReadings(f[8], f[9], *f[11:]))
    if cls is Cycle:
        return Cycle(*f[:3], *f[4:])
    if cls is Readings:
        check_temperatures(f[-3:], KIND_NAMES[kind])
        return Readings(f[0], f[1], RawReadings(f[2], f[3], *f[5:]))
    reason = f[3].rstrip(b"\0").decode(errors="replace")
    return Refused(*f[:3], reason, version=version)


def fault_names(bits: int) -> list[str]:
    """The faults set in `bits` (unknown bits named by their number)."""
    names = [name for bit, name in FAULT_BITS.items() if bits & bit]
    unknown = bits & ~sum(FAULT_BITS)
    names += [f"fault bit {i}" for i in range(16) if unknown & (1 << i)]
    return names

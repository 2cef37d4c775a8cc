"""The datagrams (server.bridge.protocol): fixed sizes, the documented offsets, round trips
(thermocouples and their NaN included), the refusal of another version (version 1 among
them) and of a temperature no thermocouple reads."""

from __future__ import annotations

import math
import re
import struct

import pytest

from tribo.server.bridge.protocol import (
    HEADER,
    MAGIC,
    MAX_TEMP_C,
    MIN_TEMP_C,
    REASON_BYTES,
    VERSION,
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
    newer,
)

RAW = RawReadings(drive_status=3, faults=0b0101, bridge_periods=2**40 + 7,
                  vertical_motor_counts=-123_456_789_012, disk_motor_counts=2**62,
                  disk_counts=-1, normal_force_n=199.875, tangential_force_n=-0.1,
                  specimen_temp_c=87.25, disk_temp_c=-12.5, load_cell_temp_c=23.125)
MESSAGES = [
    Hello(sequence=2**32 - 1, session=0xDEADBEEF, flags=1, seed=2**31 - 1),
    Welcome(sequence=5, session=9, capabilities=1, period_s=0.002,
            vertical_counts_per_rev=2e6, disk_motor_counts_per_rev=2e6,
            disk_counts_per_rev=5e6, readings=RAW),
    Cycle(sequence=17, session=9, drive_enable=2, vertical_torque_nm=-0.123456789,
          disk_torque_nm=1e-300),
    Readings(sequence=17, session=9, readings=RAW),
    Refused(sequence=17, min_version=1, max_version=1, reason="no session: say hello first"),
]
SIZES = {Hello: 32, Welcome: 136, Cycle: 40, Readings: 96, Refused: 80}
V1_WELCOME = struct.Struct("<4sHHIIII4dHHIQ3q2d")  # version 1's layouts: no thermocouples
V1_READINGS = struct.Struct("<4sHHIIHHIQ3q2d")


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_kind_round_trips_at_its_fixed_size(msg):
    data = msg.pack()
    assert len(data) == SIZES[type(msg)]
    assert data[:4] == MAGIC
    assert HEADER.unpack_from(data)[1:] == (VERSION, msg.KIND)
    assert decode(data) == msg


def test_the_cycle_and_readings_offsets_are_the_documented_ones():
    """docs/udp-protocol.md's tables, byte by byte (little-endian)."""
    c = Cycle(sequence=0x01020304, session=0x0A0B0C0D, drive_enable=3, vertical_torque_nm=1.5,
              disk_torque_nm=-2.25).pack()
    assert struct.unpack_from("<I", c, 8)[0] == 0x01020304
    assert c[8:12] == bytes([4, 3, 2, 1])  # little-endian
    assert struct.unpack_from("<I", c, 12)[0] == 0x0A0B0C0D
    assert struct.unpack_from("<I", c, 16)[0] == 3
    assert struct.unpack_from("<I", c, 20)[0] == 0  # reserved
    assert struct.unpack_from("<2d", c, 24) == (1.5, -2.25)
    r = Readings(sequence=7, session=8, readings=RAW).pack()
    assert struct.unpack_from("<IIHHI", r, 8) == (7, 8, 3, 0b0101, 0)
    assert struct.unpack_from("<Q", r, 24)[0] == 2**40 + 7
    assert struct.unpack_from("<3q", r, 32) == (-123_456_789_012, 2**62, -1)
    assert struct.unpack_from("<2d", r, 56) == (199.875, -0.1)
    assert struct.unpack_from("<3d", r, 72) == (87.25, -12.5, 23.125)
    assert len(r) == 96
    w = MESSAGES[1].pack()
    assert struct.unpack_from("<4d", w, 24) == (0.002, 2e6, 2e6, 5e6)
    assert struct.unpack_from("<Q3q2d", w, 64) == (2**40 + 7, -123_456_789_012, 2**62, -1,
                                                   199.875, -0.1)
    assert struct.unpack_from("<3d", w, 112) == (87.25, -12.5, 23.125)
    assert len(w) == 136
    assert HEADER.unpack_from(w)[1] == 2  # the version these layouts are


def _welcome(readings: RawReadings) -> Welcome:
    return Welcome(sequence=5, session=9, capabilities=1, period_s=0.002,
                   vertical_counts_per_rev=2e6, disk_motor_counts_per_rev=2e6,
                   disk_counts_per_rev=5e6, readings=readings)


@pytest.mark.parametrize("kind", [Readings, Welcome])
def test_a_thermocouple_not_fitted_crosses_as_nan(kind):
    """NaN is "no thermocouple": sent as NaN, read as NaN, the others untouched."""
    raw = RawReadings(3, 0, 1, 0, 0, 0, 0.0, 0.0, specimen_temp_c=math.nan,
                      disk_temp_c=41.5, load_cell_temp_c=math.nan)
    msg = Readings(17, 9, raw) if kind is Readings else _welcome(raw)
    got = decode(msg.pack()).readings
    assert math.isnan(got.specimen_temp_c) and math.isnan(got.load_cell_temp_c)
    assert got.disk_temp_c == 41.5
    # a rig without any (the default) sends three NaN
    bare = RawReadings(3, 0, 1, 0, 0, 0, 0.0, 0.0)
    data = (Readings(1, 1, bare) if kind is Readings else _welcome(bare)).pack()
    assert all(math.isnan(t) for t in struct.unpack_from("<3d", data, len(data) - 24))


@pytest.mark.parametrize("kind", [Readings, Welcome])
@pytest.mark.parametrize("field", ["specimen_temp_c", "disk_temp_c", "load_cell_temp_c"])
@pytest.mark.parametrize("value", [math.inf, -math.inf, MIN_TEMP_C - 0.01, MAX_TEMP_C + 0.5,
                                   1e300])
def test_a_temperature_no_thermocouple_reads_is_malformed(kind, field, value):
    raw = RawReadings(3, 0, 1, 0, 0, 0, 0.0, 0.0, **{field: value})
    msg = Readings(17, 9, raw) if kind is Readings else _welcome(raw)
    name = "READINGS" if kind is Readings else "WELCOME"
    with pytest.raises(ProtocolError, match=re.escape(
            f"a {name} datagram's {field} is {value!r}: a thermocouple reads NaN (not "
            "fitted) or -273.15 to 2000 degC")):
        decode(msg.pack())


def test_the_temperature_range_ends_are_readings():
    raw = RawReadings(3, 0, 1, 0, 0, 0, 0.0, 0.0, MIN_TEMP_C, MAX_TEMP_C, -0.0)
    got = decode(Readings(1, 1, raw).pack()).readings
    assert (got.specimen_temp_c, got.disk_temp_c, got.load_cell_temp_c) == (
        -273.15, 2000.0, 0.0)


def _with_version(data: bytes, version: int) -> bytes:
    return data[:4] + struct.pack("<H", version) + data[6:]


@pytest.mark.parametrize("msg", MESSAGES[:4], ids=lambda m: type(m).__name__)
@pytest.mark.parametrize("version", [1, 3])
def test_another_version_is_refused_naming_it(msg, version):
    assert VERSION == 2
    with pytest.raises(VersionMismatch, match=f"protocol version {version}; this side speaks "
                       "version 2") as info:
        decode(_with_version(msg.pack(), version))
    assert info.value.version == version


@pytest.mark.parametrize("layout, kind", [(V1_READINGS, 4), (V1_WELCOME, 2)],
                         ids=["READINGS", "WELCOME"])
def test_a_version_1_datagram_in_its_own_layout_is_refused_naming_version_1(layout, kind):
    """A version-1 peer's datagram, at version 1's size (72 or 112 bytes, no thermocouples):
    the version is named, not a size that does not fit."""
    fields = len(layout.unpack(bytes(layout.size))) - 3  # after magic, version, kind
    data = layout.pack(MAGIC, 1, kind, *[0] * fields)
    with pytest.raises(VersionMismatch, match="protocol version 1; this side speaks "
                       "version 2") as info:
        decode(data)
    assert (info.value.version, info.value.kind) == (1, kind)


def test_a_refusal_is_read_whatever_its_version():
    data = Refused(3, 2, 4, "this bridge speaks protocol version 4, not 1", version=4).pack()
    msg = decode(data)
    assert isinstance(msg, Refused)
    assert (msg.version, msg.min_version, msg.max_version) == (4, 2, 4)
    assert msg.reason == "this bridge speaks protocol version 4, not 1"


@pytest.mark.parametrize("data, reason", [
    (b"TRB", "shorter than the 8-byte header"),
    (b"XXXX" + bytes(28), "not this protocol"),
    (Cycle(1, 1, 3, 0.0, 0.0).pack()[:-1], "a CYCLE datagram has 40 bytes, got 39"),
    (Readings(1, 1, RAW).pack() + b"\0", "a READINGS datagram has 96 bytes, got 97"),
    (Readings(1, 1, RAW).pack()[:72], "a READINGS datagram has 96 bytes, got 72"),
    (MAGIC + struct.pack("<HH", VERSION, 99) + bytes(24), "unknown kind 99"),
])
def test_malformed_datagrams_are_refused_with_the_reason(data, reason):
    with pytest.raises(ProtocolError, match=reason):
        decode(data)


def test_a_reason_is_cut_to_its_field_at_a_character_boundary():
    msg = decode(Refused(1, 1, 1, "é" * 40).pack())
    assert msg.reason == "é" * (REASON_BYTES // 2)
    odd = decode(Refused(1, 1, 1, "x" + "é" * 40).pack())
    assert odd.reason == "x" + "é" * ((REASON_BYTES - 1) // 2)


def test_sequence_order_survives_the_wrap():
    assert newer(1, 0) and newer(0, 2**32 - 1) and newer(5, 2**32 - 5)
    assert not newer(0, 0) and not newer(0, 1) and not newer(2**32 - 1, 0)


def test_fault_bits_have_names():
    assert fault_names(0) == []
    assert fault_names(0b0101) == ["vertical drive fault", "load cell fault"]
    assert fault_names(1 << 9) == ["fault bit 9"]

"""The trace: one row per sampling period, its columns defined once.

Every consumer takes the columns from here: the engine builds its rows in this order (its
row's layout is checked against them when it is imported, `check_row_layout`), the sample
ring and the store keep them, the CSV writers print them with these decimals, the live
stream names them, and the dashboard gets names, units and decimals from the API. Every
value is measured or commanded, none is the simulation's hidden truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class TraceColumn:
    """One column: its name (unit as suffix), unit, printed decimals and meaning."""

    name: str
    unit: str
    decimals: int
    description: str

    def as_dict(self) -> dict[str, str | int]:
        return asdict(self)


COLUMNS: tuple[TraceColumn, ...] = (
    TraceColumn("t_s", "s", 4, "time since the run started (the sample counter times T; 4 "
                "decimals: the shortest sampling period is 0.1 ms)"),
    TraceColumn("step", "", 0, "index of the recipe step whose references are in force on "
                "this row (the safe stop is the index after the last step; -1 while idle)"),
    TraceColumn("normal_force_n", "N", 3, "normal force measured by the load cell"),
    TraceColumn("normal_force_ref_n", "N", 3, "normal force reference"),
    TraceColumn("tangential_force_n", "N", 3, "tangential (friction) force measured by the "
                "load cell"),
    TraceColumn("friction_coefficient", "", 5, "tangential over normal force; empty (nan) "
                "below 5 N of normal force"),
    TraceColumn("disk_speed_rpm", "rpm", 4, "disk speed from the disk-side encoder"),
    TraceColumn("disk_speed_ref_rpm", "rpm", 4, "disk speed reference (before the prefilter)"),
    TraceColumn("disk_angle_deg", "deg", 4, "disk angle from the disk-side encoder, 0-360"),
    TraceColumn("vertical_speed_rpm", "rpm", 3, "vertical motor speed from its encoder"),
    TraceColumn("carrier_position_mm", "mm", 6, "carrier travel below its start position "
                "(vertical motor encoder through the spindle ratio)"),
    TraceColumn("vertical_speed_ref_rpm", "rpm", 3, "vertical motor speed reference applied "
                "(force controller output, or the speed-mode reference)"),
    TraceColumn("vertical_torque_ref_nm", "N m", 5, "vertical motor torque command"),
    TraceColumn("disk_torque_ref_nm", "N m", 5, "disk motor torque command"),
    # appended later: a run stored before has only the columns above (readers give nan)
    TraceColumn("sliding_speed_m_s", "m/s", 5, "sliding speed at the wear track: the disk "
                "encoder's speed times the track radius"),
    TraceColumn("sliding_distance_m", "m", 4, "sliding distance since the run started: the "
                "disk encoder's angle increments times the track radius"),
    TraceColumn("specimen_temp_c", "degC", 3, "specimen thermocouple; empty (nan) without "
                "one"),
    TraceColumn("disk_temp_c", "degC", 3, "disk thermocouple; empty (nan) without one"),
    TraceColumn("load_cell_temp_c", "degC", 3, "load-cell thermocouple; empty (nan) without "
                "one"),
)

TEMPERATURE_COLUMNS: tuple[str, ...] = tuple(c.name for c in COLUMNS if c.unit == "degC")
"""The thermocouples' columns (specimen, disk, load cell)."""

FIRST_TRACE_COLUMNS = 14
"""The columns every stored run has: runs recorded before the sliding and temperature
columns were appended have only these."""

TRACE_COLUMNS: tuple[str, ...] = tuple(c.name for c in COLUMNS)
"""The column names, in row order."""

MIN_FORCE_FOR_MU_N = 5.0
"""Below this normal force F_t/F_v is noise over noise: friction_coefficient is nan."""


class TraceLayoutError(RuntimeError):
    """A producer's row is not laid out as COLUMNS: its module must not load, or every row it
    gives would put values under the wrong names."""


def check_row_layout(names: Sequence[str], producer: str) -> tuple[str, ...]:
    """`names` (a producer's row, value by value) as a tuple when they are TRACE_COLUMNS in
    order, else a TraceLayoutError naming the first place they differ: a producer declares
    its row next to the code that builds it and calls this when it is imported, so that a
    column added, removed or moved here stops it from loading until it follows."""
    names = tuple(names)
    for i, (got, want) in enumerate(zip(names, TRACE_COLUMNS, strict=False)):
        if got != want:
            raise TraceLayoutError(
                f"{producer}: value {i} of its row is {got!r} where COLUMNS "
                f"(controller/trace.py) has {want!r}: a row gives COLUMNS' values in "
                "COLUMNS' order")
    if len(names) != len(TRACE_COLUMNS):
        more = len(names) > len(TRACE_COLUMNS)
        odd = names[len(TRACE_COLUMNS):] if more else TRACE_COLUMNS[len(names):]
        raise TraceLayoutError(
            f"{producer}: its row has {len(names)} values, COLUMNS (controller/trace.py) "
            f"{len(TRACE_COLUMNS)} ({'extra' if more else 'missing'}: {', '.join(odd)}): a "
            "row gives COLUMNS' values in COLUMNS' order")
    return names

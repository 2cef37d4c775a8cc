"""Unit conversions, defined once for the whole project.

Everything inside the controller runs in SI units (rad, rad/s, m, N, N m, s); names at the
edges (recipes, trace columns, the API) carry their unit as a suffix (`_rpm`, `_mm`,
`_deg`). These factors are the only place where one becomes the other.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi

RPM_TO_RAD_S = TWO_PI / 60.0
"""rad/s per rpm (one revolution per minute)."""
RAD_S_TO_RPM = 60.0 / TWO_PI
"""rpm per rad/s."""

RAD_TO_DEG = 180.0 / math.pi

MM_PER_M = 1e3
M_PER_MM = 1e-3
UM_PER_M = 1e6
M_PER_UM = 1e-6
MM_PER_UM = 1e-3

S_PER_MIN = 60.0
MS_PER_S = 1e3

_SUFFIX_UNITS: tuple[tuple[str, str], ...] = (
    ("_mm3_per_n_m", "mm^3/(N m)"), ("_j_per_k", "J/K"), ("_n_per_k", "N/K"),
    ("_um_per_k", "um/K"), ("_per_k", "1/K"), ("_rise_k", "K"), ("_temp_c", "degC"),
    ("_noise_c", "degC"), ("_temperature_c", "degC"), ("_mm2", "mm^2"), ("_mm3", "mm^3"),
    ("_nm_s_per_rad", "N m s/rad"), ("_n_per_m", "N/m"), ("_rad_per_mm", "rad/mm"),
    ("_rad_per_m", "rad/m"), ("_s_per_m", "s/m"), ("_per_m", "1/m"), ("_kgm2", "kg m^2"),
    ("_mm_s", "mm/s"),
    ("_m_s", "m/s"),
    ("_rad_s", "rad/s"), ("_rpm", "rpm"), ("_hz", "Hz"), ("_nm", "N m"), ("_mm", "mm"),
    ("_um", "um"), ("_deg", "deg"), ("_rad", "rad"), ("_pct", "%"), ("_n", "N"), ("_s", "s"),
    ("_m", "m"),
)


def unit_of(name: str) -> str:
    """The unit a public name carries as its suffix ('' when it has none): force_n -> N."""
    if name == "rpm":
        return "rpm"
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix) or (len(suffix) > 4 and name == suffix[1:]):  # temperature_c
            return unit
    return ""

"""The disk's true surface height over one revolution (hidden from the controllers)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from tribo.controller.sim.truth import ProfileHarmonic
from tribo.controller.units import M_PER_UM, TWO_PI

TABLE_POINTS = 8192


@lru_cache(maxsize=16)
def _tables(terms: tuple[tuple[float, float, float], ...]) -> tuple[np.ndarray, ...]:
    """Height, slope and curvature tables, built once per profile: a new run on the same
    rig must not spend a control period building them (read-only, shared by all plants)."""
    # two extra points: the wrap, and a guard for a modulo that rounds up to the end
    theta = TWO_PI * np.arange(TABLE_POINTS + 2) / TABLE_POINTS
    z, dz, ddz = (np.zeros_like(theta) for _ in range(3))
    for k, a, phi in terms:
        s = a * np.sin(k * theta + phi)
        z += s
        dz += a * k * np.cos(k * theta + phi)
        ddz -= s * k * k
    for table in (z, dz, ddz):
        table.flags.writeable = False
    return z, dz, ddz


class DiskSurface:
    """Sum of harmonics of the disk angle; height in metres, positive towards the specimen.

    The plant reads it through tables with linear interpolation (8192 points: error below
    1e-11 m for the reference profile), at a fraction of the cost of the harmonic sum.
    """

    __slots__ = ("_terms", "_z", "_dz", "_ddz", "_scale")

    def __init__(self, harmonics: list[ProfileHarmonic]) -> None:
        self._terms = tuple(
            (float(h.harmonic), h.amplitude_um * M_PER_UM, h.phase_rad)
            for h in harmonics
            if h.amplitude_um > 0.0
        )
        self._z, self._dz, self._ddz = _tables(self._terms)
        self._scale = TABLE_POINTS / TWO_PI

    @property
    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Height, slope and curvature tables and the angle scale, for `surface_at`."""
        return self._z, self._dz, self._ddz, self._scale

    def lookup(self, disk_angle_rad: float) -> tuple[float, float, float]:
        return surface_at(self._z, self._dz, self._ddz, self._scale, disk_angle_rad)

    def derivatives(self, disk_angle_rad: float) -> tuple[float, float, float]:
        """Exact height, slope and curvature from the harmonics."""
        z = dz = ddz = 0.0
        for k, a, phi in self._terms:
            arg = k * disk_angle_rad + phi
            s = a * math.sin(arg)
            z += s
            dz += a * k * math.cos(arg)
            ddz -= s * k * k
        return z, dz, ddz

    def height_and_slope(self, disk_angle_rad: float) -> tuple[float, float]:
        """Exact height (m) and its derivative with respect to the disk angle (m/rad)."""
        z, dz, _ = self.derivatives(disk_angle_rad)
        return z, dz

    def peak_to_peak_m(self, points: int = 3600) -> float:
        heights = [self.height_and_slope(TWO_PI * i / points)[0] for i in range(points)]
        return max(heights) - min(heights)


@njit(cache=True)
def surface_at(
    z: np.ndarray, dz: np.ndarray, ddz: np.ndarray, scale: float, disk_angle_rad: float
) -> tuple[float, float, float]:
    """Interpolated height (m), slope (m/rad) and curvature (m/rad^2), wrapped to a turn.

    The plant reads it once per period and expands it to second order over the period's
    sub-steps (third-order error: ~1e-10 m at 330 rpm for the reference profile).
    """
    n = z.shape[0] - 2
    x = (disk_angle_rad * scale) % n
    i = int(x)
    f = x - i
    return (z[i] + f * (z[i + 1] - z[i]), dz[i] + f * (dz[i + 1] - dz[i]),
            ddz[i] + f * (ddz[i + 1] - ddz[i]))

"""The disk's true surface height over one revolution (hidden from the controllers)."""

from __future__ import annotations

import math

from controller.config import ProfileHarmonic

TABLE_POINTS = 8192


class DiskSurface:
    """Sum of harmonics of the disk angle; height in metres, positive towards the specimen.

    The plant reads it through a table with linear interpolation (8192 points: error below
    1e-11 m for the reference profile), several times per period, at a fraction of the cost
    of summing the harmonics each time.
    """

    __slots__ = ("_terms", "_z", "_dz", "_scale")

    def __init__(self, harmonics: list[ProfileHarmonic]) -> None:
        self._terms = tuple(
            (float(h.harmonic), h.amplitude_um * 1e-6, h.phase_rad)
            for h in harmonics
            if h.amplitude_um > 0.0
        )
        pts = [self.height_and_slope(2 * math.pi * i / TABLE_POINTS) for i in range(TABLE_POINTS)]
        pts += pts[:2]  # wrap, and a guard for a modulo that rounds up to TABLE_POINTS
        self._z = [p[0] for p in pts]
        self._dz = [p[1] for p in pts]
        self._scale = TABLE_POINTS / (2 * math.pi)

    def lookup(self, disk_angle_rad: float) -> tuple[float, float]:
        """Interpolated height (m) and slope (m/rad) at any angle, wrapped to one turn."""
        x = (disk_angle_rad * self._scale) % TABLE_POINTS
        i = int(x)
        f = x - i
        z = self._z
        dz = self._dz
        return z[i] + f * (z[i + 1] - z[i]), dz[i] + f * (dz[i + 1] - dz[i])

    def height_and_slope(self, disk_angle_rad: float) -> tuple[float, float]:
        """Height (m) and its derivative with respect to the disk angle (m/rad)."""
        z = 0.0
        dz = 0.0
        for k, a, phi in self._terms:
            arg = k * disk_angle_rad + phi
            z += a * math.sin(arg)
            dz += a * k * math.cos(arg)
        return z, dz

    def peak_to_peak_m(self, points: int = 3600) -> float:
        heights = [self.height_and_slope(2 * math.pi * i / points)[0] for i in range(points)]
        return max(heights) - min(heights)

"""Disk-unevenness feedforward, eq. (1): w_RFF = (d alpha_v / d alpha_d) * w_d.

Built only from a profile the rig recorded (vertical motor angle against disk angle under
force control at low disk speed), never from the simulation's true surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tribo.controller.units import TWO_PI, UM_PER_M


@dataclass(frozen=True)
class DiskProfile:
    """A recorded disk profile: vertical motor angle at each disk angle bin over one turn."""

    disk_angle_deg: tuple[float, ...]
    vertical_angle_rad: tuple[float, ...]
    spindle_ratio_rad_per_m: float

    @property
    def surface_height_um(self) -> tuple[float, ...]:
        """Height estimate: the carrier stands higher (less travel) where the surface is."""
        mean = sum(self.vertical_angle_rad) / len(self.vertical_angle_rad)
        k = UM_PER_M / self.spindle_ratio_rad_per_m
        return tuple(-(a - mean) * k for a in self.vertical_angle_rad)

    def as_dict(self) -> dict:
        return {
            "disk_angle_deg": list(self.disk_angle_deg),
            "vertical_angle_rad": list(self.vertical_angle_rad),
            "surface_height_um": list(self.surface_height_um),
            "spindle_ratio_rad_per_m": self.spindle_ratio_rad_per_m,
        }

    @classmethod
    def from_dict(cls, data: dict) -> DiskProfile:
        return cls(
            tuple(float(x) for x in data["disk_angle_deg"]),
            tuple(float(x) for x in data["vertical_angle_rad"]),
            float(data["spindle_ratio_rad_per_m"]),
        )

    @classmethod
    def from_samples(
        cls,
        disk_angle_rad: list[float],
        vertical_angle_rad: list[float],
        spindle_ratio_rad_per_m: float,
        bins: int = 360,
    ) -> DiskProfile:
        """Average the samples into angle bins over one turn (a partial turn is refused)."""
        a = np.mod(np.asarray(disk_angle_rad), TWO_PI)
        v = np.asarray(vertical_angle_rad)
        idx = np.minimum((a / TWO_PI * bins).astype(int), bins - 1)
        counts = np.bincount(idx, minlength=bins)
        if np.any(counts == 0):
            missing = int(np.sum(counts == 0))
            raise ValueError(f"profile recording covers the disk only partly ({missing} of "
                             f"{bins} angle bins empty): record at least one full revolution")
        sums = np.bincount(idx, weights=v, minlength=bins)
        centres = (np.arange(bins) + 0.5) * 360.0 / bins
        return cls(tuple(centres.tolist()), tuple((sums / counts).tolist()),
                   spindle_ratio_rad_per_m)


class DiskFeedforward:
    """Look-up table of the smoothed profile's gradient, read ahead by the speed-loop lag.

    The recorded profile is smoothed by a least-squares Fourier series (it is periodic in
    the disk angle), differentiated analytically into a table of d alpha_v / d alpha_d, and
    read at the disk angle projected T_ew ahead, as the paper prescribes (Sec. 3.1).
    """

    __slots__ = ("_table", "_scale", "_size", "_lead_s")

    def __init__(
        self,
        profile: DiskProfile,
        lead_time_s: float,
        harmonics: int = 16,
        table_points: int = 3600,
    ) -> None:
        theta = np.radians(np.asarray(profile.disk_angle_deg))
        y = np.asarray(profile.vertical_angle_rad)
        n = min(harmonics, (len(theta) - 1) // 2)
        ks = np.arange(1, n + 1)
        cosines = [np.cos(k * theta) for k in ks]
        sines = [np.sin(k * theta) for k in ks]
        basis = np.column_stack([np.ones_like(theta), *cosines, *sines])
        coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
        a, b = coef[1 : n + 1], coef[n + 1 :]
        grid = np.arange(table_points) * TWO_PI / table_points
        slope = (-a * ks) @ np.sin(np.outer(ks, grid)) + (b * ks) @ np.cos(np.outer(ks, grid))
        self._table = slope.tolist()
        self._size = table_points
        self._scale = table_points / TWO_PI
        self._lead_s = lead_time_s

    def speed_ref_rad_s(self, disk_angle_rad: float, disk_speed_rad_s: float) -> float:
        ahead = disk_angle_rad + disk_speed_rad_s * self._lead_s
        i = int((ahead * self._scale) % self._size) % self._size
        return self._table[i] * disk_speed_rad_s

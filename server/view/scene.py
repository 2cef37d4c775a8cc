"""The rig's 3D scene, what is drawn and how (`server.view.rig_view` draws it with viser):
the parts' sizes in metres, the force arrow's scale and colours, the vertical scale that
keeps the travel visible, the meshes (the wear track's ring, the arrow's cone), and the
numbers as the scene is sent them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from tribo.controller.sim.rig_file import RigConfig

FORCE_SCALE_M_PER_N = 0.01 / 20.0
"""Length of the normal force arrow: 1 cm per 20 N."""
FORCE_ERROR_OK_N = 5.0
"""Force error (|measured - reference|) up to which the arrow is green."""
FORCE_ERROR_BAD_N = 50.0
"""Force error from which the arrow is red (yellow half way)."""
MIN_ARROW_FORCE_N = 0.5
"""Below this the arrow is hidden (no load)."""

VERTICAL_SCALES = (500.0, 200.0, 100.0, 50.0, 20.0, 10.0, 5.0, 2.0, 1.0)
"""Scene metres per metre of vertical travel the view chooses from."""
DEFAULT_VERTICAL_SCALE = 200.0
"""50 µm of travel = 1 cm in the scene."""
DESIGN_FORCE_N = 500.0
"""Force whose compliance the automatic vertical scale fits into the link."""
MAX_GAP_DISPLAY_M = 0.15
"""The automatic scale keeps the scaled start gap below this."""

GREEN = (40, 180, 70)
YELLOW = (240, 200, 30)
RED = (220, 40, 40)

# geometry (m)
DISK_THICKNESS = 0.015
TRACK_WIDTH = 0.008
PIN_RADIUS = 0.004
PIN_LENGTH = 0.025
HOLDER = (0.036, 0.036, 0.012)
LINK_LENGTH = 0.04
CARRIER = (0.07, 0.06, 0.04)
SPRING_RADIUS = 0.022
SPRING = (0.014, 0.0015)  # width (tangential), thickness (radial); height = link length
ARROW_OFFSET_Y = -0.055
ARROW_SHAFT_RADIUS = 0.003
ARROW_HEAD_RADIUS = 0.008
ARROW_HEAD_LENGTH = 0.015
STACK_M = PIN_LENGTH + HOLDER[2] + LINK_LENGTH + CARRIER[2] / 2
"""Pin tip to carrier centre, unloaded."""


def quantised(x: float) -> float:
    """Scene lengths are sent to 0.01 mm: finer changes are invisible and cost messages."""
    return round(x, 5)


def finite(value: Any, default: float = 0.0) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def _lerp(a: tuple[int, int, int], b: tuple[int, int, int], t: float) -> tuple[int, int, int]:
    return tuple(int(round(x + (y - x) * t)) for x, y in zip(a, b, strict=True))  # type: ignore


def force_error_color(error_n: float) -> tuple[int, int, int]:
    """Green up to 5 N of force error, yellow at 27.5 N, red from 50 N."""
    e = abs(finite(error_n))
    if e <= FORCE_ERROR_OK_N:
        return GREEN
    t = min(1.0, (e - FORCE_ERROR_OK_N) / (FORCE_ERROR_BAD_N - FORCE_ERROR_OK_N))
    return _lerp(GREEN, YELLOW, 2 * t) if t < 0.5 else _lerp(YELLOW, RED, 2 * t - 1)


def auto_vertical_scale(rig: RigConfig) -> float:
    """The largest scale (≤ ×200) that keeps the start gap within 15 cm and the compliance
    at 500 N within 80 % of the link: ×200 on the reference rig, ×5 with the leaf springs
    (whose 5 mm at 500 N would otherwise not fit)."""
    gap_m = max(rig.vertical.initial_gap_mm, rig.vertical.lift_height_mm) * 1e-3
    compliance_m = DESIGN_FORCE_N / rig.effective_stiffness_n_per_m
    for s in VERTICAL_SCALES:
        if s > DEFAULT_VERTICAL_SCALE:
            continue
        if gap_m * s <= MAX_GAP_DISPLAY_M and compliance_m * s <= 0.8 * LINK_LENGTH:
            return s
    return VERTICAL_SCALES[-1]


def scale_text(scale: float) -> str:
    real_um = 0.01 / scale * 1e6
    real = f"{real_um:g} µm" if real_um < 1000 else f"{real_um / 1000:g} mm"
    return f"vertical ×{scale:g}: {real} = 1 cm"


def z_quaternion(angle_deg: float) -> tuple[float, float, float, float]:
    half = math.radians(angle_deg) / 2
    return (math.cos(half), 0.0, 0.0, math.sin(half))


def annulus(r_in: float, r_out: float, n: int = 128) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(a), np.sin(a)
    verts = np.concatenate([np.stack([r_in * c, r_in * s, np.zeros(n)], 1),
                            np.stack([r_out * c, r_out * s, np.zeros(n)], 1)]).astype(np.float32)
    i = np.arange(n)
    j = (i + 1) % n
    faces = np.concatenate([np.stack([i, n + i, n + j], 1), np.stack([i, n + j, j], 1)])
    return verts, faces.astype(np.uint32)


def unit_cone(n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Apex at the origin, base of radius 1 at z = 1 (scale it to (r, r, length))."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.ones(n)], 1)
    verts = np.concatenate([[[0.0, 0.0, 0.0]], ring, [[0.0, 0.0, 1.0]]]).astype(np.float32)
    i = np.arange(n) + 1
    j = (np.arange(n) + 1) % n + 1
    side = np.stack([np.zeros(n, int), j, i], 1)
    base = np.stack([np.full(n, n + 1), i, j], 1)
    return verts, np.concatenate([side, base]).astype(np.uint32)


@dataclass(frozen=True)
class ForceArrow:
    """The normal force arrow: `frame` sits at the arrow's tip (on the disk surface),
    `head` is the cone (apex at the frame, scale (r, r, length)), `shaft` the cylinder
    above it (height = shaft length). Total length = head.scale[2] + shaft.height."""

    frame: viser.FrameHandle
    shaft: viser.CylinderHandle
    head: viser.MeshHandle

    @property
    def length_m(self) -> float:
        if not self.frame.visible:
            return 0.0
        return float(self.head.scale[2]) + float(self.shaft.height)  # type: ignore[index]

    @property
    def color(self) -> tuple[int, int, int]:
        return tuple(self.shaft.color)  # type: ignore[return-value]

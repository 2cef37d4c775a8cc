"""The LuGre bristle of a dynamic friction pair (normalised form), compiled for the plant.

The pad's friction is the mean deflection z of elastic bristles (Canudas de Wit, Olsson,
Astrom and Lischinsky, 1995), per unit normal force:

    dz/dt = v - sigma0 |v| z / g(v),    mu = sigma0 z + sigma1 dz/dt + mu_v v,

with g(v) > 0 the Stribeck curve without its viscous part. At a constant speed z settles
at z_ss = sign(v) g(v) / sigma0, so mu settles on the Stribeck curve; at rest z holds, and
a small motion deflects the bristles elastically (presliding) before the pad slides.

The equation is stiff at speed: its rate a = sigma0 |v| / g(v) is 1.4e5 1/s at 1 m/s on
the default pair, and an explicit step of 0.25 ms would explode. For a speed held over a
step its solution is exact, z(t + h) = z_ss + (z - z_ss) exp(-a h), which is stable at any
step and speed.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def bristle_update(z: float, speed_m_s: float, g: float, sigma0_per_m: float,
                   step_s: float) -> float:
    """z after `step_s` at a held sliding speed: the exact solution, so never unstable."""
    if speed_m_s == 0.0:
        return z
    z_ss = math.copysign(g / sigma0_per_m, speed_m_s)
    return z_ss + (z - z_ss) * math.exp(-sigma0_per_m * abs(speed_m_s) / g * step_s)


@njit(cache=True)
def bristle_slope(z: float, speed_m_s: float, g: float, sigma0_per_m: float) -> float:
    """dz/dx, the bristle's deflection per displacement of the track (1 at rest, 0 when
    sliding in the steady state), clipped to [0, 2]: the stiffness sigma0 F_n dz/dx that the
    plant treats implicitly, so the contact's stiff spring never limits its step."""
    if speed_m_s == 0.0:
        return 1.0
    slope = 1.0 - sigma0_per_m * z * math.copysign(1.0, speed_m_s) / g
    return min(max(slope, 0.0), 2.0)

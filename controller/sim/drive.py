"""One servo drive sub-step: torque loop lag, torque limit, inertia, friction that sticks.

Both axes of the rig are this drive with different parameters and loads. It is compiled
(numba) because the plant calls it several times per 2 ms period and a pure-Python call
there alone would cost more than the whole period's budget at 100x real time.
"""

from __future__ import annotations

import math

from numba import njit


def lag_coefficients(torque_lag_s: float, step_s: float) -> tuple[float, float]:
    """Exact first-order-lag update over a step: decay, and the factor of the mean output."""
    decay = math.exp(-step_s / torque_lag_s)
    return decay, torque_lag_s / step_s * (1.0 - decay)


@njit(cache=True)
def drive_substep(
    torque: float,
    torque_ref: float,
    speed: float,
    angle: float,
    load_torque: float,
    coulomb: float,
    inertia: float,
    viscous: float,
    decay: float,
    mean_factor: float,
    h: float,
) -> tuple[float, float, float, float]:
    """Advance one sub-step; returns (torque, speed, angle, stuck_torque).

    The torque loop is a first-order lag integrated exactly for the held reference, and
    its mean over the sub-step drives the inertia. The load is the caller's value at the
    sub-step's midpoint, and the position update is trapezoidal: a position-Verlet step,
    second order. Coulomb friction is a true stick-slip model: at rest the drive stays
    stuck while the net torque is within the friction limit (stuck_torque is what the
    friction holds), and a speed that would cross zero stops at zero instead of chattering.
    """
    mean_torque = torque_ref + (torque - torque_ref) * mean_factor
    new_torque = torque_ref + (torque - torque_ref) * decay
    drive = mean_torque - load_torque - viscous * speed
    if speed == 0.0:
        if -coulomb <= drive <= coulomb:
            return new_torque, 0.0, angle, drive
        new_speed = h * (drive - math.copysign(coulomb, drive)) / inertia
        return new_torque, new_speed, angle + 0.5 * new_speed * h, 0.0
    new_speed = speed + h * (drive - math.copysign(coulomb, speed)) / inertia
    if new_speed * speed < 0.0:
        # the speed reaches zero within the sub-step, after t0
        t0 = h * speed / (speed - new_speed)
        travelled = 0.5 * speed * t0
        if -coulomb <= drive <= coulomb:
            return new_torque, 0.0, angle + travelled, drive
        # a net torque beyond the friction reverses the drive for the rest of the sub-step
        rest = h - t0
        reversed_speed = rest * (drive - math.copysign(coulomb, drive)) / inertia
        return new_torque, reversed_speed, angle + travelled + 0.5 * reversed_speed * rest, 0.0
    return new_torque, new_speed, angle + 0.5 * (speed + new_speed) * h, 0.0

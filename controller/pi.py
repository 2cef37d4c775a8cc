"""Discrete PI controller with a torque limit and conditional-integration anti-windup."""

from __future__ import annotations


class DiscretePI:
    """u[k] = K e[k] + I[k] + extra, I integrating K T / T_i e.

    The integrator holds whenever the output sits at the limit and the error would drive it
    further (conditional integration), so a long saturation during touchdown or a force
    step leaves no wound-up integral behind.
    """

    __slots__ = ("gain", "_ki", "limit", "integral", "output")

    def __init__(self, gain: float, integral_time_s: float, period_s: float, limit: float) -> None:
        self.gain = gain
        self._ki = gain * period_s / integral_time_s
        self.limit = limit
        self.integral = 0.0
        self.output = 0.0

    def update(self, error: float, extra: float = 0.0) -> float:
        raw = self.gain * error + self.integral + extra
        lim = self.limit
        if raw > lim:
            out = lim
            if error < 0.0:
                self.integral += self._ki * error
        elif raw < -lim:
            out = -lim
            if error > 0.0:
                self.integral += self._ki * error
        else:
            out = raw
            self.integral += self._ki * error
        self.output = out
        return out

    def preset(self, output: float) -> None:
        """Start the next update from `output` (the integral takes it): a bumpless hand-over
        after the torque was commanded directly, without this controller."""
        self.integral = output
        self.output = output

"""The loading_curve step's state machine (paper Fig. 4): a slow press to a top force and
back, in speed control, its samples handed to the fit (`controller.identification`); it
ends back in force control at the force it found. Its schema, rules and family are
`loading_curve`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

from array import array

from tribo.controller.identification import fit_loading_curve
from tribo.controller.lifecycle import EventKind
from tribo.controller.steps.base import Step, StepContext, StepFailed
from tribo.controller.steps.loading_curve import LOADING_PRESS_S, LoadingCurveStep
from tribo.controller.units import MM_PER_M

__all__ = ["LoadingCurve"]


class LoadingCurve(Step):
    """Press slowly to max_force_n in speed control and release to the force held before,
    recording the force against the carrier travel the motor encoder gives; the stiffness
    is the slope over the upper part. Ends back in force control at the force it found."""

    kind = "loading_curve"

    def __init__(self, spec: LoadingCurveStep) -> None:
        super().__init__()
        self.spec = spec
        self.phase = "loading"
        self._speed_rad_s = 0.0
        self._speed_mm_s = 0.0
        self._from_n = 0.0
        self._x = {"loading": array("d"), "unloading": array("d")}
        self._f = {"loading": array("d"), "unloading": array("d")}
        self._peak_n = 0.0
        self._complete = False
        self.fit = None

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("loading_curve with the specimen lifted")
        self._from_n = ctx.force_ref_n
        if self.spec.speed_mm_s is not None:
            self._speed_mm_s = self.spec.speed_mm_s
        else:  # from zero to the top force in LOADING_PRESS_S at the model's stiffness
            self._speed_mm_s = (self.spec.max_force_n / ctx.rig.effective_stiffness_n_per_m
                                / LOADING_PRESS_S * MM_PER_M)
        self._speed_rad_s = self._speed_mm_s * ctx.rig.vertical.spindle_ratio_rad_per_mm
        ctx.vertical.set_speed_mode(self._speed_rad_s)  # towards the disk: force feedback off

    def update(self, ctx: StepContext) -> bool:
        if self.elapsed_s > self.spec.timeout_s:
            raise StepFailed(f"the loading curve did not end within timeout_s = "
                             f"{self.spec.timeout_s:g} s ({self.phase})")
        m = ctx.meas
        f = m.normal_force_n
        if not f >= ctx.ctrl.contact_threshold_n:
            raise StepFailed(f"contact lost during the loading curve ({f:.1f} N)")
        self._peak_n = max(self._peak_n, f)
        self._x[self.phase].append(m.vertical_angle_rad / ctx.spindle_ratio_rad_per_m)
        self._f[self.phase].append(f)
        if self.phase == "loading":
            if f >= self.spec.max_force_n:
                ctx.vertical.set_speed_mode(-self._speed_rad_s)
                self.phase = "unloading"
            return False
        if f <= self._from_n:
            ctx.vertical.set_force_mode(ctx.force_ref_n)
            lo = self.spec.fit_from_fraction * self.spec.max_force_n
            try:
                self.fit = fit_loading_curve(self._x["loading"], self._f["loading"],
                                             self._x["unloading"], self._f["unloading"],
                                             (lo, 0.95 * self.spec.max_force_n))
            except ValueError as exc:
                raise StepFailed(f"loading curve: {exc}") from None
            self._complete = True
            return True
        return False

    def finish(self, ctx: StepContext) -> None:
        if not self._complete and ctx.vertical.mode == "speed":
            ctx.vertical.set_speed_mode(0.0)  # aborted: stop pressing; the safe stop lifts
        base = {"identified": self._complete, "suspension_fitted": ctx.rig.suspension_fitted,
                "speed_mm_s": self._speed_mm_s, "peak_force_n": self._peak_n}
        if not self._complete:
            self.figures = {**base, "phase": self.phase}
            return
        self.figures = {**base, **self.fit.figures()}
        self.plot = self.fit.plot
        ctx.emit(EventKind.STIFFNESS_IDENTIFIED, f"vertical stiffness c = "
                 f"{self.fit.stiffness_n_per_m:.4g} N/m")

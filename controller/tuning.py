"""Controller tuning of the paper (eqs. 4-12, 14-16, restated in `docs/equations.md`).

Pure functions of the rig and controller parameters, SI units throughout: the spindle ratio
i_v is in rad/m, inertias at the motor shaft in kg m^2, stiffness in N/m. The vertical PI
speed controller is tuned by the damping optimum (active damping of the vertical mode) or,
for comparison, by the symmetrical optimum; the force P controller and the disk PI speed
controller follow. `force_loop_poles` evaluates the full-order force loop (16) for the
root-locus and robustness checks of Figs. 6-7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.units import MS_PER_S

__all__ = [
    "Tuning",
    "TuningInfeasibleError",
    "damping_optimum_pi",
    "force_loop_poles",
    "force_p_gain",
    "natural_frequency_rad_s",
    "speed_loop_gain",
    "speed_loop_polynomials",
    "stable_tuning",
    "symmetrical_optimum_pi",
    "tune",
]


class TuningInfeasibleError(ValueError):
    """The damping optimum has no positive solution: the axis is too stiff for this T_sigma.

    Raised instead of returning non-positive gains or time constants, which would make an
    unstable loop. `omega0_max_rad_s` is the largest natural frequency that can be tuned
    with the given T_sigma and characteristic ratios (an open bound: the bracket that
    vanishes there makes the gains degenerate).
    """

    def __init__(
        self,
        message: str,
        *,
        omega0_rad_s: float | None = None,
        omega0_max_rad_s: float | None = None,
        brackets: tuple[str, ...] = (),
    ) -> None:
        super().__init__(message)
        self.omega0_rad_s = omega0_rad_s
        self.omega0_max_rad_s = omega0_max_rad_s
        self.brackets = brackets


def _require_positive(name: str, value: float) -> float:
    """Reject zero, negative, NaN and infinite values: a tuning must never run on garbage."""
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def _require_non_negative(name: str, value: float) -> float:
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return float(value)


def natural_frequency_rad_s(
    stiffness_n_per_m: float, spindle_ratio_rad_per_m: float, inertia_kgm2: float
) -> float:
    """Eq. (5): Omega0 = sqrt(c / (i_v^2 J_v)), the vertical mode the speed PI must damp."""
    c = _require_non_negative("stiffness_n_per_m", stiffness_n_per_m)
    i_v = _require_positive("spindle_ratio_rad_per_m", spindle_ratio_rad_per_m)
    j_v = _require_positive("inertia_kgm2", inertia_kgm2)
    return math.sqrt(c / (i_v * i_v * j_v))


def damping_optimum_pi(
    inertia_kgm2: float, omega0_rad_s: float, t_sigma_s: float, d2: float, d3: float
) -> tuple[float, float, float]:
    """Eqs. (6)-(8): PI speed controller placing the speed loop (4) on the n = 3 damping optimum.

    Returns (T_ew [s], K_Rv [N m s/rad], T_Rv [s]). Unlike the symmetrical optimum it uses
    Omega0, so the vertical mode is actively damped; with Omega0 -> 0 and D2 = D3 = 0.5 it
    reduces to the symmetrical optimum. Raises TuningInfeasibleError when a bracket of (7)
    or (8) is not positive (too stiff an axis for this T_sigma).
    """
    j_v = _require_positive("inertia_kgm2", inertia_kgm2)
    w0 = _require_non_negative("omega0_rad_s", omega0_rad_s)
    t_sig = _require_positive("t_sigma_s", t_sigma_s)
    d2 = _require_positive("d2", d2)
    d3 = _require_positive("d3", d3)

    t_e = t_sig / (d2 * d3)  # (6)
    w2 = w0 * w0
    # (bracket name, value, the Omega0 at which it reaches zero)
    brackets = (
        ("(7) numerator 1 - D2*Te*Tsig*W0^2", 1.0 - d2 * t_e * t_sig * w2,
         1.0 / math.sqrt(d2 * t_e * t_sig)),
        ("(8) numerator 1 - D2^2*D3*Te^2*W0^2", 1.0 - d2 * d2 * d3 * t_e * t_e * w2,
         1.0 / math.sqrt(d2 * d2 * d3 * t_e * t_e)),
        ("(8) denominator 1 - D2*Te^2*W0^2", 1.0 - d2 * t_e * t_e * w2,
         1.0 / math.sqrt(d2 * t_e * t_e)),
    )
    failed = [b for b in brackets if b[1] <= 0.0]
    if failed:
        w0_max = min(b[2] for b in brackets)
        detail = "; ".join(f"{name} = {value:.4g} (zero at Omega0 = {lim:.4g} rad/s)"
                           for name, value, lim in failed)
        raise TuningInfeasibleError(
            f"damping optimum infeasible at Omega0 = {w0:.4g} rad/s with T_sigma = "
            f"{t_sig * MS_PER_S:.4g} ms, D2 = {d2:g}, D3 = {d3:g}: {detail}; the largest feasible "
            f"Omega0 for this T_sigma is just below {w0_max:.4g} rad/s",
            omega0_rad_s=w0,
            omega0_max_rad_s=w0_max,
            brackets=tuple(b[0] for b in failed),
        )
    num7, num8, den8 = (b[1] for b in brackets)
    k_rv = j_v * num7 / (d2 * t_e)  # (7)
    t_rv = t_e * num8 / den8  # (8)
    return t_e, k_rv, t_rv


def symmetrical_optimum_pi(inertia_kgm2: float, t_sigma_s: float) -> tuple[float, float]:
    """Eqs. (14)-(15): K = J/(2 T_sigma), T_i = 4 T_sigma; right for a stiff (rigid) drive.

    Returns (K [N m s/rad], T_i [s]). Used for the disk drive and, for comparison, for the
    vertical speed loop, where it ignores the vertical mode.
    """
    j = _require_positive("inertia_kgm2", inertia_kgm2)
    t_sig = _require_positive("t_sigma_s", t_sigma_s)
    return j / (2.0 * t_sig), 4.0 * t_sig


def speed_loop_gain(
    k_rv: float, t_rv_s: float, inertia_kgm2: float, omega0_rad_s: float
) -> float:
    """Eq. (9): static gain K_ew = K_Rv/(K_Rv + T_Rv J_v W0^2) of the speed loop (4).

    Below 1 because the spring holds the motor back: the force loop must make up for it.
    """
    k_rv = _require_positive("k_rv", k_rv)
    t_rv = _require_positive("t_rv_s", t_rv_s)
    j_v = _require_positive("inertia_kgm2", inertia_kgm2)
    w0 = _require_non_negative("omega0_rad_s", omega0_rad_s)
    return k_rv / (k_rv + t_rv * j_v * w0 * w0)


def force_p_gain(
    k_e_omega: float,
    t_e_omega_s: float,
    spindle_ratio_rad_per_m: float,
    inertia_kgm2: float,
    omega0_rad_s: float,
    d2_force: float,
) -> tuple[float, float]:
    """Eqs. (11)-(12): P force controller putting the reduced loop (10) on the n = 2 optimum.

    Returns (T_ef [s], K_RF [rad/(s N)]) with T_ef = T_ew/D2F and
    K_RF = 1/(K_ew T_ef i_v J_v W0^2); the force response time depends only on T_ew, not
    on the stiffness, because K_RF scales with 1/c. Omega0 must be positive (no force
    without a spring).
    """
    k_ew = _require_positive("k_e_omega", k_e_omega)
    t_ew = _require_positive("t_e_omega_s", t_e_omega_s)
    i_v = _require_positive("spindle_ratio_rad_per_m", spindle_ratio_rad_per_m)
    j_v = _require_positive("inertia_kgm2", inertia_kgm2)
    w0 = _require_positive("omega0_rad_s", omega0_rad_s)
    d2f = _require_positive("d2_force", d2_force)
    t_ef = t_ew / d2f  # (11)
    k_rf = 1.0 / (k_ew * t_ef * i_v * j_v * w0 * w0)  # (12)
    return t_ef, k_rf


@dataclass(frozen=True)
class Tuning:
    """Every controller parameter of the rig, SI units.

    k_rv and k_rd in N m s/rad, k_rf in rad/(s N), k_e_omega dimensionless, the rest in s
    or rad/s. omega0_rad_s and t_sigma_s are the vertical axis values the tuning used.
    """

    omega0_rad_s: float
    t_sigma_s: float
    t_e_omega_s: float
    k_rv: float
    t_rv_s: float
    k_e_omega: float
    k_rf: float
    t_ef_s: float
    k_rd: float
    t_rd_s: float

    def as_dict(self) -> dict[str, float]:
        """Plain mapping for the run's snapshot and the REST API."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def tune(rig: RigModel, controller: ControllerConfig) -> Tuning:
    """Tune the vertical speed PI, the force P and the disk speed PI from the rig model
    (its facts and measured parameters: never the plant's truth).

    T_sigma = T_m + T for each drive; Omega0 from the effective vertical stiffness (the
    leaf springs in series when fitted). Raises TuningInfeasibleError, naming the stiffness
    and its limit, when the damping optimum has no solution for this axis.
    """
    period = rig.sampling.period_s
    j_v = rig.vertical.inertia_kgm2
    i_v = rig.spindle_ratio_rad_per_m
    stiffness = rig.effective_stiffness_n_per_m
    t_sigma = rig.vertical.torque_lag_s + period
    omega0 = natural_frequency_rad_s(stiffness, i_v, j_v)

    if controller.tuning == "damping_optimum":
        try:
            t_ew, k_rv, t_rv = damping_optimum_pi(
                j_v, omega0, t_sigma, controller.d2_omega, controller.d3_omega
            )
        except TuningInfeasibleError as exc:
            w0_max = exc.omega0_max_rad_s
            c_max = (w0_max * w0_max * i_v * i_v * j_v) if w0_max is not None else math.nan
            raise TuningInfeasibleError(
                f"vertical stiffness c = {stiffness:.4g} N/m (Omega0 = {omega0:.4g} rad/s) is "
                f"too stiff for the damping optimum: {exc}; stiffness must stay below "
                f"{c_max:.4g} N/m",
                omega0_rad_s=exc.omega0_rad_s,
                omega0_max_rad_s=w0_max,
                brackets=exc.brackets,
            ) from exc
    elif controller.tuning == "symmetrical_optimum":
        k_rv, t_rv = symmetrical_optimum_pi(j_v, t_sigma)
        t_ew = t_sigma / (controller.d2_omega * controller.d3_omega)  # (6)
    else:  # pragma: no cover - the config's Literal forbids it
        raise ValueError(f"unknown tuning method {controller.tuning!r}")

    k_ew = speed_loop_gain(k_rv, t_rv, j_v, omega0)
    t_ef, k_rf = force_p_gain(k_ew, t_ew, i_v, j_v, omega0, controller.d2_force)

    t_sigma_d = rig.disk.torque_lag_s + period
    k_rd, t_rd = symmetrical_optimum_pi(rig.disk.inertia_kgm2, t_sigma_d)

    return Tuning(
        omega0_rad_s=omega0,
        t_sigma_s=t_sigma,
        t_e_omega_s=t_ew,
        k_rv=k_rv,
        t_rv_s=t_rv,
        k_e_omega=k_ew,
        k_rf=k_rf,
        t_ef_s=t_ef,
        k_rd=k_rd,
        t_rd_s=t_rd,
    )


def speed_loop_polynomials(
    k_rv: float, t_rv_s: float, inertia_kgm2: float, omega0_rad_s: float, t_sigma_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (4) unnormalised: (num, den) of G_cw(s) = w_v/w_R, highest power first.

    num = K_Rv (T_Rv s + 1); den = J T_Rv T_sig s^3 + J T_Rv s^2 + (K_Rv + J W0^2 T_sig) T_Rv s
    + (K_Rv + J T_Rv W0^2). This is the PI K_Rv (1 + 1/(T_Rv s)), the lag 1/(T_sig s + 1) and
    the plant J s^2 a + J W0^2 a = M closed around the speed w = s a.
    """
    k_rv = _require_positive("k_rv", k_rv)
    t_rv = _require_positive("t_rv_s", t_rv_s)
    j = _require_positive("inertia_kgm2", inertia_kgm2)
    w0 = _require_non_negative("omega0_rad_s", omega0_rad_s)
    t_sig = _require_positive("t_sigma_s", t_sigma_s)
    w2 = w0 * w0
    num = np.array([k_rv * t_rv, k_rv])
    den = np.array(
        [j * t_rv * t_sig, j * t_rv, (k_rv + j * w2 * t_sig) * t_rv, k_rv + j * t_rv * w2]
    )
    return num, den


def force_loop_poles(
    tuning: Tuning,
    inertia_kgm2: float,
    spindle_ratio_rad_per_m: float,
    omega0_true_rad_s: float,
) -> np.ndarray:
    """Closed-loop poles of the full-order force loop (16): the tuning's gains, the true plant.

    G_cw of (4) and the force gain K = K_RF i_v J W0^2 (= K_RF c / i_v) use the TRUE Omega0,
    the controller the tuning's K_Rv, T_Rv, K_RF and T_sigma; the characteristic polynomial
    is s den(s) + K num(s). Compare omega0_true with tuning.omega0_rad_s for Fig. 7.
    """
    i_v = _require_positive("spindle_ratio_rad_per_m", spindle_ratio_rad_per_m)
    w0 = _require_non_negative("omega0_true_rad_s", omega0_true_rad_s)
    j = _require_positive("inertia_kgm2", inertia_kgm2)
    num, den = speed_loop_polynomials(tuning.k_rv, tuning.t_rv_s, j, w0, tuning.t_sigma_s)
    k_force = _require_positive("k_rf", tuning.k_rf) * i_v * j * w0 * w0
    char = np.polyadd(np.polymul([1.0, 0.0], den), k_force * num)
    return np.roots(char).astype(complex)


def stable_tuning(rig: RigModel, controller: ControllerConfig) -> Tuning:
    """`tune`, refusing a tuning under which the full-order force loop (16) on the rig's own
    axis is not stable.

    The damping optimum's brackets stay positive a little beyond the stiffness at which the
    loop with all its lags loses stability (Omega0 about 85 rad/s against the brackets' 88
    at T_sigma = 4 ms), and the symmetrical optimum has no bracket at all: this is what
    tells a tunable rig from one the controllers would shake apart. Raises
    TuningInfeasibleError.
    """
    tuning = tune(rig, controller)
    poles = force_loop_poles(tuning, rig.vertical.inertia_kgm2, rig.spindle_ratio_rad_per_m,
                             tuning.omega0_rad_s)
    worst = float(max(poles.real))
    if not worst < 0.0:
        raise TuningInfeasibleError(
            f"the force loop would be unstable under the {controller.tuning} tuning: a pole "
            f"at Re(s) = {worst:.4g} rad/s (Omega0 = {tuning.omega0_rad_s:.4g} rad/s, "
            f"T_sigma = {tuning.t_sigma_s * MS_PER_S:.4g} ms)",
            omega0_rad_s=tuning.omega0_rad_s)
    return tuning

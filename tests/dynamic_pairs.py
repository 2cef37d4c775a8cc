"""Test helper: seeded random dynamic (LuGre) friction pairs, in the ranges the dynamic
friction checks are asked to hold over, as rig-file overrides and as the truth to compare."""

from __future__ import annotations

import random
from dataclasses import dataclass

DEFAULT_SIGMA1_S_PER_M = 100.0
REFERENCE_LOAD_N = 100.0


@dataclass(frozen=True)
class DynamicPair:
    mu_static: float
    mu_coulomb: float
    stribeck_speed_m_s: float
    sigma0_per_m: float
    sigma1_s_per_m: float
    normal_force_exponent: float
    normal_force_lag_s: float

    def rig(self) -> dict:
        """The rig-file overrides that simulate this pair."""
        return {"friction_pair": {
            "mu_static": self.mu_static, "mu_coulomb": self.mu_coulomb,
            "stribeck_speed_m_s": self.stribeck_speed_m_s,
            "dynamics": {"model": "lugre", "sigma0_per_m": self.sigma0_per_m,
                         "sigma1_s_per_m": self.sigma1_s_per_m,
                         "normal_force_exponent": self.normal_force_exponent,
                         "normal_force_lag_s": self.normal_force_lag_s}}}

    def load_factor(self, normal_force_n: float) -> float:
        """What the normal-force law multiplies mu (and the bristles' stiffness) by."""
        return (normal_force_n / REFERENCE_LOAD_N) ** (self.normal_force_exponent - 1.0)


REFERENCE = DynamicPair(0.45, 0.35, 0.05, 5e4, DEFAULT_SIGMA1_S_PER_M, 1.0, 0.0)
"""The reference pair with the rig file's default dynamics."""


def random_pair(seed: int) -> DynamicPair:
    """sigma0 1e4 to 1e5 1/m (log-uniform), sigma1 0.3 to 3 times the default, the Stribeck
    parameters within +-50 % of the reference pair's (mu_s above mu_c), n 0.8 to 1.0, tau_N 0
    to 0.2 s."""
    rng = random.Random(seed)
    mu_c = 0.35 * rng.uniform(0.5, 1.5)
    mu_s = max(0.45 * rng.uniform(0.5, 1.5), 1.1 * mu_c)
    return DynamicPair(
        mu_static=round(mu_s, 4), mu_coulomb=round(mu_c, 4),
        stribeck_speed_m_s=round(0.05 * rng.uniform(0.5, 1.5), 5),
        sigma0_per_m=round(10 ** rng.uniform(4.0, 5.0), -1),
        sigma1_s_per_m=round(DEFAULT_SIGMA1_S_PER_M * 10 ** rng.uniform(-0.523, 0.477), 2),
        normal_force_exponent=round(rng.uniform(0.8, 1.0), 3),
        normal_force_lag_s=round(rng.uniform(0.0, 0.2), 3))


RANDOM_SEEDS = (11, 12, 13, 14, 15)

"""Test helper: seeded rigs drawn around the reference rig, each one the rig validation
accepts (the rigs a check must hold on beyond the reference one)."""

from __future__ import annotations

import numpy as np

from tribo.controller.sim.rig_file import RigConfigError, load_rig


def draw_rig(rng: np.random.Generator) -> dict:
    """A rig around the reference one: inertias and Coulomb torques x0.5-2, spindle
    stiffness x0.3-3 (log-uniform), torque lags 1-4 ms, suspension on or off, load-cell
    offsets up to +-5 N."""
    def factor(lo: float, hi: float) -> float:
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))

    return {
        "vertical": {"inertia_kgm2": 2e-4 * factor(0.5, 2),
                     "coulomb_torque_nm": 0.05 * factor(0.5, 2),
                     "stiffness_n_per_m": 1e7 * factor(0.3, 3),
                     "torque_lag_s": float(rng.uniform(1e-3, 4e-3))},
        "disk": {"inertia_kgm2": 8e-3 * factor(0.5, 2),
                 "coulomb_torque_nm": 0.1 * factor(0.5, 2),
                 "torque_lag_s": float(rng.uniform(1e-3, 4e-3))},
        "suspension": {"fitted": bool(rng.integers(2))},
        "load_cell": {"normal_offset_n": float(rng.uniform(-5, 5)),
                      "tangential_offset_n": float(rng.uniform(-5, 5))},
    }


def random_rigs(seed: int, count: int) -> list[dict]:
    """`count` rigs from `seed`; a draw the rig validation refuses (the controllers could
    not be tuned on it, e.g. too stiff an axis for its torque lag) is drawn again."""
    rng = np.random.default_rng(seed)
    rigs: list[dict] = []
    while len(rigs) < count:
        overrides = draw_rig(rng)
        try:
            load_rig(overrides)
        except RigConfigError:
            continue  # untunable: draw again
        rigs.append(overrides)
    return rigs

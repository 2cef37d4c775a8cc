"""Recorded disk profile and the unevenness feedforward, eq. (1) (controller.feedforward)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tribo.controller.feedforward import DiskFeedforward, DiskProfile
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.sim.surface import DiskSurface

I_V = 2 * math.pi * 1e3
A, PHI, B = 0.1, 0.8, 0.02  # rad of vertical motor angle: 16 um and 3 um of carrier travel
MEAN = 3.3  # rad: the carrier's mean position


def alpha(theta):
    return MEAN + A * np.sin(theta + PHI) + B * np.sin(3 * theta)


def d_alpha(theta):
    return A * np.cos(theta + PHI) + 3 * B * np.cos(3 * theta)


def recorded(noise: float = 1e-4, turns: float = 2.0, n: int = 20_000, seed: int = 5):
    """Samples of a recording at constant slow disk speed, starting at an odd angle."""
    rng = np.random.default_rng(seed)
    theta = 0.37 + np.linspace(0.0, turns * 2 * np.pi, n, endpoint=False)
    return theta, alpha(theta) + noise * rng.standard_normal(n)


# ------------------------------------------------------------------ DiskProfile


def test_partial_revolution_is_refused_with_a_clear_message():
    theta = np.linspace(0.0, np.pi, 5000, endpoint=False)  # half a turn
    with pytest.raises(ValueError, match=r"only partly \(180 of 360 angle bins empty\)") as exc:
        DiskProfile.from_samples(theta.tolist(), alpha(theta).tolist(), I_V)
    assert "record at least one full revolution" in str(exc.value)
    # one bin short of a turn is refused too
    theta = np.linspace(0.0, 2 * np.pi * 359 / 360, 5000, endpoint=False)
    with pytest.raises(ValueError, match=r"1 of 360"):
        DiskProfile.from_samples(theta.tolist(), alpha(theta).tolist(), I_V)


def test_bins_average_the_samples_at_the_bin_centres():
    theta, v = recorded(noise=0.0, turns=3.0, n=36_000)
    p = DiskProfile.from_samples(theta.tolist(), v.tolist(), I_V)
    assert len(p.disk_angle_deg) == len(p.vertical_angle_rad) == 360
    assert p.disk_angle_deg[0] == 0.5 and p.disk_angle_deg[-1] == 359.5
    centres = np.radians(p.disk_angle_deg)
    # a bin's ~100 samples sit up to half a sample spacing (2.6e-4 rad) off its centre:
    # alpha' times that, 4e-5 rad at most (the bin curvature adds only ~ alpha'' 1deg^2/24)
    assert np.asarray(p.vertical_angle_rad) == pytest.approx(alpha(centres), abs=5e-5)
    assert p.spindle_ratio_rad_per_m == I_V


def test_negative_and_multi_turn_angles_wrap_into_one_turn():
    theta, v = recorded(noise=0.0, turns=2.0, n=7200)
    a = DiskProfile.from_samples(theta.tolist(), v.tolist(), I_V)
    b = DiskProfile.from_samples((theta - 20 * np.pi).tolist(), v.tolist(), I_V)
    assert np.asarray(b.vertical_angle_rad) == pytest.approx(a.vertical_angle_rad, abs=1e-12)


def test_surface_height_is_the_negated_travel_about_its_mean_in_um():
    theta, v = recorded()
    p = DiskProfile.from_samples(theta.tolist(), v.tolist(), I_V)
    va = np.asarray(p.vertical_angle_rad)
    expected = -(va - va.mean()) / I_V * 1e6
    assert np.asarray(p.surface_height_um) == pytest.approx(expected, abs=1e-9)
    assert max(p.surface_height_um) == pytest.approx(
        (A + B) / I_V * 1e6, rel=0.2)  # ~16 + 3 um at most
    assert sum(p.surface_height_um) == pytest.approx(0.0, abs=1e-9)


def test_a_recording_of_the_true_surface_gives_its_height():
    """Under force control the carrier rides the surface: alpha_v = (gap - z) i_v."""
    surf = DiskSurface(RigConfig().disk.profile_um)
    theta = np.linspace(0.0, 2 * np.pi, 36_000, endpoint=False)
    z = np.array([surf.derivatives(t)[0] for t in theta])
    p = DiskProfile.from_samples(theta.tolist(), ((0.5e-3 - z) * I_V).tolist(), I_V)
    centres = np.radians(p.disk_angle_deg)
    z_c = np.array([surf.derivatives(t)[0] for t in centres])
    # within 5 nm: the bin means sit half a sample spacing before the centres
    assert np.asarray(p.surface_height_um) == pytest.approx((z_c - z_c.mean()) * 1e6, abs=5e-3)


def test_as_dict_from_dict_round_trip():
    theta, v = recorded()
    p = DiskProfile.from_samples(theta.tolist(), v.tolist(), I_V, bins=180)
    d = p.as_dict()
    assert set(d) == {"disk_angle_deg", "vertical_angle_rad", "surface_height_um",
                      "spindle_ratio_rad_per_m"}
    assert d["surface_height_um"] == list(p.surface_height_um)
    assert DiskProfile.from_dict(d) == p
    assert DiskProfile.from_dict(json.loads(json.dumps(d))) == p  # through a JSON file too


# ------------------------------------------------------------------ DiskFeedforward


@pytest.fixture(scope="module")
def feedforward_profile() -> DiskProfile:
    theta, v = recorded()
    return DiskProfile.from_samples(theta.tolist(), v.tolist(), I_V)


@pytest.mark.parametrize("speed", [30.0, 5.0, -30.0])
def test_speed_reference_is_the_profile_slope_read_ahead(feedforward_profile, speed):
    lead = 0.01  # s: 0.3 rad ahead at 30 rad/s
    ff = DiskFeedforward(feedforward_profile, lead_time_s=lead)
    amplitude = (A + 3 * B) * abs(speed)  # of w * d alpha / d theta
    rng = np.random.default_rng(11)
    angles = np.concatenate([rng.uniform(-20.0, 20.0, 300), [0.0, 2 * np.pi, -1e-17]])
    for theta in angles:
        expected = d_alpha(theta + speed * lead) * speed
        assert ff.speed_ref_rad_s(float(theta), speed) == pytest.approx(
            expected, abs=0.01 * amplitude)


def test_look_ahead_matters(feedforward_profile):
    """Without the lead the reference would be off by far more than the 1 % tolerance."""
    ff = DiskFeedforward(feedforward_profile, lead_time_s=0.01)
    speed = 30.0
    thetas = np.linspace(0.0, 2 * np.pi, 90, endpoint=False)
    got = np.array([ff.speed_ref_rad_s(float(t), speed) for t in thetas])
    no_lead = d_alpha(thetas) * speed
    assert np.max(np.abs(got - no_lead)) > 0.3 * (A + 3 * B) * speed


def test_zero_disk_speed_gives_zero_reference(feedforward_profile):
    ff = DiskFeedforward(feedforward_profile, lead_time_s=0.01)
    assert ff.speed_ref_rad_s(1.234, 0.0) == 0.0


def test_feedforward_of_the_true_surface_follows_its_slope():
    """alpha_v = (gap - z) i_v, so w_RFF = -i_v z'(theta + w T_ew) w."""
    surf = DiskSurface(RigConfig().disk.profile_um)
    theta = np.linspace(0.0, 2 * np.pi, 36_000, endpoint=False)
    z = np.array([surf.derivatives(t)[0] for t in theta])
    p = DiskProfile.from_samples(theta.tolist(), ((0.5e-3 - z) * I_V).tolist(), I_V)
    ff = DiskFeedforward(p, lead_time_s=0.008)
    w = 34.6  # rad/s, 330 rpm
    scale = I_V * 34e-6 * w  # the largest slope term, 7.4 rad/s of motor speed
    for t in np.linspace(-3.0, 9.0, 97):
        expected = -I_V * surf.derivatives(t + w * 0.008)[1] * w
        assert ff.speed_ref_rad_s(float(t), w) == pytest.approx(expected, abs=0.01 * scale)


def test_noise_does_not_leak_into_the_feedforward():
    """16 harmonics of a least-squares fit: the bin noise is smoothed away."""
    theta, v = recorded(noise=2e-3, n=36_000)  # 2e-3 rad = 0.3 um RMS per sample
    p = DiskProfile.from_samples(theta.tolist(), v.tolist(), I_V)
    ff = DiskFeedforward(p, lead_time_s=0.0)
    grid = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)
    got = np.array([ff.speed_ref_rad_s(float(t), 1.0) for t in grid])
    assert np.max(np.abs(got - d_alpha(grid))) < 0.03 * (A + 3 * B)

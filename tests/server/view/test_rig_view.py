"""The 3D rig view's scene follows the rig state: queried through viser's scene handles
(positions, quaternions, sizes, colours, visibility), no pixels, no thread unless asked."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from tests.waiting import wait_until
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.view.rig_view import RigView
from tribo.server.view.scene import (
    CARRIER,
    FORCE_SCALE_M_PER_N,
    GREEN,
    HOLDER,
    PIN_LENGTH,
    RED,
    auto_vertical_scale,
    force_error_color,
)

REFERENCE = RigConfig()
FITTED = RigConfig.model_validate({"suspension": {"fitted": True}})


def sample(**values: float) -> dict[str, float]:
    base = {"t_s": 0.0, "step": 0.0, "normal_force_n": 0.0, "normal_force_ref_n": 0.0,
            "disk_angle_deg": 0.0, "disk_speed_rpm": 0.0, "carrier_position_mm": 0.0}
    base.update(values)
    return base


@pytest.fixture(scope="module")
def view():
    v = RigView(lambda: None, lambda: REFERENCE)
    yield v
    v.stop()


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def relative_rotation(q0, q1) -> tuple[float, np.ndarray]:
    """Angle (deg) and axis of the rotation taking q0 to q1."""
    conj = np.array([q0[0], -q0[1], -q0[2], -q0[3]])
    r = quat_mul(q1, conj)
    if r[0] < 0:
        r = -r
    angle = 2 * math.degrees(math.acos(min(1.0, r[0])))
    axis = r[1:] / (np.linalg.norm(r[1:]) or 1.0)
    return angle, axis


def pin_tip_z(v: RigView) -> float:
    return (float(v.carrier_handle.position[2]) + float(v.specimen_handle.position[2])
            - HOLDER[2] / 2 - PIN_LENGTH)


def test_scene_holds_the_disk_track_carrier_specimen_and_force_arrow(view):
    view.update(sample(), REFERENCE)
    scene = view.server.scene
    names = set(scene._handle_from_node_name)
    for handle in (view.disk_handle, view.track_handle, view.carrier_handle,
                   view.specimen_handle, view.arrow_handle.frame, view.arrow_handle.shaft,
                   view.arrow_handle.head, *view.springs_handles):
        assert handle.name in names
    assert view.disk_handle.name == "/rig/disk"
    assert view.track_handle.name.startswith("/rig/disk/")  # turns with the disk
    assert view.specimen_handle.name.startswith("/rig/carrier/")  # moves with the carrier
    assert len(view.springs_handles) == 3
    # the wear track is a ring of the rig's track radius, around the disk axis
    radii = np.hypot(view.track_handle.vertices[:, 0], view.track_handle.vertices[:, 1])
    r_t = REFERENCE.disk.track_radius_m
    assert radii.min() == pytest.approx(r_t - 0.004, abs=1e-6)
    assert radii.max() == pytest.approx(r_t + 0.004, abs=1e-6)
    assert view.disk_handle.radius > r_t + 0.004
    # the carrier and the arrow sit over the track
    assert view.carrier_handle.position[0] == pytest.approx(r_t)
    assert view.arrow_handle.frame.position[0] == pytest.approx(r_t)
    assert view.arrow_handle.frame.position[2] == pytest.approx(0.0)  # tip on the disk


def test_leaf_springs_are_shown_only_when_fitted(view):
    view.update(sample(), REFERENCE)
    assert not any(s.visible for s in view.springs_handles)
    view.update(sample(), FITTED)
    assert all(s.visible for s in view.springs_handles)
    xy = [tuple(np.round(s.position[:2], 6)) for s in view.springs_handles]
    assert len(set(xy)) == 3  # three springs around the pin
    angles = sorted(math.degrees(math.atan2(y, x)) % 360 for x, y in xy)
    assert np.diff(angles) == pytest.approx([120, 120], abs=0.01)
    view.update(sample(), REFERENCE)
    assert not any(s.visible for s in view.springs_handles)


def test_disk_rotation_follows_the_measured_angle(view):
    view.update(sample(disk_angle_deg=0.0), REFERENCE)
    q0 = view.disk_handle.wxyz.copy()
    view.update(sample(disk_angle_deg=90.0), REFERENCE)
    q90 = view.disk_handle.wxyz.copy()
    angle, axis = relative_rotation(q0, q90)
    assert angle == pytest.approx(90.0, abs=1e-6)
    assert axis == pytest.approx([0.0, 0.0, 1.0])  # the disk axis
    view.update(sample(disk_angle_deg=450.0), REFERENCE)  # whole turns do not matter
    assert relative_rotation(q90, view.disk_handle.wxyz)[0] == pytest.approx(0.0, abs=1e-6)
    view.update(sample(disk_angle_deg=-30.0), REFERENCE)
    assert relative_rotation(q0, view.disk_handle.wxyz)[0] == pytest.approx(30.0, abs=1e-6)


def test_carrier_moves_down_with_its_travel_scaled_up(view):
    view.update(sample(carrier_position_mm=0.0), REFERENCE)
    z0 = float(view.carrier_handle.position[2])
    view.update(sample(carrier_position_mm=0.02), REFERENCE)
    z1 = float(view.carrier_handle.position[2])
    assert view.vertical_scale == 200.0  # 50 µm = 1 cm
    assert z0 - z1 == pytest.approx(0.02e-3 * view.vertical_scale, abs=2e-5)  # 4 mm
    assert view.carrier_handle.position[:2] == pytest.approx([REFERENCE.disk.track_radius_m, 0])
    # at rest the pin hangs the scaled start gap above the disk: 0.5 mm -> 10 cm
    view.update(sample(carrier_position_mm=0.0), REFERENCE)
    assert pin_tip_z(view) == pytest.approx(REFERENCE.vertical.initial_gap_mm * 1e-3 * 200,
                                            abs=2e-5)


def test_specimen_stops_on_the_disk_and_the_link_takes_the_load(view):
    # in contact: travel = gap + compliance at 200 N (spindle 1e7 N/m: 20 µm)
    travel_mm = 0.5 + 200 / 1e7 * 1e3
    view.update(sample(carrier_position_mm=travel_mm, normal_force_n=200), REFERENCE)
    assert pin_tip_z(view) == pytest.approx(0.0, abs=1e-4)
    # pushed far beyond contact the pin still does not enter the disk
    view.update(sample(carrier_position_mm=0.8, normal_force_n=300), REFERENCE)
    assert pin_tip_z(view) >= -1e-5
    assert view.carrier_handle.position[2] - CARRIER[2] / 2 > pin_tip_z(view)


def test_force_arrow_length_follows_the_normal_force(view):
    view.update(sample(normal_force_n=100.0, normal_force_ref_n=100.0), REFERENCE)
    l100 = view.arrow_handle.length_m
    view.update(sample(normal_force_n=200.0, normal_force_ref_n=200.0), REFERENCE)
    l200 = view.arrow_handle.length_m
    assert l100 == pytest.approx(100 * FORCE_SCALE_M_PER_N, abs=2e-5)  # 1 cm per 20 N
    assert l200 == pytest.approx(2 * l100, rel=1e-3)
    arrow = view.arrow_handle
    # the cone's apex is on the frame (the tip, on the disk) and the shaft sits on the cone
    assert arrow.shaft.position[2] - arrow.shaft.height / 2 == pytest.approx(
        arrow.head.scale[2], abs=2e-5)
    view.update(sample(normal_force_n=0.0), REFERENCE)  # no load: no arrow
    assert not arrow.frame.visible
    assert arrow.length_m == 0.0


def test_force_arrow_colour_follows_the_force_error(view):
    view.update(sample(normal_force_n=200.0, normal_force_ref_n=200.0), REFERENCE)
    on_target = view.arrow_handle.color
    view.update(sample(normal_force_n=200.0, normal_force_ref_n=100.0), REFERENCE)
    off_target = view.arrow_handle.color
    assert on_target == GREEN
    assert off_target == RED
    assert tuple(view.arrow_handle.head.color) == RED  # the cone with the shaft
    view.update(sample(normal_force_n=100.0, normal_force_ref_n=200.0), REFERENCE)
    assert view.arrow_handle.color == RED  # too little is as bad as too much
    mid = force_error_color(27.5)
    assert mid[0] > 200 and mid[1] > 150  # yellow half way
    assert force_error_color(3.0) == GREEN


def test_vertical_scale_fits_the_suspension_and_is_shown(view):
    assert auto_vertical_scale(REFERENCE) == 200.0
    assert auto_vertical_scale(FITTED) == 5.0  # 5 mm at 500 N in the leaf springs
    view.update(sample(), REFERENCE)
    assert "×200: 50 µm = 1 cm" in view.scale_label_handle.text
    assert view.info()["vertical_scale_text"] == "vertical ×200: 50 µm = 1 cm"
    view.update(sample(carrier_position_mm=0.0), FITTED)
    z0 = float(view.carrier_handle.position[2])
    view.update(sample(carrier_position_mm=0.02), FITTED)
    assert z0 - float(view.carrier_handle.position[2]) == pytest.approx(0.02e-3 * 5, abs=2e-5)
    assert "×5: 2 mm = 1 cm" in view.scale_label_handle.text
    view.update(sample(), REFERENCE)


def test_vertical_scale_can_be_fixed_and_reset(view):
    view.update(sample(carrier_position_mm=0.1), REFERENCE)
    z200 = float(view.carrier_handle.position[2])
    view.set_vertical_scale(50.0)  # what the GUI's dropdown does
    try:
        assert view.vertical_scale == 50.0
        assert "×50: 200 µm = 1 cm" in view.scale_label_handle.text
        z50 = float(view.carrier_handle.position[2])
        # at rest the pin is gap * scale up: the carrier's height scales with gap - travel
        assert z200 - z50 == pytest.approx((0.5 - 0.1) * 1e-3 * (200 - 50), abs=4e-5)
    finally:
        view.set_vertical_scale(None)
    assert view.vertical_scale == 200.0
    with pytest.raises(ValueError):
        view.set_vertical_scale(0.0)


def test_track_radius_change_moves_track_carrier_and_arrow(view):
    rig = RigConfig.model_validate({"disk": {"track_radius_m": 0.06}})
    view.update(sample(), rig)
    radii = np.hypot(view.track_handle.vertices[:, 0], view.track_handle.vertices[:, 1])
    assert radii.mean() == pytest.approx(0.06, abs=1e-6)
    assert view.carrier_handle.position[0] == pytest.approx(0.06)
    assert view.arrow_handle.frame.position[0] == pytest.approx(0.06)
    view.update(sample(), REFERENCE)


def test_missing_and_nan_values_count_as_zero(view):
    view.update(sample(), REFERENCE)
    z = float(view.carrier_handle.position[2])
    view.update({"normal_force_n": float("nan"), "carrier_position_mm": float("inf")},
                REFERENCE)
    assert float(view.carrier_handle.position[2]) == pytest.approx(z)
    assert not view.arrow_handle.frame.visible


def test_fixed_vertical_scale_and_busy_port():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        v = RigView(lambda: None, lambda: FITTED, port=port, vertical_scale=100.0)
        try:
            assert v.port != port  # viser moved on silently; the view reports the real one
            with socket.create_connection(("127.0.0.1", v.port), timeout=2):
                pass
            assert v.vertical_scale == 100.0  # fixed: not the automatic ×5
        finally:
            v.stop()


def test_thread_updates_the_scene_from_the_newest_sample():
    """The thread follows whatever the ring's newest sample is (its 30 Hz rate is a
    benchmark figure, bench_dashboard, not a timed assertion here)."""
    box = {"sample": sample(disk_angle_deg=30.0, normal_force_n=150.0, normal_force_ref_n=150.0)}
    v = RigView(lambda: box["sample"], lambda: REFERENCE)

    def shown_angle() -> float:
        return 2 * math.degrees(math.atan2(v.disk_handle.wxyz[3], v.disk_handle.wxyz[0]))

    def wait_updates(n: int) -> None:
        target = v.updates + n
        wait_until(lambda: v.updates >= target, 10.0, "the view thread updating",
                   interval_s=0.01)

    try:
        v.start()
        wait_updates(2)
        assert v.info()["running"]
        assert shown_angle() == pytest.approx(30.0, abs=1e-6)
        assert v.arrow_handle.length_m == pytest.approx(150 * FORCE_SCALE_M_PER_N, abs=2e-5)
        box["sample"] = sample(disk_angle_deg=100.0, normal_force_n=300.0,
                               normal_force_ref_n=300.0)
        wait_updates(2)
        assert shown_angle() == pytest.approx(100.0, abs=1e-6)
        assert v.arrow_handle.length_m == pytest.approx(300 * FORCE_SCALE_M_PER_N, abs=2e-5)
    finally:
        v.stop()
    assert not v.info()["running"]

"""The commissioning recipe every rig is identified with, defined once here
(`examples/commissioning.json` is it written out): the tare, the drive identifications and
the loading curve (`controller.steps`), put within what a rig model allows.
"""

from __future__ import annotations

import copy

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.steps.identify_drive import DRIVE_DEFAULTS, SPEED_OVERRUN
from tribo.controller.steps.loading_curve import LOADING_CONTACT_MARGIN
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["commissioning_recipe"]


_COMMISSIONING = {
    "name": "commissioning",
    "steps": [
        {"type": "tare", "duration_s": 0.5},
        {"type": "identify_drive", "axis": "disk"},
        {"type": "identify_drive", "axis": "vertical"},
        {"type": "touchdown", "force_n": 50, "lowering_speed_rpm": 100},
        {"type": "loading_curve", "max_force_n": 200},
        {"type": "lift_off"},
    ],
}


COMMISSIONING_SPEED_SHARE = 0.9
"""On a motor too slow for an experiment's default speed range, the commissioning recipe
ends the range's overrun at this share of the rated speed (chosen)."""

COMMISSIONING_TORQUE_COULOMBS = 2.5
"""... and on a drive whose model Coulomb torque the default torque step does not exceed
enough, it steps by this many Coulomb torques (the step needs at least two; chosen)."""


def _fit_drive(step: dict, model: RigModel) -> None:
    """An identify_drive step's torque and speed range put within what the rig model
    allows, where its defaults are not (the reference rig's values are left unwritten)."""
    d = DRIVE_DEFAULTS[step["axis"]]
    part = model.vertical if step["axis"] == "vertical" else model.disk
    peak, mc, b = part.peak_torque_nm, part.coulomb_torque_nm, part.viscous_nm_s_per_rad
    torque = min(max(d["torque_nm"], COMMISSIONING_TORQUE_COULOMBS * mc), peak)
    high = min(d["speed_high_rad_s"], COMMISSIONING_SPEED_SHARE * part.rated_speed_rpm * RPM
               / (1.0 + SPEED_OVERRUN))
    if b > 0.0:  # half the torque step left to accelerate at the top of the range
        high = min(high, 0.5 * (torque - mc) / b / (1.0 + SPEED_OVERRUN))
    if torque != d["torque_nm"]:
        step["torque_nm"] = torque
    if high != d["speed_high_rad_s"] and high > 0.0:
        step["speed_high_rad_s"] = high
        step["speed_low_rad_s"] = d["speed_low_rad_s"] * high / d["speed_high_rad_s"]


def commissioning_recipe(model: RigModel | None = None) -> dict:
    """The recipe that commissions a rig (`tribo identify`, `examples/commissioning.json`):
    tare with the specimen lifted, identify the disk drive and the vertical drive, touch
    down at 50 N, the loading curve up to 200 N, lift off. A fresh copy on every call.

    With the rig model `model` that will run it, the values the model refuses are put
    within its limits: a motor too slow for a default speed range gets the range scaled
    down, a drive with more Coulomb friction than the default torque step suits a larger
    step, a load cell with a normal range under 400 N a loading curve to half its range
    (and the touchdown force a quarter of that, at least 1.2 times the contact
    threshold), a vertical motor slower than 100 rpm its
    rated speed to lower at. On the reference rig it is the recipe above, unchanged."""
    recipe = copy.deepcopy(_COMMISSIONING)
    if model is None:
        return recipe
    steps = recipe["steps"]
    for step in steps:
        if step["type"] == "identify_drive":
            _fit_drive(step, model)
        elif step["type"] == "touchdown":
            step["lowering_speed_rpm"] = min(step["lowering_speed_rpm"],
                                             model.vertical.rated_speed_rpm)
    loading = next(s for s in steps if s["type"] == "loading_curve")
    top = 0.5 * model.load_cell.normal_range_n
    if loading["max_force_n"] > top:
        loading["max_force_n"] = top
        touchdown = next(s for s in steps if s["type"] == "touchdown")
        floor = LOADING_CONTACT_MARGIN * ControllerConfig().contact_threshold_n
        touchdown["force_n"] = min(touchdown["force_n"], max(top / 4.0, floor))
    return recipe

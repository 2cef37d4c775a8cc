"""The rig's hardware facts: all the control system reads of a rig file, so a rig file's
facts alone give the same rig model as the whole file."""

from __future__ import annotations

import pytest

from tribo.controller.model import RigModel
from tribo.controller.rig_facts import RigFacts, rig_file_facts
from tribo.controller.sim.rig_file import load_rig

OVERRIDES = {"sampling": {"period_s": 0.001, "integration_substeps": 4},
             "vertical": {"rated_speed_rpm": 4000.0, "inertia_kgm2": 3e-4},
             "suspension": {"fitted": True, "stiffness_n_per_m": 2e5},
             "disk": {"track_radius_m": 0.05, "coulomb_torque_nm": 0.2},
             "friction_pair": {"pin_contact_area_mm2": 12.0, "mu_static": 0.6},
             "load_cell": {"normal_range_n": 1000.0, "noise_n": 0.2},
             "interlocks": {"stall_s": 0.2}, "thermal": {"ambient_temp_c": 30.0}}


def _facts_of(overrides: dict) -> dict:
    facts = rig_file_facts()
    return {section: {k: v for k, v in part.items() if f"{section}.{k}" in facts}
            for section, part in overrides.items() if section in RigFacts.model_fields}


def test_the_facts_are_the_sections_fields_of_the_rig_facts():
    facts = rig_file_facts()
    assert {"sampling.period_s", "disk.track_radius_m", "suspension.fitted",
            "friction_pair.pin_contact_area_mm2", "interlocks.stall_s"} <= facts
    assert not {"sampling.integration_substeps", "vertical.inertia_kgm2",
                "suspension.stiffness_n_per_m", "friction_pair.mu_static",
                "load_cell.noise_n"} & facts
    assert all(path.split(".")[0] in RigFacts.model_fields for path in facts)


def test_a_rig_files_facts_alone_give_its_rig_model():
    rig = load_rig(OVERRIDES)
    facts = RigFacts.model_validate(_facts_of(OVERRIDES))
    assert RigModel.build(rig) == RigModel.build(facts)
    assert RigModel.build(facts).sampling.period_s == 0.001
    assert facts.max_disk_speed_rpm == rig.max_disk_speed_rpm == 2000.0


def test_the_facts_refuse_what_only_the_simulation_knows():
    with pytest.raises(ValueError, match="inertia_kgm2"):
        RigFacts.model_validate({"vertical": {"inertia_kgm2": 3e-4}})

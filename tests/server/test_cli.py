"""The `tribo` command line: tune, run, and its refusals (exit 2 naming the field)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from server.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "stribeck-200N.json"
TUNE_KEYS = {"omega0_rad_s", "t_sigma_s", "t_e_omega_s", "k_rv", "t_rv_s", "k_e_omega", "k_rf",
             "t_ef_s", "k_rd", "t_rd_s"}


def test_tune_prints_every_key(capsys):
    assert main(["tune"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == TUNE_KEYS
    assert out["omega0_rad_s"] == pytest.approx(35.59, abs=0.01)
    assert out["t_ef_s"] == pytest.approx(0.064)
    assert out["k_rd"] == pytest.approx(1.0)


def test_tune_uses_the_series_stiffness_of_the_suspension(tmp_path, capsys):
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"suspension": {"fitted": True, "stiffness_n_per_m": 1e5}}))
    assert main(["tune", "--rig", str(rig), "--tuning", "symmetrical_optimum"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["omega0_rad_s"] == pytest.approx(3.541, abs=0.001)
    assert out["t_rv_s"] == pytest.approx(4 * 0.004)


def test_tune_without_solution_exits_nonzero_with_one_line(tmp_path, capsys):
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"vertical": {"stiffness_n_per_m": 1e9}}))
    assert main(["tune", "--rig", str(rig)]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "stiffness" in err


def test_run_writes_trace_summary_profile_and_stribeck(tmp_path):
    # the real console script, as a user calls it
    exe = Path(sys.executable).with_name("tribo")
    proc = subprocess.run([str(exe), "run", str(EXAMPLE), "--seed", "3", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["seed"] == 3
    assert [s["type"] for s in summary["steps"]][:7] == [
        "touchdown", "record_profile", "force", "disk_speed", "harmonic_speed", "hold",
        "lift_off"]
    with open(tmp_path / "trace.csv") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    for col in ("t_s", "step", "normal_force_n", "normal_force_ref_n", "tangential_force_n",
                "friction_coefficient", "disk_speed_rpm", "disk_speed_ref_rpm",
                "disk_angle_deg", "vertical_speed_rpm", "carrier_position_mm"):
        assert col in header
    assert len(rows) == summary["samples"]
    assert float(rows[-1][0]) == pytest.approx((len(rows) - 1) * 0.002)
    fit = summary["stribeck_fit"]
    assert fit["mu_coulomb"] == pytest.approx(0.35, abs=0.01)
    assert (tmp_path / "profile.csv").read_text().startswith("disk_angle_deg,")
    stribeck = (tmp_path / "stribeck.csv").read_text().splitlines()
    assert stribeck[0] == "sliding_speed_m_s,friction_coefficient" and len(stribeck) > 100


@pytest.mark.parametrize("change,field", [
    ({"steps": [{"type": "touchdown", "force_n": 2500}]}, "steps.0.force_n"),
    ({"steps": [{"type": "touchdown", "force_n": 200, "speed": 3}]}, "steps.0"),
    ({"steps": [{"type": "spin", "rpm": 3}]}, "steps.0.type"),
    ({"steps": [{"type": "touchdown", "force_n": 200},
                {"type": "hold", "duration_s": -1}]}, "steps.1.duration_s"),
])
def test_invalid_recipe_exits_2_naming_the_field(tmp_path, capsys, change, field):
    recipe = {"name": "bad", **change}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(recipe))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert field in err
    assert not (tmp_path / "out").exists()  # an invalid recipe never starts


def test_invalid_rig_file_exits_2_naming_the_field(tmp_path, capsys):
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"vertical": {"inertia_kgm2": -1}}))
    assert main(["run", str(EXAMPLE), "--rig", str(rig), "--out", str(tmp_path / "o")]) == 2
    assert "vertical.inertia_kgm2" in capsys.readouterr().err


def test_nan_in_recipe_text_is_refused(tmp_path, capsys):
    path = tmp_path / "r.json"
    path.write_text('{"name": "n", "steps": [{"type": "touchdown", "force_n": NaN}]}')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "steps.0.force_n" in capsys.readouterr().err


def test_missing_file_is_a_clear_error(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.json"), "--out", str(tmp_path)]) == 2
    assert "none.json" in capsys.readouterr().err

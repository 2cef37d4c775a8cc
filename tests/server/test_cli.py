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


def test_an_untunable_rig_is_invalid_input_named_by_its_file_and_field(tmp_path, capsys):
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"vertical": {"stiffness_n_per_m": 1e9}}))
    assert main(["tune", "--rig", str(rig)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert err.startswith(f"tribo: {rig}: vertical.stiffness_n_per_m: 1e+09 N/m leaves no "
                          "stable damping_optimum tuning")
    assert err.endswith("it must stay below 5.757e+07 N/m")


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


def _tribo(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("tribo")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)


def test_run_on_an_untunable_rig_prints_one_line_and_writes_nothing(tmp_path):
    """Issue 8, item 3: the CLI printed a traceback and left an empty --out folder."""
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"vertical": {"torque_lag_s": 0.03}}))
    out = tmp_path / "out"
    proc = _tribo("run", str(EXAMPLE), "--rig", str(rig), "--out", str(out))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [
        f"tribo: {rig}: vertical.torque_lag_s: 0.03 s leaves no stable damping_optimum tuning "
        "of the vertical loop (Omega0 = 35.59 rad/s, T_sigma = 32 ms: the damping optimum has "
        "no positive gains); with the rest of this rig it must stay below 0.007597 s"]
    assert not out.exists()


def test_every_error_is_a_line_of_its_own_prefixed_with_its_file(tmp_path):
    recipe = tmp_path / "r.json"
    recipe.write_text('{"name": "bad", "steps": [{"type": "touchdown", "force_n": true}, '
                      '{"type": "hold", "duration_s": "5"}]}')
    proc = _tribo("run", str(recipe), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [
        f"tribo: {recipe}: steps.0.force_n: Input should be a valid number",
        f"tribo: {recipe}: steps.1.duration_s: Input should be a valid number"]
    assert not (tmp_path / "out").exists()


def test_duplicate_keys_in_a_rig_file_are_refused(tmp_path, capsys):
    rig = tmp_path / "rig.json"
    rig.write_text('{"vertical": {"stiffness_n_per_m": 1e7, "stiffness_n_per_m": 2e7}}')
    assert main(["tune", "--rig", str(rig)]) == 2
    assert "duplicate key 'stiffness_n_per_m'" in capsys.readouterr().err


@pytest.mark.parametrize("seed", ["-1", "2147483648", "1.5", "x"])
def test_a_seed_outside_its_range_is_refused(tmp_path, seed, capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", str(EXAMPLE), "--seed", seed, "--out", str(tmp_path / "o")])
    assert info.value.code == 2 and "--seed" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_an_out_that_is_a_file_or_a_db_that_is_no_url_is_one_line(tmp_path):
    target = tmp_path / "taken"
    target.write_text("a file")
    proc = _tribo("run", str(EXAMPLE), "--out", str(target))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [f"tribo: {target}: --out must be a folder, and this "
                                        "is a file"]
    proc = _tribo("serve", "--db", "notadb://x", "--port", "1")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("tribo: --db notadb://x: not a database URL")
    assert len(proc.stderr.splitlines()) == 1

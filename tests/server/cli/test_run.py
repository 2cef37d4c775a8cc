"""`tribo run` and `tribo identify`: the files they write, --model, --test, --out and
--force, and their refusals (exit 2, one line naming the file and the field)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.server.cli.console_script import run_tribo as _tribo
from tribo.server.cli import main

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "examples" / "stribeck-200N.json"


def test_run_writes_trace_summary_profile_and_stribeck(tmp_path):
    # the real console script, as a user calls it
    exe = Path(sys.executable).with_name("tribo")
    proc = subprocess.run([str(exe), "run", str(EXAMPLE), "--seed", "3", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["seed"] == 3
    assert [s["type"] for s in summary["steps"]][:8] == [
        "tare", "touchdown", "record_profile", "force", "disk_speed", "harmonic_speed", "hold",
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
    assert stribeck[0] == "sliding_speed_m_s,friction_coefficient,accelerating_mu,decelerating_mu"
    assert 40 < len(stribeck) <= 51  # at most one point per speed bin of 50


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


# ------------------------------------------------------------------ identify and --model

OTHER_RIG = {"vertical": {"inertia_kgm2": 3.5e-4, "torque_lag_s": 0.0035,
                          "stiffness_n_per_m": 5e6},
             "disk": {"inertia_kgm2": 0.012, "coulomb_torque_nm": 0.15}}


def _identify(tmp_path: Path, rig: dict | None, name: str) -> Path:
    out = tmp_path / name
    args = ["identify", "--seed", "4", "--out", str(out)]
    if rig is not None:
        (tmp_path / f"{name}-rig.json").write_text(json.dumps(rig))
        args += ["--rig", str(tmp_path / f"{name}-rig.json")]
    assert main(args) == 0
    return out


def test_identify_writes_the_model_experiments_and_plots(tmp_path, capsys):
    out = _identify(tmp_path, OTHER_RIG, "other")
    printed = capsys.readouterr().out
    print(printed)
    assert printed.startswith("commissioning completed")
    model = json.loads((out / "model.json").read_text())
    assert model["source"] == "identified" and model["suspension"] == {"fitted": False}
    assert model["vertical"]["inertia_kgm2"] == pytest.approx(3.5e-4, rel=0.03)
    assert model["vertical"]["torque_lag_s"] == pytest.approx(0.0035, abs=5e-4)
    assert model["vertical"]["effective_stiffness_n_per_m"] == pytest.approx(5e6, rel=0.05)
    assert model["disk"]["inertia_kgm2"] == pytest.approx(0.012, rel=0.03)
    assert model["disk"]["coulomb_torque_nm"] == pytest.approx(0.15, rel=0.1)
    assert model["load_cell"]["normal_offset_n"] == pytest.approx(0.6, abs=0.2)
    assert model["load_cell"]["tangential_offset_n"] == pytest.approx(-0.4, abs=0.2)
    experiments = sorted(p.name for p in out.glob("0*.csv"))
    assert experiments == ["00-tare.csv", "01-identify_drive-disk.csv",
                           "02-identify_drive-vertical.csv", "04-loading_curve.csv"]
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "01-identify_drive-disk.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:2] == ["t_s", "step"] and {r[1] for r in rows[1:]} == {"1"}
    disk = summary["steps"][1]
    assert len(rows) - 1 == round((disk["end_s"] - disk["start_s"]) / 0.002)
    plots = json.loads((out / "plots.json").read_text())
    assert set(plots) == {"01-identify_drive-disk", "02-identify_drive-vertical",
                          "04-loading_curve"}
    assert "friction_torque_nm" in plots["01-identify_drive-disk"]
    assert "loading_force_n" in plots["04-loading_curve"]


def test_run_with_the_model_of_another_rig_tunes_otherwise(tmp_path, capsys):
    model = _identify(tmp_path, OTHER_RIG, "other") / "model.json"
    capsys.readouterr()
    recipe = ROOT / "examples" / "commissioning.json"
    assert main(["run", str(recipe), "--out", str(tmp_path / "nominal")]) == 0
    nominal = capsys.readouterr().out.splitlines()[-1]
    assert main(["run", str(recipe), "--model", str(model), "--out",
                 str(tmp_path / "modelled")]) == 0
    modelled = capsys.readouterr().out.splitlines()[-1]
    print(f"\n{nominal}\n{modelled}")
    assert nominal.startswith("tuned from nominal model: omega0_rad_s 35.588")
    assert modelled.startswith(f"tuned from {model} (identified): ")
    a = json.loads((tmp_path / "nominal" / "summary.json").read_text())
    b = json.loads((tmp_path / "modelled" / "summary.json").read_text())
    assert b["model_source"] == "identified" and a["model_source"] == "nominal"
    # the other rig's model: softer spindle, more inertia; the plant stayed the reference
    assert b["tuning"]["omega0_rad_s"] == pytest.approx(
        a["tuning"]["omega0_rad_s"] * (0.5 / 1.75) ** 0.5, rel=0.03)
    assert b["tuning"]["k_rd"] == pytest.approx(a["tuning"]["k_rd"] * 1.5, rel=0.05)
    ident = next(s for s in b["steps"] if s["type"] == "identify_drive")["figures"]
    assert ident["inertia_kgm2"] == pytest.approx(0.008, rel=0.03)  # the reference plant


def test_tune_from_a_model(tmp_path, capsys):
    model = _identify(tmp_path, OTHER_RIG, "other") / "model.json"
    capsys.readouterr()
    assert main(["tune", "--model", str(model)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["t_sigma_s"] == pytest.approx(0.0055, abs=5e-4)
    assert out["omega0_rad_s"] == pytest.approx(35.59 * (0.5 / 1.75) ** 0.5, rel=0.03)


def test_a_model_of_the_other_suspension_is_one_line(tmp_path):
    model = _identify(tmp_path, None, "stiff") / "model.json"
    rig = tmp_path / "suspended.json"
    rig.write_text(json.dumps({"suspension": {"fitted": True}}))
    for args in (("tune",), ("run", str(EXAMPLE), "--out", str(tmp_path / "o"))):
        proc = _tribo(*args, "--rig", str(rig), "--model", str(model))
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert proc.stderr.splitlines() == [
            f"tribo: {model}: suspension.fitted: the model was measured with the suspension "
            "not fitted, the rig has it fitted: its stiffness is not this rig's (commission "
            "the rig as it is: tribo identify)"]
    assert not (tmp_path / "o").exists()


def test_an_invalid_model_names_each_field(tmp_path, capsys):
    model = tmp_path / "model.json"
    good = json.loads(json.dumps({
        "source": "identified",
        "vertical": {"inertia_kgm2": 2e-4, "torque_lag_s": 0.002, "coulomb_torque_nm": 0.05,
                     "viscous_nm_s_per_rad": 1e-5, "effective_stiffness_n_per_m": 1e7},
        "suspension": {"fitted": False},
        "disk": {"inertia_kgm2": 8e-3, "torque_lag_s": 0.002, "coulomb_torque_nm": 0.1,
                 "viscous_nm_s_per_rad": 2e-4}}))
    model.write_text(json.dumps(good))
    assert main(["tune", "--model", str(model)]) == 0
    capsys.readouterr()
    good["vertical"]["inertia_kgm2"] = -1
    good["disk"]["spin"] = 3
    model.write_text(json.dumps(good))
    assert main(["tune", "--model", str(model)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"tribo: {model}: vertical.inertia_kgm2: must be at least 1e-07 kg m^2, got -1",
        f"tribo: {model}: disk.spin: unknown field 'spin'; allowed: inertia_kgm2, "
        "torque_lag_s, coulomb_torque_nm, viscous_nm_s_per_rad"]
    model.write_text("{not json")
    assert main(["tune", "--model", str(model)]) == 2
    assert capsys.readouterr().err.startswith(f"tribo: {model}: invalid JSON model")
    assert main(["tune", "--model", str(tmp_path / "missing.json")]) == 2
    assert "cannot read the model file" in capsys.readouterr().err


def test_identify_refuses_an_out_that_is_a_file(tmp_path):
    target = tmp_path / "taken"
    target.write_text("a file")
    proc = _tribo("identify", "--out", str(target))
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [f"tribo: {target}: --out must be a folder, and this "
                                        "is a file"]


def test_identify_help_is_true():
    proc = _tribo("identify", "--help")
    assert proc.returncode == 0
    for word in ("model.json", "plots.json", "--rig", "--seed", "--out"):
        assert word in proc.stdout


def test_identify_fits_the_recipe_to_a_slow_motor(tmp_path, capsys):
    """A vertical motor rated 900 rpm (94.2 rad/s) cannot run the reference range's
    100 rad/s: identify scales the range down (to 0.9 x 94.2 / 1.05 = 80.8 rad/s) and
    commissions the rig, instead of a traceback."""
    out = _identify(tmp_path, {"vertical": {"rated_speed_rpm": 900}}, "slow")
    assert capsys.readouterr().out.startswith("commissioning completed")
    summary = json.loads((out / "summary.json").read_text())
    vertical = next(s for s in summary["steps"] if s["type"] == "identify_drive"
                    and s["figures"]["axis"] == "vertical")["figures"]
    assert vertical["fit_to_rad_s"] == pytest.approx(80.8, rel=0.02)
    model = json.loads((out / "model.json").read_text())
    assert model["vertical"]["inertia_kgm2"] == pytest.approx(2e-4, rel=0.03)


def test_identify_refuses_a_rig_it_cannot_commission_naming_the_field(tmp_path, capsys):
    """A 5 N load cell: even the smallest touchdown the loading curve can start from
    (18 N, 1.2 x the contact threshold) is beyond its interlock limit: exit 2, one line, nothing
    written."""
    (tmp_path / "tiny.json").write_text(json.dumps({"load_cell": {"normal_range_n": 5}}))
    out = tmp_path / "tiny"
    assert main(["identify", "--rig", str(tmp_path / "tiny.json"), "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "tribo: commissioning recipe: steps.3.force_n: 18 N exceeds the normal force "
        "interlock's limit 4.5 N (90 % of the load-cell normal range 5 N)"]
    assert not out.exists()


# ------------------------------------------------------------------ --test, --out, --force

BRIEF = {"name": "brief", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 30, "duration_s": 0.2},
                                    {"type": "lift_off"}]}
TEST = {"specimen": {"material": "AISI 52100 steel", "id": "P-1"},
        "counterface": {"material": "grey cast iron"}, "lubricant": "dry",
        "ambient": {"temperature_c": 23.0, "humidity_pct": 45}, "operator": "Ana",
        "notes": "first\nsecond", "tags": ["series-a"]}


def _files(tmp_path: Path, test: object | None = None) -> tuple[Path, Path]:
    recipe = tmp_path / "brief.json"
    recipe.write_text(json.dumps(BRIEF))
    test_file = tmp_path / "test.json"
    if test is not None:
        test_file.write_text(test if isinstance(test, str) else json.dumps(test))
    return recipe, test_file


def test_run_keeps_the_test_section_in_its_summary(tmp_path, capsys):
    recipe, test_file = _files(tmp_path, TEST)
    out = tmp_path / "out"
    assert main(["run", str(recipe), "--test", str(test_file), "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["test"] == TEST
    assert main(["run", str(recipe), "--out", str(tmp_path / "bare")]) == 0
    assert json.loads((tmp_path / "bare" / "summary.json").read_text())["test"] is None


@pytest.mark.parametrize("test,lines", [
    ({"specimen": {"material": "x" * 201, "colour": "red"}, "ambient": {"humidity_pct": 101}},
     ["specimen.material: String should have at most 200 characters",
      "specimen.colour: unknown field 'colour'; allowed: material, id",
      "ambient.humidity_pct: must be at most 100 %, got 101"]),
    ('{"lubricant": "dry", "lubricant": "oil"}',
     ["invalid JSON test file: duplicate key 'lubricant'"]),
    ('{"tags": [', ["invalid JSON test file: Expecting value at line 1 column 11"]),
    ('{"ambient": {"temperature_c": NaN}}',
     ["ambient.temperature_c: Input should be a finite number"]),
])
def test_an_invalid_test_file_is_one_line_per_error_and_writes_nothing(tmp_path, capsys,
                                                                        test, lines):
    recipe, test_file = _files(tmp_path, test)
    out = tmp_path / "out"
    assert main(["run", str(recipe), "--test", str(test_file), "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [f"tribo: {test_file}: {line}"
                                                    for line in lines]
    assert not out.exists()
    assert main(["run", str(recipe), "--test", str(tmp_path / "none.json"), "--out",
                 str(out)]) == 2
    assert "cannot read the test file" in capsys.readouterr().err and not out.exists()


def test_an_out_holding_a_run_is_refused_and_force_clears_only_the_runs_files(tmp_path,
                                                                              capsys):
    recipe, test_file = _files(tmp_path, TEST)
    out = tmp_path / "out"
    out.mkdir()
    stale = {"trace.csv": "old trace", "profile.csv": "old profile", "report.pdf": "old"}
    for name, text in stale.items():
        (out / name).write_text(text)
    (out / "notes.txt").write_text("the user's own")
    (out / "plots").mkdir()
    assert main(["run", str(recipe), "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"tribo: {out}: --out already holds a run (trace.csv, profile.csv, report.pdf): give "
        "another folder, or --force to delete those files first"]
    assert {p.name: p.read_text() for p in out.iterdir() if p.is_file()} == {
        **stale, "notes.txt": "the user's own"}  # nothing touched
    # --force with an invalid input deletes nothing either
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"operator": 3}))
    assert main(["run", str(recipe), "--test", str(bad), "--force", "--out", str(out)]) == 2
    assert (out / "profile.csv").read_text() == "old profile"
    capsys.readouterr()

    assert main(["run", str(recipe), "--test", str(test_file), "--force", "--out",
                 str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "plots", "summary.json",
                                                     "trace.csv"]  # no stale profile, report
    assert (out / "notes.txt").read_text() == "the user's own"
    assert (out / "trace.csv").read_text().startswith("t_s,step,")
    assert json.loads((out / "summary.json").read_text())["test"] == TEST


def test_run_help_is_true():
    proc = _tribo("run", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    for words in ("--test TEST.json", "kept in summary.json", "--force",
                  "trace.csv, summary.json, profile.csv, stribeck.csv, report.html, report.pdf",
                  "already holds a run without --force"):
        assert words in text, words

"""`tribo robustness`: the key figures printed, the JSON written, the exit codes."""

from __future__ import annotations

import json
import math

import pytest

from tribo.server.cli import main


def test_prints_the_limits_and_the_check(tmp_path, capsys) -> None:
    out = tmp_path / "robustness.json"
    assert main(["robustness", "--check", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "stable below Omega0 = 85.39 rad/s" in text and "below 88.39 rad/s" in text
    assert "from Omega0 = 76.61 rad/s" in text and "to 7.372 x the model's" in text
    assert "unstable when tuned below true" in text and "warnings: none" in text
    assert text.count("agrees") == 4 and "check (ideal plant): consistent" in text
    data = json.loads(out.read_text())
    assert set(data) == {"analysis", "check"} and set(data["check"]) == {"rig", "ideal"}
    assert data["analysis"]["limits"]["stability_limit_omega0_rad_s"] > 85.0


def test_a_model_file_is_analysed_instead_of_the_nominal_model(tmp_path, capsys) -> None:
    """A model.json of an axis four times stiffer: its Omega0 doubles, and so does where
    the analysis places the model's own point."""
    from tribo.controller.model import MeasuredParameters
    from tribo.controller.sim.rig_file import load_rig

    measured = MeasuredParameters.nominal(False).model_dump(mode="json")
    measured["source"] = "identified"
    measured["vertical"]["effective_stiffness_n_per_m"] *= 4
    path = tmp_path / "model.json"
    path.write_text(json.dumps(measured))
    plain, stiff = tmp_path / "plain.json", tmp_path / "stiff.json"
    assert main(["robustness", "--out", str(plain)]) == 0
    assert main(["robustness", "--model", str(path), "--out", str(stiff)]) == 0
    capsys.readouterr()
    w = [json.loads(p.read_text())["analysis"]["model"]["omega0_rad_s"] for p in (plain, stiff)]
    assert w[1] == pytest.approx(2 * w[0], rel=1e-9)
    assert load_rig(None).suspension.fitted is False
    path.write_text(json.dumps({**measured, "suspension": {"fitted": True}}))
    assert main(["robustness", "--model", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "suspension.fitted" in err[0]


def test_a_refused_tuning_exits_1_and_says_why(tmp_path, capsys) -> None:
    """The nominal model (c = 1e7 N/m) on a spindle of 0.41 x the reference's ratio has
    Omega0 = 86.8 rad/s: past the damping optimum's stability limit (the rig file itself,
    with its softer plant, is tunable)."""
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"vertical": {"spindle_ratio_rad_per_mm": 2 * math.pi * 0.41,
                                            "stiffness_n_per_m": 1e6}}))
    assert main(["robustness", "--rig", str(rig)]) == 1
    text = capsys.readouterr().out
    assert "refused: no stable damping_optimum tuning" in text and "85.39 rad/s" in text


def test_an_unwritable_out_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    assert main(["robustness", "--out", str(tmp_path / "no" / "such" / "x.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tribo: ") and "cannot write the analysis" in err

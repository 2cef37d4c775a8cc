"""`tribo tune`: the tuning printed as JSON, and an untunable rig refused naming its field."""

from __future__ import annotations

import json

import pytest

from tribo.server.cli import main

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

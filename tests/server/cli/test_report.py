"""`tribo report DIR`: the report of a headless run's folder, written beside its files."""

from __future__ import annotations

import argparse

import pytest
from pypdf import PdfReader

from tests.server.report.conftest import TEST, WEAR
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim.rig_file import load_rig
from tribo.server.cli import report as cli_report
from tribo.server.cli.input import InputError
from tribo.server.headless.run import write_run
from tribo.server.report import present


def _tribo(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="tribo")
    cli_report.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(list(argv))
    return args.func(args)


def test_report_writes_html_and_pdf(tmp_path, capsys):
    rig = load_rig(None)
    summary = write_run(validate_recipe(WEAR, rig), rig, 3, tmp_path, test=TEST)
    assert _tribo("report", str(tmp_path)) == 0
    assert "report.html" in capsys.readouterr().out
    html = (tmp_path / "report.html").read_text()
    text = "\n".join(p.extract_text() for p in PdfReader(tmp_path / "report.pdf").pages)
    mu = present.mu(summary["steps"][1]["figures"]["mu_mean"])
    for body in (html, text):
        assert TEST["specimen"]["material"] in body
        assert "100.0, 120.0" in body and mu in body
    assert html.count("<svg") == 4
    # the folder keeps the recipe and the rig as run: the report states both
    assert summary["recipe_snapshot"]["steps"][1]["distance_m"] == 1.5
    for body in (html, text):
        assert "wear_test" in body and "distance_m" in body
    assert 'Track radius (mm)</th><td>100.0</td>' in html  # the rig snapshot's
    assert "Track radius (mm) 100.0" in text


def test_a_folder_that_is_not_a_run_is_refused(tmp_path):
    with pytest.raises(InputError, match="no summary.json"):
        _tribo("report", str(tmp_path))
    assert not (tmp_path / "report.html").exists()

"""GET /api/runs/{id}/bundle.zip: every file, the trace as the CSV route sends it, the
test section exactly as given."""

from __future__ import annotations

import csv
import io
import json
import zipfile

from tests.server.report.conftest import TEST
from tribo.controller.trace import COLUMNS


def _bundle(lab, run_id: int) -> zipfile.ZipFile:
    r = lab.client.get(f"/api/runs/{run_id}/bundle.zip")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/zip"
    assert r.headers["content-disposition"] == (
        f'attachment; filename="run-{run_id}-bundle.zip"')
    return zipfile.ZipFile(io.BytesIO(r.content))


def test_the_bundle_holds_every_file(lab):
    run_id = lab.run["id"]
    z = _bundle(lab, run_id)
    assert sorted(z.namelist()) == ["metadata.json", "report.html", "report.pdf",
                                    "results.json", "stribeck.csv", "trace.csv"]
    assert z.read("trace.csv") == lab.client.get(f"/api/runs/{run_id}/trace.csv").content
    meta = json.loads(z.read("metadata.json"))
    assert meta["test"] == TEST
    assert meta["recipe"] == lab.run["recipe_snapshot"]
    assert meta["rig"] == lab.run["rig_snapshot"]
    assert meta["units"] == {c.name: c.unit for c in COLUMNS}
    assert meta["units"]["sliding_distance_m"] == "m"
    assert meta["software"]["name"] == "tribo" and meta["software"]["version"]
    assert meta["tuning"] == lab.run["summary"]["tuning"]
    results = json.loads(z.read("results.json"))
    assert [s["index"] for s in results["steps"]] == [
        s["index"] for s in lab.run["summary"]["steps"]]
    assert results["figure_units"]["wear_depth_um"] == "um"
    assert z.read("report.pdf").startswith(b"%PDF-")
    assert TEST["specimen"]["material"] in z.read("report.html").decode()


def test_the_stribeck_csv_carries_load_and_fit(lab):
    z = _bundle(lab, lab.run["id"])
    rows = list(csv.reader(io.StringIO(z.read("stribeck.csv").decode())))
    stored = lab.client.get(f"/api/runs/{lab.run['id']}/stribeck.csv").text.splitlines()
    assert [",".join(r[:4]) for r in rows] == stored  # the route's four columns, unchanged
    assert rows[0][4:6] == ["fit_friction_coefficient", "normal_force_n"]
    fit = lab.client.get(f"/api/runs/{lab.run['id']}/results").json()["stribeck_fit"]
    assert float(rows[1][rows[0].index("fit_mu_coulomb")]) == float(f"{fit['mu_coulomb']:.8g}")
    loads = {float(r[5]) for r in rows[1:]}
    assert len(loads) == 1 and abs(loads.pop() - 120.0) < 5.0
    # the fit column is the fit: close to the measured points
    assert max(abs(float(r[1]) - float(r[4])) for r in rows[1:]) < 0.05


def test_refusals(lab):
    assert lab.client.get("/api/runs/99999/bundle.zip").status_code == 404
    assert lab.client.get(f"/api/runs/{lab.queued['id']}/bundle.zip").status_code == 409

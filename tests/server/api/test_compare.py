"""GET /api/compare: runs side by side, their traces decimated on the server to a bound,
runs stored before the sliding and temperature columns answered with nulls, and the
refusals of a bad list (422 naming `ids`) or an unknown run (404 naming it)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from tests.localclient import local_client
from tests.waiting import wait_for, wait_until
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.trace import COLUMNS, FIRST_TRACE_COLUMNS, TRACE_COLUMNS
from tribo.server.api.app import create_app
from tribo.server.api.routes.compare import MAX_POINTS, MAX_RUNS
from tribo.server.storage import Store

TEST = {"specimen": {"material": "AISI 52100", "id": "P-17"},
        "counterface": {"material": "grey cast iron", "id": "D-3"},
        "lubricant": "dry", "ambient": {"temperature_c": 22.5, "humidity_pct": 41.0},
        "operator": "ana", "notes": "second pin of the batch", "tags": ["batch-7", "dry"]}
RECIPE = {"name": "spin-150N", "steps": [{"type": "touchdown", "force_n": 150},
                                         {"type": "disk_speed", "rpm": 60, "duration_s": 3},
                                         {"type": "lift_off"}]}
COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}
PERIOD_S = 0.002
BLOCK_ROWS = 500


@pytest.fixture(scope="module")
def client(module_db_url):
    app = create_app(Store(module_db_url), load_rig(None), "fast")
    with local_client(app) as c:
        yield c


@pytest.fixture(scope="module")
def archive(client, module_db_url):
    """The runs a test stores itself: another rig's on the same database (any rig's run is
    read by id), so the console's queue never offers them to its loop."""
    store = Store(module_db_url, rig_name="archive")
    yield store
    store.close()


def rows(n: int, width: int = len(COLUMNS)) -> np.ndarray:
    """n trace rows of `width` columns with known values: a friction coefficient of
    0.3 + 0.1 sin(t) that is empty (no contact) for the first second, sliding at 0.5 m/s,
    temperatures rising 1 K/s from 20/21/22 degC."""
    t = np.arange(n) * PERIOD_S
    out = np.zeros((n, width))
    out[:, COL["t_s"]] = t
    out[:, COL["normal_force_n"]] = 40.0
    mu = 0.3 + 0.1 * np.sin(t)
    mu[t < 1.0] = np.nan
    out[:, COL["friction_coefficient"]] = mu
    if width > FIRST_TRACE_COLUMNS:
        out[:, COL["sliding_speed_m_s"]] = 0.5
        out[:, COL["sliding_distance_m"]] = 0.5 * t
        for k, name in enumerate(("specimen_temp_c", "disk_temp_c", "load_cell_temp_c")):
            out[:, COL[name]] = 20.0 + k + t
    return out


def store_run(store: Store, data: np.ndarray, test: dict | None = None,
              end: str | None = "completed", results: dict | None = None) -> int:
    """A run put into the store as the recorder would (blocks of 500 rows), fast."""
    run_id = store.create_run(RECIPE, {}, seed=3, test=test)["id"]
    if end is None:
        return run_id
    store.set_status(run_id, "running")
    append(store, run_id, data, 0)
    if results is not None:
        store.set_results(run_id, results["figures"], results.get("points"), results.get("fit"))
    store.set_status(run_id, end, summary={"status": end, "duration_s": len(data) * PERIOD_S,
                                           "samples": len(data), "steps": []})
    return run_id


def append(store: Store, run_id: int, data: np.ndarray, first_block: int) -> None:
    blocks = [(first_block + i, data[j:j + BLOCK_ROWS])
              for i, j in enumerate(range(0, len(data), BLOCK_ROWS))]
    store.append_trace_blocks(run_id, blocks)


def bin_means(data: np.ndarray, column: str, per: int) -> list[float | None]:
    """What the server should send: the mean over each `per` rows of the stored (float32
    except t_s) values, nan left out."""
    col = data[:, COL[column]]
    if column != "t_s":
        col = col.astype(np.float32).astype(np.float64)
    out = []
    for i in range(0, len(col), per):
        chunk = col[i:i + per]
        chunk = chunk[~np.isnan(chunk)]
        out.append(float(chunk.mean()) if len(chunk) else None)
    return out


def close(got: list, want: list, tol: float) -> bool:
    assert len(got) == len(want)
    return all((g is None and w is None) or (g is not None and w is not None
                                              and abs(g - w) <= tol)
               for g, w in zip(got, want, strict=True))


def test_two_runs_side_by_side_decimated_to_the_bound(client, archive):
    store = archive
    new_data = rows(12_345)  # 24.7 s: 13 rows a bin, 950 bins
    fit = {"mu_static": 0.45, "mu_coulomb": 0.3, "stribeck_speed_m_s": 0.05, "exponent": 2.0,
           "mu_viscous_s_per_m": 0.01, "rms_residual": 0.004}
    figures = [{"index": 0, "type": "touchdown", "start_s": 0.0, "end_s": 1.0, "figures": {},
                "error": None},
               {"index": 1, "type": "disk_speed", "start_s": 1.0, "end_s": 24.7,
                "figures": {"mu_mean": 0.31, "mu_std": 0.07, "sliding_distance_m": 11.85},
                "error": None, "plot": {"mu_vs_distance": {"sliding_distance_m": [0, 1],
                                                           "friction_coefficient": [0.3, 0.3]}}}]
    new = store_run(store, new_data, TEST, results={
        "figures": figures, "fit": fit,
        "points": {"sliding_speed_m_s": [0.01, 0.02, 0.04],
                   "friction_coefficient": [0.44, 0.41, None]}})
    old_data = rows(3000, FIRST_TRACE_COLUMNS)  # a run stored before the new columns
    old = store_run(store, old_data)

    r = client.get("/api/compare", params={"ids": f"{new},{old}"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["max_points"] == MAX_POINTS
    a, b = body["runs"]
    assert (a["id"], b["id"]) == (new, old)  # in the order asked for

    # the first run: metadata, figures, Stribeck curve, and series of 950 bin means
    assert a["test"] == TEST and b["test"] is None
    assert a["recipe_name"] == "spin-150N" and a["status"] == "completed"
    assert a["duration_s"] == pytest.approx(12_345 * PERIOD_S)
    assert a["started_at"] and a["ended_at"] and a["created_at"]
    assert [s["index"] for s in a["steps"]] == [0, 1]
    assert a["steps"][1]["figures"]["mu_mean"] == 0.31
    assert "plot" not in a["steps"][1]  # the steps' own plots stay out of the comparison
    assert a["stribeck_fit"] == fit
    assert a["stribeck_points"]["friction_coefficient"] == [0.44, 0.41, None]
    s = a["series"]
    assert s["rows"] == 12_345 and s["rows_per_bin"] == 13
    mu = s["mu_vs_distance"]
    assert len(mu["sliding_distance_m"]) == len(mu["friction_coefficient"]) == 950
    assert close(mu["sliding_distance_m"], bin_means(new_data, "sliding_distance_m", 13), 1e-4)
    assert close(mu["friction_coefficient"], bin_means(new_data, "friction_coefficient", 13),
                 1e-5)
    # the first second had no contact: empty, not a made-up number
    assert mu["friction_coefficient"][:38] == [None] * 38
    assert mu["friction_coefficient"][39] is not None
    temps = s["temperatures"]
    assert close(temps["t_s"], bin_means(new_data, "t_s", 13), 1e-6)
    assert temps["t_s"][0] == pytest.approx(6 * PERIOD_S)  # the mean of rows 0..12
    for name in ("specimen_temp_c", "disk_temp_c", "load_cell_temp_c"):
        assert close(temps[name], bin_means(new_data, name, 13), 1e-3), name
    assert s["sliding_distance_m"] == pytest.approx(0.5 * 12_344 * PERIOD_S, abs=1e-4)
    assert s["max_temp_c"]["load_cell_temp_c"] == pytest.approx(22 + 12_344 * PERIOD_S,
                                                                abs=1e-3)

    # the old run: its force and time are there, what it never recorded is null
    s = b["series"]
    assert s["rows"] == 3000 and s["rows_per_bin"] == 3
    assert s["mu_vs_distance"] is None and s["temperatures"] is None
    assert s["sliding_distance_m"] is None
    assert s["max_temp_c"] == {"specimen_temp_c": None, "disk_temp_c": None,
                               "load_cell_temp_c": None}
    assert b["steps"] == [] and b["stribeck_points"] is None and b["stribeck_fit"] is None


def test_a_long_run_is_cut_to_the_bound(client, archive):
    """Every series of a run of any length has at most MAX_POINTS points."""
    store = archive
    n = 14 * MAX_POINTS + 3  # just over 14 rows a bin: 15 rows a bin, 934 bins
    run_id = store_run(store, rows(n))
    s = client.get("/api/compare", params={"ids": str(run_id)}).json()["runs"][0]["series"]
    per = math.ceil(n / MAX_POINTS)
    assert s["rows_per_bin"] == per
    assert len(s["temperatures"]["t_s"]) == math.ceil(n / per) <= MAX_POINTS
    assert len(s["mu_vs_distance"]["friction_coefficient"]) <= MAX_POINTS


def test_a_run_without_data_and_a_growing_run(client, archive):
    """A run that failed before it started has no series (nulls, no 5xx); a running run's
    series follow its rows (the server's cache does not keep an old answer)."""
    store = archive
    never = store_run(store, rows(0), end=None)
    store.set_status(never, "failed", reason="refused by the control process")
    data = rows(2000)
    growing = store_run(store, data, end=None)
    store.set_status(growing, "running")
    append(store, growing, data[:1000], 0)

    first = client.get("/api/compare", params={"ids": f"{never},{growing}"}).json()["runs"]
    assert first[0]["status"] == "failed" and first[0]["duration_s"] is None
    assert first[0]["series"]["rows"] == 0
    assert first[0]["series"]["mu_vs_distance"] is None
    assert first[0]["series"]["temperatures"] is None
    assert first[1]["series"]["rows"] == 1000
    assert first[1]["series"]["sliding_distance_m"] == pytest.approx(0.5 * 999 * PERIOD_S,
                                                                     abs=1e-4)
    append(store, growing, data[1000:], 2)
    again = client.get("/api/compare", params={"ids": str(growing)}).json()["runs"][0]
    assert again["series"]["rows"] == 2000
    assert again["series"]["sliding_distance_m"] == pytest.approx(0.5 * 1999 * PERIOD_S,
                                                                  abs=1e-4)


@pytest.mark.parametrize("ids,says", [
    ("", "1 to 10 run ids"),
    (",".join(str(i) for i in range(1, MAX_RUNS + 2)), "got 11"),
    ("1,,2", "integer from 1"),
    ("1,x", "'x'"),
    ("0", "got '0'"),
    ("1.5", "'1.5'"),
    ("-3", "'-3'"),
    (str(2**63), "integer from 1 to 9223372036854775807"),
    ("1,1", "run 1 is listed twice"),
    ("١", "integer from 1"),  # an Arabic-Indic digit: isdigit() but not an id
    ("1, 2", "(digits only), got ' 2'"),
])
def test_a_bad_list_is_422_naming_ids(client, ids, says):
    r = client.get("/api/compare", params={"ids": ids})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["query", "ids"]
    assert says in error["msg"], error["msg"]


def test_the_document_says_what_ids_look_like(client):
    spec = client.get("/openapi.json").json()
    (param,) = spec["paths"]["/api/compare"]["get"]["parameters"]
    assert param["name"] == "ids" and param["required"] is True
    pattern = re.compile(param["schema"]["pattern"])
    assert pattern.match("3,7,12") and pattern.match(str(2**63 - 1))
    for bad in ("", "1,", "1, 2", "a", ",".join(["1"] * (MAX_RUNS + 1)), "1" * 20):
        assert not pattern.match(bad), bad


def test_missing_or_repeated_ids_are_422(client):
    r = client.get("/api/compare")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "ids"]
    r = client.get("/api/compare?ids=1&ids=2")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "ids"]


def test_an_unknown_run_is_404_naming_it(client, archive):
    known = store_run(archive, rows(10))
    r = client.get("/api/compare", params={"ids": f"{known},987654"})
    assert r.status_code == 404
    assert r.json()["detail"] == "no run 987654"


def test_a_real_run_compared(client):
    """A run of the simulated rig through the console: the comparison's series end where
    its trace ends."""
    run = client.post("/api/runs", json={"recipe": RECIPE, "seed": 1,
                                         "test": {"specimen": {"material": "PTFE"}}})
    assert run.status_code == 201, run.text
    run_id = run.json()["id"]
    got = wait_for(f"run {run_id} to end", lambda: client.get(f"/api/runs/{run_id}").json(),
                   lambda run: run["status"] not in ("queued", "running"), 120, interval_s=0.1)
    assert got["status"] == "completed", got["reason"]
    c = client.get("/api/compare", params={"ids": str(run_id)}).json()["runs"][0]
    assert c["test"]["specimen"] == {"material": "PTFE"}
    s = c["series"]
    assert s["rows"] == got["summary"]["samples"]
    last = list(client.app.state.console.store.iter_trace_rows(run_id))[-1][-1]
    assert s["sliding_distance_m"] == pytest.approx(last[COL["sliding_distance_m"]], rel=1e-6)
    # 3 s at 60 rpm on the track: the distance grows, μ is there once in contact
    distance = [d for d in s["mu_vs_distance"]["sliding_distance_m"] if d is not None]
    assert distance == sorted(distance) and distance[-1] > 1.0
    assert any(m is not None and 0 < m < 2 for m in s["mu_vs_distance"]["friction_coefficient"])
    assert len(s["temperatures"]["t_s"]) <= MAX_POINTS


def test_an_ended_run_keeps_its_series_and_a_comparison_reads_it(client, monkeypatch):
    """The console keeps an ended run's decimated series (made off its own thread), so a
    comparison of long runs reads a few kB each, not their traces; a kept series whose rows
    are no longer the trace's is made again."""
    store = client.app.state.console.store
    run_id = client.post("/api/runs", json={"recipe": RECIPE, "seed": 2}).json()["id"]
    wait_until(lambda: store.get_series(run_id) is not None, 120,  # kept once the run ended
               lambda: f"run {run_id}'s series kept (run {store.get_run(run_id)['status']})")
    kept = store.get_series(run_id)
    assert store.get_run(run_id)["status"] == "completed"
    assert kept["rows"] == store.trace_row_count(run_id) > 1000

    import tribo.server.results.series as series

    def no_trace_read(*args, **kwargs):
        raise AssertionError("the trace was read again")

    monkeypatch.setattr(series, "binned_means", no_trace_read)
    got = client.get("/api/compare", params={"ids": str(run_id)})
    assert got.status_code == 200 and got.json()["runs"][0]["series"] == kept
    monkeypatch.undo()
    store.set_series(run_id, {**kept, "rows": kept["rows"] - 1})  # stale: made again
    again = client.get("/api/compare", params={"ids": str(run_id)}).json()["runs"][0]
    assert again["series"] == kept and store.get_series(run_id) == kept

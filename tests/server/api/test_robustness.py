"""GET /api/rig/robustness and its /check: the loci of the active rig model or of a stored
version, strict query parameters, refusals as 404/409/422 and never a 5xx."""

from __future__ import annotations

import pytest

from tribo.controller.sim.rig_file import exact_parameters, load_rig
from tribo.server.console.rig_model import rig_key

OMEGA0_87_STIFFNESS_N_PER_M = 87.0**2 * (2 * 3.141592653589793e3) ** 2 * 2e-4


def store_version(client, stiffness_n_per_m: float | None = None, fitted: bool = False) -> int:
    """A rig-model version of the reference rig (its exact parameters), stored."""
    body = exact_parameters(load_rig(None)).model_dump(mode="json")
    if stiffness_n_per_m is not None:
        body["vertical"]["effective_stiffness_n_per_m"] = stiffness_n_per_m
    body["suspension"]["fitted"] = fitted
    console = client.app.state.console
    return console.store.create_model_version(rig_key(console.rig_setup.rig), None, body,
                                              {"note": "stored by the test"})["id"]


def test_the_active_models_loci_and_limits(client) -> None:
    r = client.get("/api/rig/robustness")
    assert r.status_code == 200, r.text
    out = r.json()
    assert set(out) == {"model_version_id", "model", "controller", "limits", "fig6", "fig7",
                        "warnings"}
    assert out["model_version_id"] is None and out["model"]["source"] == "nominal"
    assert out["model"]["omega0_rad_s"] == pytest.approx(35.588, abs=1e-3)
    lim = out["limits"]
    assert lim["tuning"] == "damping_optimum" and lim["refusal"] is None
    assert lim["stability_limit_omega0_rad_s"] == pytest.approx(85.387, abs=2e-3)
    assert lim["feasibility_limit_omega0_rad_s"] == pytest.approx(88.388, abs=1e-3)
    assert out["fig6"]["crossover_omega0_rad_s"] == pytest.approx(76.605, abs=0.01)
    f7 = out["fig7"]
    assert f7["unstable_when_tuned"] == "below_true"
    assert f7["stable_stiffness_factor_range"][0] is None
    assert f7["stable_stiffness_factor_range"][1] == pytest.approx(7.372, abs=5e-3)
    assert len(f7["locus"]["branches"]) == 4 and out["warnings"] == []
    so = client.get("/api/rig/robustness", params={"method": "symmetrical_optimum"}).json()
    assert so["limits"]["tuning"] == so["fig7"]["tuning"] == "symmetrical_optimum"
    assert so["limits"]["stability_limit_omega0_rad_s"] == pytest.approx(270.99, abs=0.02)


def test_a_stored_version_and_a_refused_one(client) -> None:
    vid = store_version(client, 2e7)
    out = client.get("/api/rig/robustness", params={"version_id": vid}).json()
    assert out["model_version_id"] == vid and out["model"]["source"] == "identified"
    assert out["model"]["stiffness_n_per_m"] == 2e7
    refused = store_version(client, OMEGA0_87_STIFFNESS_N_PER_M)
    r = client.get("/api/rig/robustness", params={"version_id": refused})
    assert r.status_code == 200, r.text
    out = r.json()
    assert "stability limit Omega0 = 85.39 rad/s" in out["limits"]["refusal"]
    assert out["fig7"]["refusal"] == out["limits"]["refusal"] == out["warnings"][0]
    assert out["fig7"]["stable_stiffness_factor_range"] is None
    check = client.get("/api/rig/robustness/check", params={"version_id": refused}).json()
    assert check["cases"] == [] and check["refusal"] and not check["consistent"]


def test_a_version_of_another_suspension_conflicts(client) -> None:
    vid = store_version(client, fitted=True)
    for path in ("/api/rig/robustness", "/api/rig/robustness/check"):
        r = client.get(path, params={"version_id": vid})
        assert r.status_code == 409 and "suspension" in r.json()["detail"]


@pytest.mark.parametrize("path", ["/api/rig/robustness", "/api/rig/robustness/check"])
def test_query_parameters_are_strict(client, path: str) -> None:
    r = client.get(path, params={"version_id": 987654})
    assert r.status_code == 404 and "987654" in r.json()["detail"]
    for params, field in (({"version_id": 0}, "version_id"),
                          ({"version_id": "abc"}, "version_id"),
                          ({"version_id": 2**63}, "version_id"),
                          ({"method": "pid"}, "method")):
        r = client.get(path, params=params)
        assert r.status_code == 422, (params, r.text)
        assert [e["loc"] for e in r.json()["detail"]] == [["query", field]]
    if path.endswith("check"):
        r = client.get(path, params={"plant": "linear"})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "plant"]


def test_the_time_domain_check(client) -> None:
    r = client.get("/api/rig/robustness/check")
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["plant"] == "rig" and out["model_version_id"] is None
    assert [c["stiffness_factor"] for c in out["cases"]] == [0.5, 2.0]
    assert all(c["agrees"] for c in out["cases"]) and out["consistent"]
    soft, stiff = out["cases"]
    assert stiff["predicted"]["pair_damping_ratio"] < soft["predicted"]["pair_damping_ratio"]
    assert stiff["simulated"]["speed_rebound_pct"] > soft["simulated"]["speed_rebound_pct"]
    ideal = client.get("/api/rig/robustness/check", params={"plant": "ideal"}).json()
    assert ideal["plant"] == "ideal" and ideal["consistent"]


def test_tuning_route_carries_the_warnings(client) -> None:
    out = client.get("/api/tuning").json()
    assert out["warnings"] == [] and out["omega0_rad_s"] == pytest.approx(35.588, abs=1e-3)


def test_a_version_of_another_rig_conflicts(client) -> None:
    """A version identified on another rig configuration is not analysed with the current
    rig's facts: 409, as activating it is."""
    body = exact_parameters(load_rig(None)).model_dump(mode="json")
    vid = client.app.state.console.store.create_model_version("another-rig", None, body,
                                                              None)["id"]
    for path in ("/api/rig/robustness", "/api/rig/robustness/check"):
        r = client.get(path, params={"version_id": vid})
        assert r.status_code == 409, r.text
        assert r.json()["detail"] == (f"rig-model version {vid} was identified on another rig "
                                      "configuration than the current one")


@pytest.mark.parametrize("raw_body", ["'not json{'", "'\"garbage\"'", "'[1, 2]'", "'{}'"])
def test_a_stored_body_that_is_garbage_conflicts_never_a_5xx(client, raw_body: str) -> None:
    import sqlalchemy as sa

    vid = store_version(client)
    store = client.app.state.console.store
    if raw_body == "'not json{'" and store.engine.dialect.name == "postgresql":
        pytest.skip("PostgreSQL's json type refuses such a row itself")
    with store.engine.begin() as conn:
        conn.execute(sa.text(f"UPDATE rig_model_versions SET body = {raw_body} WHERE id = :i"),
                     {"i": vid})
    for path in ("/api/rig/robustness", "/api/rig/robustness/check"):
        r = client.get(path, params={"version_id": vid})
        assert r.status_code == 409, r.text
        assert r.json()["detail"].startswith(f"rig-model version {vid} is not a valid model")

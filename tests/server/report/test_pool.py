"""The report pool (server/report/pool.py): one build for many askers, the file cached
per run, 429 beyond the queue, a changed record built again."""

from __future__ import annotations

import asyncio

import pytest

from tribo.server.report.pool import Busy, ReportPool


def test_many_askers_share_one_build_and_the_next_ask_is_served_from_the_cache(lab):
    pool = ReportPool(lab.store, workers=1, queue=0)
    run = lab.run

    async def ask(n: int):
        return await asyncio.gather(*(pool.file(run, "report.html") for _ in range(n)))

    try:
        paths = asyncio.run(ask(4))
        assert len(set(paths)) == 1 and pool.built == 1
        assert "<html" in paths[0].read_text().lower()
        again = asyncio.run(ask(1))
        assert again == paths[:1] and pool.built == 1  # from the cache
        changed = {**run, "notes": "a record that changed"}
        asyncio.run(pool.file(changed, "report.html"))
        assert pool.built == 2  # a changed record is a new file
    finally:
        pool.close()


def test_beyond_the_workers_and_the_queue_the_ask_is_refused_with_a_retry_time(lab):
    pool = ReportPool(lab.store, workers=1, queue=1)

    async def three_kinds():
        first = asyncio.ensure_future(pool.file(lab.run, "report.html"))
        second = asyncio.ensure_future(pool.file(lab.run, "report.pdf"))
        await asyncio.sleep(0)  # both are in hand: one building, one waiting
        with pytest.raises(Busy) as refused:
            await pool.file(lab.run, "bundle.zip")
        assert pool.busy() == 2
        await asyncio.gather(first, second)
        return refused.value

    try:
        refused = asyncio.run(three_kinds())
        assert refused.retry_after_s > 0 and "at most 1 at once and 1 waiting" in str(refused)
        assert pool.busy() == 0
    finally:
        pool.close()


def test_the_route_answers_429_with_retry_after_when_the_pool_is_full(lab, monkeypatch):
    pool = lab.client.app.state.reports

    async def full(run, kind):
        raise Busy("10 reports or bundles are being built or wait (at most 2 at once and 8 "
                   "waiting): try again in 30 s", 30)

    monkeypatch.setattr(pool, "file", full)
    r = lab.client.get(f"/api/runs/{lab.run['id']}/bundle.zip")
    assert r.status_code == 429 and r.headers["retry-after"] == "30"
    assert "at most 2 at once" in r.json()["detail"]
    spec = lab.client.get("/openapi.json").json()
    for name in ("report.html", "report.pdf", "bundle.zip"):
        assert "429" in spec["paths"][f"/api/runs/{{run_id}}/{name}"]["get"]["responses"]

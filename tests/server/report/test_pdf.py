"""GET /api/runs/{id}/report.pdf: every page renders (pypdfium2), the plots are drawn,
and its text (pypdf) holds the materials, the load and the friction statistics."""

from __future__ import annotations

import io

import numpy as np
import pypdfium2 as pdfium
from pypdf import PdfReader

from tests.server.report.conftest import TEST
from tribo.server.api.run_metadata import TestMetadata
from tribo.server.report import present
from tribo.server.storage import Store


def _pdf(lab, run_id: int) -> bytes:
    r = lab.client.get(f"/api/runs/{run_id}/report.pdf")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/pdf"
    assert r.headers["content-disposition"] == f'inline; filename="run-{run_id}-report.pdf"'
    return r.content


def _rgb(page) -> np.ndarray:
    return np.asarray(page.render(scale=2).to_pil().convert("RGB")).astype(int)


def test_the_pdf_renders_with_its_plots(lab):
    pdf = pdfium.PdfDocument(_pdf(lab, lab.run["id"]))
    try:
        texts = [page.get_textpage().get_text_range() for page in pdf]
        assert len(pdf) >= 2
        for page in pdf:  # every page renders, and none is blank
            assert (_rgb(page).min(axis=2) < 200).mean() > 0.002
        captions = ["Friction coefficient against sliding distance",
                    "Normal force against time", "Temperatures against time",
                    "Stribeck curve: both branches by speed, their mean and fit"]
        for caption in captions:
            (i,) = [i for i, t in enumerate(texts) if caption in t]
            rgb = _rgb(pdf[i])
            # the curves are coloured (matplotlib's blue C0), the text black or grey
            blue = (rgb[:, :, 2] - rgb[:, :, 0] > 80).sum()
            assert blue > 500, caption
        text_only = [i for i, t in enumerate(texts) if not any(c in t for c in captions)]
        for i in text_only:
            assert (_rgb(pdf[i])[:, :, 2] - _rgb(pdf[i])[:, :, 0] > 80).sum() < 50
    finally:
        pdf.close()


def test_the_pdf_text_holds_materials_load_and_mu(lab):
    reader = PdfReader(io.BytesIO(_pdf(lab, lab.run["id"])))
    text = "\n".join(page.extract_text() for page in reader.pages)
    assert TEST["specimen"]["material"] in text
    assert TEST["counterface"]["material"] in text
    assert "Normal load (N)" in text and "100.0, 120.0" in text
    f = next(s for s in lab.run["summary"]["steps"] if s["type"] == "wear_test")["figures"]
    assert present.mu(f["mu_mean"]) in text and present.mu(f["mu_std"]) in text
    assert "μ mean" in text


def test_the_pdf_of_a_run_that_never_started(lab):
    text = "\n".join(p.extract_text() for p in PdfReader(io.BytesIO(
        _pdf(lab, lab.failed["id"]))).pages)
    assert "The run failed before it started" in text
    assert "Friction coefficient against sliding distance" not in text


def test_refusals(lab):
    assert lab.client.get("/api/runs/99999/report.pdf").status_code == 404
    assert lab.client.get(f"/api/runs/{lab.queued['id']}/report.pdf").status_code == 409


def test_the_longest_notes_a_test_takes_flow_over_pages(lab):
    """Notes at their 4000-character limit, one line each: a table row taller than a page
    (reportlab cannot place one unless it splits)."""
    other = Store(lab.store.engine.url, rig_name="notes-rig")
    try:
        notes = "a\n" * 2000
        TestMetadata.model_validate({"notes": notes})  # what the API accepts
        run = other.create_run(lab.run["recipe_snapshot"], lab.run["rig_snapshot"], seed=0,
                               test={"notes": notes})
        other.set_status(run["id"], "failed", reason="refused before it started")
        reader = PdfReader(io.BytesIO(_pdf(lab, run["id"])))
        assert len(reader.pages) >= 20  # 2000 lines of notes
        assert reader.pages[-1].extract_text().count("a") > 10
    finally:
        other.close()


def test_the_pdf_text_holds_the_loop_timing(lab):
    reader = PdfReader(io.BytesIO(_pdf(lab, lab.run["id"])))
    text = "\n".join(page.extract_text() for page in reader.pages)
    timing = lab.run["summary"]["loop_timing"]
    assert "Loop timing" in text and "Missed deadlines" in text
    assert present.fixed(timing["worst_period_ms"], 2) in text

"""The report as a PDF (reportlab's platypus): the same sections and plots as the HTML
page (`server.report.present`, `server.report.plots`), on A4.

The text is set in DejaVu Sans, the font matplotlib ships (so it is there wherever the
report's plots can be drawn): the PDF standard fonts have no μ, ² or ³.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import matplotlib
from reportlab import rl_config
from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle
from reportlab.lib.units import cm, inch
from reportlab.lib.utils import ImageReader
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont
from reportlab.platypus import (
    Flowable,
    KeepTogether,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

from tribo.server.report import present
from tribo.server.report.plots import SIZE_IN, Plot, plots

rl_config.useA85 = 0
"""Image streams in binary, not ASCII85: reportlab encodes ASCII85 in pure Python, a
second a report of four plots (the PDF is a binary download anyway)."""
FONT = "DejaVuSans"
FONT_BOLD = "DejaVuSans-Bold"
MARGIN = 2 * cm
"""Page margins (chosen: the usual 2 cm of a printed lab report)."""


def _register_fonts() -> None:
    if FONT in pdfmetrics.getRegisteredFontNames():
        return
    folder = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
    pdfmetrics.registerFont(TTFont(FONT, str(folder / "DejaVuSans.ttf")))
    pdfmetrics.registerFont(TTFont(FONT_BOLD, str(folder / "DejaVuSans-Bold.ttf")))
    pdfmetrics.registerFontFamily(FONT, normal=FONT, bold=FONT_BOLD)


_STYLES: dict[str, ParagraphStyle] = {}


def _styles() -> dict[str, ParagraphStyle]:
    if not _STYLES:
        _register_fonts()
        _STYLES.update({
            "title": ParagraphStyle("title", fontName=FONT_BOLD, fontSize=14, leading=18,
                                    spaceAfter=4),
            "made": ParagraphStyle("made", fontName=FONT, fontSize=8, leading=10,
                                   textColor=colors.HexColor("#57606a"), spaceAfter=6),
            "h2": ParagraphStyle("h2", fontName=FONT_BOLD, fontSize=10.5, leading=13,
                                 spaceBefore=10, spaceAfter=4),
            "cell": ParagraphStyle("cell", fontName=FONT, fontSize=8, leading=10),
            "head": ParagraphStyle("head", fontName=FONT_BOLD, fontSize=8, leading=10),
            "label": ParagraphStyle("label", fontName=FONT, fontSize=8, leading=10,
                                    textColor=colors.HexColor("#57606a")),
            "note": ParagraphStyle("note", fontName=FONT, fontSize=8.5, leading=11,
                                   backColor=colors.HexColor("#fff8c5"), borderPadding=4,
                                   spaceBefore=2, spaceAfter=6),
            "caption": ParagraphStyle("caption", fontName=FONT, fontSize=8, leading=10,
                                      textColor=colors.HexColor("#57606a"), spaceAfter=8),
        })
    return _STYLES


class _Raster(Flowable):
    """A plot's pixels drawn at a size on the page (platypus's Image wants a file)."""

    def __init__(self, image: Any, width: float, height: float) -> None:
        super().__init__()
        self.image, self.width, self.height = ImageReader(image), width, height

    def wrap(self, avail_width: float, avail_height: float) -> tuple[float, float]:
        return self.width, self.height

    def draw(self) -> None:
        self.canv.drawImage(self.image, 0, 0, self.width, self.height)


def _p(value: str, style: str) -> Paragraph:
    return Paragraph(escape(value).replace("\n", "<br/>"), _styles()[style])


_GRID = TableStyle([("VALIGN", (0, 0), (-1, -1), "TOP"),
                    ("LINEBELOW", (0, 0), (-1, -1), 0.25, colors.HexColor("#d0d7de")),
                    ("LEFTPADDING", (0, 0), (-1, -1), 2), ("RIGHTPADDING", (0, 0), (-1, -1), 4),
                    ("TOPPADDING", (0, 0), (-1, -1), 1.5),
                    ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5)])


def _section(s: dict[str, Any], drawn: list[Plot], width: float) -> list[Any]:
    out: list[Any] = [_p(s["title"], "h2")]
    if s["kind"] == "pairs":
        rows = [[_p(label, "label"), _p(value, "cell")] for label, value in s["rows"]]
        # a row may split across pages: a test's notes can be taller than a page
        out.append(Table(rows, colWidths=[0.38 * width, 0.62 * width], style=_GRID,
                         hAlign="LEFT", splitInRow=1))
    elif s["kind"] == "table":
        if not s["rows"]:
            out.append(_p(s["empty"], "label"))
        else:
            rows = [[_p(h, "head") for h in s["header"]]]
            rows += [[_p(cell, "cell") for cell in row] for row in s["rows"]]
            out.append(Table(rows, repeatRows=1, style=_GRID, hAlign="LEFT",
                             colWidths=_widths(s, width)))
    elif s["kind"] == "note":
        out.append(_p(s["detail"] or s["text"], "note"))
    elif s["kind"] == "plots":
        if not drawn:
            out.append(_p("Nothing to plot.", "label"))
        for p in drawn:
            height = width * SIZE_IN[1] / SIZE_IN[0]
            out.append(KeepTogether([_Raster(p.raster(), width, height),
                                     _p(p.title, "caption")]))
    return out


def _widths(s: dict[str, Any], width: float) -> list[float] | None:
    """Column widths: the recipe's parameters and the figures' names get the room."""
    n = len(s["header"])
    if s["id"] == "recipe":
        return [0.08 * width, 0.2 * width, 0.72 * width]
    if s["id"] == "friction":
        return [w * width for w in (0.07, 0.19, 0.12, 0.13, 0.12, 0.1, 0.1, 0.17)]
    if s["id"] == "figures":
        return [0.08 * width, 0.18 * width, 0.42 * width, 0.2 * width, 0.12 * width]
    return [width / n] * n


def render_pdf(content: dict[str, Any], drawn: list[Plot] | None = None) -> bytes:
    """The PDF of `content` (`server.report.content.build_content`); `drawn`: its plots
    when the caller has drawn them already."""
    drawn = plots(content) if drawn is None else drawn
    styles = _styles()
    buf = io.BytesIO()
    title = present.title(content)
    doc = SimpleDocTemplate(buf, pagesize=A4, leftMargin=MARGIN, rightMargin=MARGIN,
                            topMargin=MARGIN, bottomMargin=MARGIN, title=title,
                            author=content["software"]["name"],
                            creator=f"{content['software']['name']} "
                                    f"{content['software']['version']}")
    width = A4[0] - 2 * MARGIN
    story: list[Any] = [Paragraph(escape(title), styles["title"]),
                        _p(f"Made {present.when(content['generated_at'])} by "
                           f"{content['software']['name']} {content['software']['version']} "
                           f"from {content['origin']}.", "made")]
    for s in present.sections(content):
        story += _section(s, drawn, width)
    story.append(Spacer(1, 0.1 * inch))

    def footer(canvas: Any, doc: Any) -> None:
        canvas.saveState()
        canvas.setFont(FONT, 7)
        canvas.setFillColor(colors.HexColor("#57606a"))
        canvas.drawString(MARGIN, MARGIN / 2, title)
        canvas.drawRightString(A4[0] - MARGIN, MARGIN / 2, f"page {doc.page}")
        canvas.restoreState()

    doc.build(story, onFirstPage=footer, onLaterPages=footer)
    return buf.getvalue()

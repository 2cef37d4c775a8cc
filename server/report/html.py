"""The report as one HTML page that stands alone: styles in the page, plots inline as
SVG, no script (the console's Content-Security-Policy allows its own scripts only, and
inline styles: `server.api.security.CSP`), so it is the same page served, saved, mailed
or put in the bundle. A long reason opens on demand with <details>, which needs no script.
"""

from __future__ import annotations

from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape
from markupsafe import Markup

from tribo.server.report import present
from tribo.server.report.plots import Plot, plots

_ENV = Environment(loader=PackageLoader("tribo.server.report", "templates"),
                   autoescape=select_autoescape(["html"]), trim_blocks=True,
                   lstrip_blocks=True)
"""Autoescaped: every value of the run (materials, notes, reasons) is text, never markup."""


def render_html(content: dict[str, Any], drawn: list[Plot] | None = None) -> str:
    """The page of `content` (`server.report.content.build_content`); `drawn`: its plots
    when the caller has drawn them already (the bundle draws once for HTML and PDF)."""
    drawn = plots(content) if drawn is None else drawn
    software = f"{content['software']['name']} {content['software']['version']}"
    return _ENV.get_template("report.html").render(
        title=present.title(content), sections=present.sections(content),
        made=present.when(content["generated_at"]), software=software,
        origin=content["origin"],
        # the SVG is matplotlib's, drawn from numbers; its text is escaped by matplotlib
        plots=[{"id": p.id, "title": p.title, "svg": Markup(p.svg())} for p in drawn])

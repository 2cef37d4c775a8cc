"""`tribo report DIR`: the test report of a headless run's folder (`tribo run --out DIR`),
written beside its files as DIR/report.html and DIR/report.pdf: the same content and
layout as the console's `GET /api/runs/{id}/report.html` and `.pdf`."""

from __future__ import annotations

import argparse
from pathlib import Path

from tribo.server.cli.input import InputError


def cmd_report(args: argparse.Namespace) -> int:
    """Write DIR's report; a folder that is not a run's, or whose files cannot be read, is
    refused with one line (exit 2) and nothing is written."""
    # lazy: matplotlib and reportlab take a second, which no other command pays
    from tribo.server.report.content import build_content, from_folder
    from tribo.server.report.html import render_html
    from tribo.server.report.pdf import render_pdf
    from tribo.server.report.plots import plots

    folder = Path(args.dir)
    try:
        content = build_content(from_folder(folder))
    except (OSError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
        raise InputError([f"{folder}: {exc}" if str(folder) not in str(exc)
                          else str(exc)]) from None
    drawn = plots(content)
    html, pdf = render_html(content, drawn), render_pdf(content, drawn)
    (folder / "report.html").write_text(html, encoding="utf-8")
    (folder / "report.pdf").write_bytes(pdf)
    print(f"report of {content['run']['status']} run ({content['run']['samples']} samples) "
          f"-> {folder / 'report.html'}, {folder / 'report.pdf'}")
    return 0

def register(sub: argparse._SubParsersAction) -> None:
    """Add `tribo report` to the command line's subcommands."""
    p = sub.add_parser("report", help="write a headless run's test report (HTML and PDF)",
                       description="Read a `tribo run --out DIR` folder (summary.json, "
                       "trace.csv, stribeck.csv and, when present, metadata.json) and write "
                       "DIR/report.html and DIR/report.pdf: the test section, the conditions "
                       "(load, speed, track radius, sliding distance, duration), the friction "
                       "coefficient per step, wear, temperatures, the Stribeck fit, the "
                       "recipe, the tuning and the plots. Exit 2 with one line when DIR is "
                       "not a run's folder or a file of it cannot be read.")
    p.add_argument("dir", metavar="DIR", help="the folder of a headless run")
    p.set_defaults(func=cmd_report)

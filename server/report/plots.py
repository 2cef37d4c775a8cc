"""The report's plots, drawn once with matplotlib (Agg, no display) from the content's
decimated series: SVG for the HTML page, PNG for the PDF.

Figures are built on `matplotlib.figure.Figure` directly, not through pyplot (no global
figure registry); matplotlib's style (rcParams) is global all the same, so drawing holds
one lock (`_styled`): concurrent reports draw one after the other.
"""

from __future__ import annotations

import contextlib
import io
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import matplotlib

matplotlib.use("Agg")  # before anything imports pyplot: a server has no display

import numpy as np  # noqa: E402
from matplotlib import rc_context  # noqa: E402  (only through _styled)
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PIL import Image  # noqa: E402

from tribo.controller.stribeck import stribeck_mu  # noqa: E402
from tribo.server.report.present import TEMPERATURE_LABELS  # noqa: E402

SIZE_IN = (7.0, 3.0)
"""Width and height of a plot, inches: the text width of an A4 page with 2 cm margins."""
RASTER_DPI = 150
"""The PDF's plots, pixels per inch: sharp enough printed, and drawn and embedded fast
(chosen: 1050 x 450 pixels a plot)."""
MARGINS = {"left": 0.085, "right": 0.985, "bottom": 0.15, "top": 0.97}
"""Fixed margins (fractions of the figure) for the axis labels of SIZE_IN: a layout
engine would draw each figure twice or more to find them (chosen to fit 8 pt labels)."""
FIT_POINTS = 200
"""Points of the drawn Stribeck fit over the measured speed range."""
STYLE = {"font.size": 8, "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 0.9,
         "svg.fonttype": "none", "axes.spines.top": False, "axes.spines.right": False}
"""svg.fonttype none: the SVG keeps its text as text (smaller, searchable, selectable)."""


_DRAWING = threading.RLock()


@contextlib.contextmanager
def _styled(style: dict[str, Any]) -> Iterator[None]:
    """matplotlib's global style for the drawing inside, one drawing at a time (a
    report's route runs in a thread pool)."""
    with _DRAWING, rc_context(style):
        yield


@dataclass
class Plot:
    id: str
    title: str
    figure: Figure

    def svg(self) -> str:
        """The plot as an <svg> element to put inline in an HTML page (no XML prolog);
        its ids salted with the plot's id so several plots on a page never share one."""
        buf = io.StringIO()
        with _styled({**STYLE, "svg.hashsalt": f"tribo-{self.id}"}):
            self.figure.savefig(buf, format="svg", metadata={"Date": None})
        text = buf.getvalue()
        return text[text.index("<svg"):]

    def raster(self) -> Image.Image:
        """The plot as an RGB image (for the PDF: no PNG to encode and decode again)."""
        with _styled(STYLE):
            self.figure.set_dpi(RASTER_DPI)
            canvas = FigureCanvasAgg(self.figure)
            canvas.draw()
            rgba = canvas.buffer_rgba()
            return Image.frombuffer("RGBA", (rgba.shape[1], rgba.shape[0]), rgba,
                                    "raw", "RGBA", 0, 1).convert("RGB")

    def png(self) -> bytes:
        buf = io.BytesIO()
        self.raster().save(buf, format="png")
        return buf.getvalue()


def _figure(xlabel: str, ylabel: str) -> tuple[Figure, Any]:
    with _styled(STYLE):
        fig = Figure(figsize=SIZE_IN)
        fig.subplots_adjust(**MARGINS)
        ax = fig.add_subplot()
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    return fig, ax


def _mu_vs_distance(series: dict[str, Any]) -> Plot | None:
    s = series.get("mu_vs_distance") or {}
    x, y = s.get("sliding_distance_m") or [], s.get("friction_coefficient") or []
    if not x:
        return None
    fig, ax = _figure("sliding distance (m)", "friction coefficient μ")
    with _styled(STYLE):
        ax.plot(x, y, color="C0")
    return Plot("mu_vs_distance", "Friction coefficient against sliding distance", fig)


def _normal_force(series: dict[str, Any]) -> Plot | None:
    s = series.get("normal_force") or {}
    ref = series.get("normal_force_ref") or {}
    if not s.get("t_s"):
        return None
    fig, ax = _figure("time (s)", "normal force (N)")
    with _styled(STYLE):
        ax.plot(s["t_s"], s["normal_force_n"], color="C0", label="measured")
        if ref.get("t_s"):
            ax.plot(ref["t_s"], ref["normal_force_ref_n"], color="C1", linestyle="--",
                    label="reference")
        ax.legend(loc="best")
    return Plot("normal_force", "Normal force against time", fig)


def _temperatures(series: dict[str, Any]) -> Plot | None:
    present = [(name, series[name]) for name in TEMPERATURE_LABELS
               if (series.get(name) or {}).get("t_s")]
    if not present:
        return None
    fig, ax = _figure("time (s)", "temperature (°C)")
    with _styled(STYLE):
        for i, (name, s) in enumerate(present):
            ax.plot(s["t_s"], s[name], color=f"C{i}", label=TEMPERATURE_LABELS[name])
        ax.legend(loc="best")
    return Plot("temperatures", "Temperatures against time", fig)


def _stribeck(stribeck: dict[str, Any] | None) -> Plot | None:
    if not stribeck:
        return None
    points = stribeck["points"]
    speeds = points["sliding_speed_m_s"]
    pairs = [(v, m) for v, m in zip(speeds, points["friction_coefficient"], strict=True)
             if v is not None and m is not None]
    if not pairs:
        return None
    v, m = np.array(pairs).T
    fig, ax = _figure("sliding speed (m/s)", "friction coefficient μ")
    with _styled(STYLE):
        # each branch by the direction of the speed's change, then their mean (the curve)
        for name, colour, marker, label in (("accelerating_mu", "C3", "^", "accelerating"),
                                            ("decelerating_mu", "C2", "v", "decelerating")):
            branch = [(s, b) for s, b in zip(speeds, points.get(name) or [], strict=False)
                      if s is not None and b is not None]
            if branch:
                bv, bm = np.array(branch).T
                ax.plot(bv, bm, linestyle="none", marker=marker, markersize=3, color=colour,
                        label=label)
        ax.plot(v, m, linestyle="none", marker=".", markersize=3, color="C0",
                label="mean of the branches")
        fit = stribeck["fit"]
        if fit and all(isinstance(fit.get(k), int | float) for k in (
                "mu_static", "mu_coulomb", "stribeck_speed_m_s", "exponent",
                "mu_viscous_s_per_m")):
            speed = np.linspace(float(v.min()), float(v.max()), FIT_POINTS)
            ax.plot(speed, stribeck_mu(speed, fit["mu_static"], fit["mu_coulomb"],
                                       fit["stribeck_speed_m_s"], fit["exponent"],
                                       fit["mu_viscous_s_per_m"]),
                    color="C1", label="fit")
        ax.legend(loc="best")
    return Plot("stribeck", "Stribeck curve: both branches by speed, their mean and fit", fig)


def plots(content: dict[str, Any]) -> list[Plot]:
    """The plots the content has data for, in the report's order (none for a run that
    never started)."""
    if not content["started"]:
        return []
    series = content["series"]
    made = [_mu_vs_distance(series), _normal_force(series), _temperatures(series),
            _stribeck(content["stribeck"])]
    return [p for p in made if p is not None]

"""The SVG x-y plot's axes in headless Chromium (the module as the dashboard loads it):
ticks end for any range, however close its ends are in floating point, and a plot of
such data draws instead of hanging the page."""

from __future__ import annotations

import math

import pytest

from tests.web.test_dashboard import open_dashboard


@pytest.mark.parametrize("lo, hi, expected", [
    (0.0, 1.0, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
    (-3.2, 7.9, [-2.5, 0.0, 2.5, 5.0, 7.5]),
    # a 0.5 step below the values' resolution (2 at 1e16): summing it never got past 1e16
    (1e16 - 0.1, 1e16 + 2.1, [1e16]),
    (-1e308, 1e308, [-1e308]),  # the span overflows: the low end alone
    (5.0, 5.0, [5.0]),
])
def test_ticks_end_for_any_range(page, live_server, lo, hi, expected):
    open_dashboard(page, live_server, "#/commissioning")
    got = page.evaluate("async ([lo, hi]) => (await import('/app/xyplot.js')).ticks(lo, hi)",
                        [lo, hi])
    assert got == pytest.approx(expected, rel=1e-12)
    assert all(math.isfinite(t) for t in got)


def test_a_plot_of_nearly_equal_large_values_draws(page, live_server):
    open_dashboard(page, live_server, "#/commissioning")
    drawn = page.evaluate("""async () => {
      const {xyPlot} = await import('/app/xyplot.js');
      const host = document.createElement('div');
      return xyPlot(host, {title: 't', series: [{label: 'a', x: [1e16, 1e16 + 2],
        y: [1, 2], color: '#fff'}]});
    }""")
    assert drawn == 2

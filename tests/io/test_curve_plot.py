# SPDX-License-Identifier: GPL-3.0-or-later
"""The curve PNG stays readable on a long polyline: markers thinned to what can be seen, and the
curvature axis clipped at the percentile (said on the plot), so one spike does not flatten the rest."""

import numpy as np
import pytest

import fairspline as fs

pytest.importorskip("matplotlib")
from fairspline.io import render  # noqa: E402


@pytest.fixture(scope="module")
def long_curve():
    """A closed-looking noisy loop of 2,000 points with one sharp kink: a spike of curvature."""
    s = np.linspace(0, 2 * np.pi, 2000)
    pts = np.c_[np.cos(s), np.sin(s)] * 50 + np.random.default_rng(1).normal(0, 0.005, (2000, 2))
    pts[1000] += [12.0, 0.0]  # the kink
    return pts, fs.interpolate_curve(pts[::5])


def _markers(ax, marker):
    return [len(line.get_xdata()) for line in ax.lines if line.get_marker() == marker]


def test_markers_are_thinned_and_the_legend_says_so(long_curve):
    pts, fit = long_curve
    fig = render._curve_figure(pts, fit, "", 8, 0.0, 120)
    a, _ = fig.axes
    assert _markers(a, "x") == [120]
    labels = [t.get_text() for t in a.get_legend().get_texts()]
    assert "data: 120 of 2000 shown" in labels and "fair curve" in labels
    few = render._curve_figure(pts[:50], fs.interpolate_curve(pts[:50]), "", 8, 0.0, 120)
    assert _markers(few.axes[0], "x") == [50]  # a short polyline keeps every marker
    kept, _ = render._thinned(np.arange(1000)[:, None], 7, "d")
    k = kept[:, 0]
    assert len(k) == 7 and k[0] == 0 and k[-1] == 999 and np.all(np.abs(np.diff(k) - 999 / 6) <= 1)


def test_the_curvature_axis_is_clipped_at_the_percentile_and_says_so(long_curve):
    pts, fit = long_curve
    t = np.linspace(0.0, fit.segments, fit.segments * 8 + 1)
    kappa = fit.curve.curvature(t)["curvature"]
    lo, hi = np.percentile(kappa, [2, 98])
    assert kappa.max() > 5 * hi  # the spike that would flatten the plot
    _, b = render._curve_figure(pts, fit, "", 8, 2.0, 120).axes
    y0, y1 = b.get_ylim()
    assert y0 == pytest.approx(lo - 0.05 * (hi - lo)) and y1 == pytest.approx(hi + 0.05 * (hi - lo))
    assert "clipped to its 2-98 percentiles" in b.get_title() and f"{kappa.max():.3g}" in b.get_title()
    _, whole = render._curve_figure(pts, fit, "", 8, 0.0, 120).axes
    assert whole.get_ylim()[1] >= kappa.max() and whole.get_title() == ""

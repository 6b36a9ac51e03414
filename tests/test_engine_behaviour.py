# SPDX-License-Identifier: GPL-3.0-or-later
"""Behaviour met on the way: warnings and limits that a user should see, not silent choices."""
import numpy as np
import pytest

import fairspline as fs

TABLE2 = np.c_[np.arange(10.0), [0.0, 0.1, 0.2, 0.4, 1.0, 6.6, 7.2, 7.4, 7.5, 7.6]]


def test_non_unique_approximation_warns():
    # Table 2 inserts 3 points; with L = 1 there are 4 control points: the inserted points can absorb
    # every change of shape, so the fit is not unique and the library must say so
    with pytest.warns(fs.FairsplineWarning, match="not unique"):
        fit = fs.approximate_curve(TABLE2, segments=1)
    assert np.isfinite(fit.rms_error)


def test_unique_approximation_does_not_warn(recwarn):
    fs.approximate_curve(TABLE2, segments=5)
    assert not [w for w in recwarn if issubclass(w.category, fs.FairsplineWarning)]


def test_tight_tolerance_reachable_with_a_mask():
    # the masked approximation's energy weight fades near the grid's resolution, so a tolerance far
    # below the data's roughness is still met (it was not, with a fixed weight)
    x = np.linspace(0, 1, 30)
    X, Y = np.meshgrid(x, x, indexing="ij")
    G = np.dstack([X, Y, np.sin(5 * X) * np.cos(4 * Y)])
    mask = (X - 0.5) ** 2 + (Y - 0.5) ** 2 > 0.02
    fit = fs.approximate_surface(G, mask=mask, tolerance=1e-4)
    assert fit.rms_error <= 1e-4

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


@pytest.mark.parametrize("c", [1e-14, 1e10])
def test_scaling_both_weights_changes_nothing_but_the_energy(c):
    # min V^T (cK) V has the minimiser of min V^T K V: only the energy scales.  The banded 1-D solver
    # once called alpha = beta = 1e-14 or 1e8 singular (its pivot test saw K's scale, not the problem's)
    t = np.linspace(0, 6, 40) ** 1.5
    P = np.c_[t, np.sin(t)]
    x = np.linspace(0, 1, 14)
    X, Y = np.meshgrid(x, x, indexing="ij")
    G = np.dstack([X, Y, np.sin(3 * X) * np.cos(2 * Y)])
    mask = (X - 0.5) ** 2 + (Y - 0.5) ** 2 > 0.04
    fits = {
        "interpolate_curve": lambda a: fs.interpolate_curve(P, alpha=a, beta=a),
        "approximate_curve": lambda a: fs.approximate_curve(P, segments=20, alpha=a, beta=a),
        "interpolate_surface": lambda a: fs.interpolate_surface(G, alpha=a, beta=a),
        "masked interpolate_surface": lambda a: fs.interpolate_surface(G, mask=mask, alpha=a, beta=a, adp=False),
        "masked approximate_surface": lambda a: fs.approximate_surface(
            G, mask=mask, segments=8, alpha=a, beta=a, adp=False
        ),
    }
    for name, fit in fits.items():
        one, scaled = fit(1.0), fit(c)
        C1 = (one.curve if hasattr(one, "curve") else one.surface).coefficients
        Cc = (scaled.curve if hasattr(scaled, "curve") else scaled.surface).coefficients
        np.testing.assert_allclose(Cc, C1, rtol=0, atol=1e-8 * np.abs(C1).max(), err_msg=name)
        # the product functional (16) multiplies the u and v weights: it scales as c^2
        factor = c**2 if getattr(one, "energy_name", None) == "paper" else c
        assert scaled.energy == pytest.approx(factor * one.energy, rel=1e-6), name

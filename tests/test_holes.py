"""Filling a disc of missing samples in a smooth sheet: fairspline vs scipy griddata(cubic).

Truth is known (a sin/cos blend on a 60 x 60 grid over the unit square); the hole is a disc of
radius 0.15 (252 cells).  Missing cells hold NaN: the library must not read them.  Errors are RMS
over the disc: 3-D distance between the fitted point at the cell's parameters and the true point
for fairspline (its x, y also move, by < 1e-12 here), height error for griddata (x, y exact).
"""
import numpy as np
import pytest
from scipy.interpolate import griddata

import reference_dense  # noqa: F401  (puts plugin/ on sys.path for a plain checkout)
import fairspline as fs

N = 60


def truth(X, Y):
    return 0.3 * np.sin(3 * X + 0.5) * np.cos(2 * Y) + 0.2 * np.cos(4 * X * Y + 1)


@pytest.fixture(scope="module")
def sheet():
    x = np.linspace(0, 1, N)
    X, Y = np.meshgrid(x, x, indexing="ij")
    G = np.dstack([X, Y, truth(X, Y)])
    mask = (X - 0.5) ** 2 + (Y - 0.45) ** 2 > 0.15 ** 2
    return G, mask


def fill_rms(G, mask, **kw):
    g = G.copy()
    g[~mask] = np.nan
    s = fs.interpolate_surface(g, mask=mask, **kw)
    W = s.surface(*s.parameters)
    np.testing.assert_allclose(W[mask], G[mask], atol=1e-9)        # still interpolates
    d = W[~mask] - G[~mask]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))


def griddata_rms(G, mask):
    X, Y, Z = G[..., 0], G[..., 1], G[..., 2]
    z = griddata(np.c_[X[mask], Y[mask]], Z[mask], np.c_[X[~mask], Y[~mask]], method="cubic")
    assert np.all(np.isfinite(z))
    return float(np.sqrt(np.mean((z - Z[~mask]) ** 2)))


@pytest.fixture(scope="module")
def results(sheet):
    G, mask = sheet
    assert int((~mask).sum()) == 252
    out = {"griddata cubic": griddata_rms(G, mask)}
    for energy in ("paper", "thin-plate"):
        out[f"{energy} alpha=1 beta=1 (default)"] = fill_rms(G, mask, energy=energy)
        out[f"{energy} alpha=0 beta=1"] = fill_rms(G, mask, energy=energy, alpha=(0.0, 0.0))
    return out


def test_print_fill_ratios(results, capsys):
    g = results["griddata cubic"]
    with capsys.disabled():
        print(f"\n  hole fill RMS over the disc (252 cells); griddata cubic = {g:.3e}")
        for k, v in results.items():
            print(f"    {k:34s} rms {v:.3e}   ratio to griddata {v / g:8.4f}")


def test_best_energy_beats_griddata_cubic(results):
    g = results["griddata cubic"]
    best = min(v for k, v in results.items() if k != "griddata cubic")
    assert best < g


def test_pure_bending_beats_griddata_for_both_energies(results):
    # with the stretching term off, both functionals fill better than (or as well as) griddata
    g = results["griddata cubic"]
    assert results["paper alpha=0 beta=1"] < 0.1 * g
    assert results["thin-plate alpha=0 beta=1"] < g


def test_stretching_term_hurts_fill(results):
    # observed: at unit knot spacing the membrane term (alpha) dominates over a 17-cell-wide hole
    for energy in ("paper", "thin-plate"):
        assert results[f"{energy} alpha=0 beta=1"] < results[f"{energy} alpha=1 beta=1 (default)"]


def test_surface_filter_defaults_beat_griddata(sheet):
    """The surface filter's default energy and weights (read from the catalogue) beat griddata cubic.

    The engine's own default alpha = beta = 1 (the paper's, for curves) lets the membrane term make a
    17-cell hole sag (paper 1.61x, thin-plate 18.2x the griddata error, printed above), so the surface
    filter defaults to a small alpha and the energy that filled best here (DESIGN.md 7).
    """
    from fairspline import filters
    G, mask = sheet
    d = filters.SURFACE.defaults()
    a = d["alpha"]
    ours = fill_rms(G, mask, energy=d["energy"], alpha=(a, a), beta=(d["beta"], d["beta"]))
    other = fill_rms(G, mask, energy=[e for e in ("paper", "thin-plate") if e != d["energy"]][0],
                     alpha=(a, a), beta=(d["beta"], d["beta"]))
    g = griddata_rms(G, mask)
    print(f"\n  filter defaults (alpha={a}): {d['energy']} {ours / g:.4f}x griddata, the other energy "
          f"{other / g:.4f}x")
    assert ours < g
    assert ours <= other  # the default is the energy that fills better

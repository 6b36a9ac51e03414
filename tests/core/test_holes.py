"""Filling a disc of missing samples in a smooth sheet: fairspline vs scipy griddata(cubic).

Truth is known (a sin/cos blend on a 60 x 60 grid over the unit square); the hole is a disc of
radius 0.15 (252 cells).  Missing cells hold NaN: the library must not read them.  Errors are RMS
over the disc: 3-D distance between the fitted point at the cell's parameters and the true point
for fairspline (its x, y also move, by < 1e-12 here), height error for griddata (x, y exact).
"""

import numpy as np
import pytest
from scipy.interpolate import griddata

import fairspline as fs

N = 60


def truth(X, Y):
    return 0.3 * np.sin(3 * X + 0.5) * np.cos(2 * Y) + 0.2 * np.cos(4 * X * Y + 1)


@pytest.fixture(scope="module")
def sheet():
    x = np.linspace(0, 1, N)
    X, Y = np.meshgrid(x, x, indexing="ij")
    G = np.dstack([X, Y, truth(X, Y)])
    mask = (X - 0.5) ** 2 + (Y - 0.45) ** 2 > 0.15**2
    return G, mask


def fill_rms(G, mask, **kw):
    g = G.copy()
    g[~mask] = np.nan
    s = fs.interpolate_surface(g, mask=mask, **kw)
    W = s.surface(*s.parameters)
    np.testing.assert_allclose(W[mask], G[mask], atol=1e-9)  # still interpolates
    d = W[~mask] - G[~mask]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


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


def _approx_fill(G, truth, mask, segments, **kw):
    g = G.copy()
    g[~mask] = np.nan
    s = fs.approximate_surface(g, mask=mask, segments=segments, adp=False, **kw)
    W = s.surface(*s.parameters)
    return float(np.sqrt(np.mean((W[~mask][:, 2] - truth[~mask]) ** 2)))


@pytest.mark.parametrize("mode", ["interpolate", "approximate"])
def test_masked_cells_are_never_read_nor_written(sheet, mode, monkeypatch):
    """Whatever the masked cells hold, the fit is that of the zero-filled grid and the caller's grid is
    untouched; the masked-grid accumulations run in chunks of rows (made small here) with the same result."""
    from fairspline.core import solvers

    G, mask = sheet
    fit = lambda g: (
        fs.interpolate_surface(g, mask=mask, adp=False)
        if mode == "interpolate"
        else fs.approximate_surface(g, mask=mask, segments=(12, 9), adp=False)
    )
    ref = fit(np.where(mask[..., None], G, 0.0))
    g = G.copy()
    g[~mask] = [np.nan, np.inf, -1e300]
    before = g.copy()
    monkeypatch.setattr(solvers, "_CHUNK", 7 * N)  # 9 chunks of 7 rows, the last one ragged
    s = fit(g)
    np.testing.assert_array_equal(g, before)
    np.testing.assert_allclose(s.surface.coefficients, ref.surface.coefficients, rtol=0, atol=1e-12)
    assert s.rms_error == pytest.approx(ref.rms_error, rel=1e-9)


def _blobs(shape, seed, fraction=0.10):
    rng = np.random.default_rng(seed)
    I, J = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    miss = np.zeros(shape, bool)
    while miss.mean() < fraction:
        c = rng.uniform(0.15, 0.85, 2) * shape
        r = rng.uniform(0.02, 0.05) * min(shape)
        miss |= (I - c[0]) ** 2 + (J - c[1]) ** 2 <= r * r
    return ~miss


def _noisy_sheet_and_dem():
    """A noisy smooth sheet and a real terrain (matplotlib ships a USGS DEM), each with 10% blob holes."""
    x = np.linspace(0, 1, 150)
    X, Y = np.meshgrid(x, x, indexing="ij")
    T = truth(X, Y)
    noisy = T + 0.01 * np.random.default_rng(3).standard_normal(T.shape)
    out = [("noisy sheet", np.dstack([X, Y, noisy]), T, (30, 30))]
    import os

    import matplotlib

    path = os.path.join(os.path.dirname(matplotlib.__file__), "mpl-data", "sample_data", "jacksboro_fault_dem.npz")
    if os.path.exists(path):
        Z = np.load(path)["elevation"].astype(float)[::2, ::2].T
        I, J = np.meshgrid(np.arange(Z.shape[0]), np.arange(Z.shape[1]), indexing="ij")
        out.append(("real DEM", np.dstack([I * 1.0, J * 1.0, Z]), Z, (Z.shape[0] // 3, Z.shape[1] // 3)))
    return out


def test_surface_filter_defaults_fill_noisy_and_real_scans_best():
    """The surface filter's default energy (read from the catalogue) is the one that fills better in
    the filter's own mode, masked approximation, on noisy and real data; and it beats griddata cubic.

    (Interpolating the noise-free sheet above, the paper's product functional fills better; the
    engine keeps it as its default, printed in test_print_fill_ratios.)
    """
    from fairspline.app import catalogue as filters

    d = filters.SURFACE.defaults()
    a, b = (d["alpha"],) * 2, (d["beta"],) * 2
    other = [e for e in ("paper", "thin-plate") if e != d["energy"]][0]
    for name, G, T, segs in _noisy_sheet_and_dem():
        mask = _blobs(G.shape[:2], seed=7)
        ours = _approx_fill(G, T, mask, segs, energy=d["energy"], alpha=a, beta=b)
        theirs = _approx_fill(G, T, mask, segs, energy=other, alpha=a, beta=b)
        X, Y, Z = G[..., 0], G[..., 1], G[..., 2]
        gd = griddata(np.c_[X[mask], Y[mask]], Z[mask], np.c_[X[~mask], Y[~mask]], method="cubic")
        g = float(np.sqrt(np.nanmean((gd - T[~mask]) ** 2)))
        print(f"\n  {name}: default {d['energy']} fill rms {ours:.4g}, {other} {theirs:.4g}, griddata cubic {g:.4g}")
        assert ours <= theirs
        assert ours < g


@pytest.mark.parametrize(
    "energy, holes, adp",
    [("paper", True, False), ("thin-plate", True, False), ("paper", False, False), ("paper", False, True)],
)
def test_rms_equals_the_residual_of_every_measured_cell(sheet, energy, holes, adp):
    # approximations report their residual from ||P||^2 - 2<B^T P, V> + V^T G V (masked: one joint solve;
    # complete: the separable passes, with and without inserted rows); evaluate it cell by cell
    G, mask = sheet
    mask = mask if holes else np.ones_like(mask)
    rng = np.random.default_rng(3)
    noisy = G + np.r_[0.0, 0.0, 0.02][None, None, :] * rng.standard_normal(G.shape)
    if adp:  # a band of sparse rows: the rule inserts rows there
        noisy = noisy[np.r_[0:30, 30:60:3, 60:N]]
        mask = mask[np.r_[0:30, 30:60:3, 60:N]]
    fit = fs.approximate_surface(noisy, mask=mask, segments=(9, 7), adp=adp, energy=energy)
    if adp:
        assert len(fit.inserted[0]) > 0
    W = fit.surface(*fit.parameters)
    r = (noisy - W)[mask].ravel()
    assert fit.rms_error == pytest.approx(np.sqrt(r @ r / (mask.sum() - 1)), rel=1e-9)

"""Holes filled one window at a time (core/hole_windows.py) against the global masked solve.

The global solve (``local=False``: conjugate gradients, or the direct factorisation of H_yy, on the
whole grid) is the reference; the windowed fill must equal it to the accuracy the margin gives.
Tolerance: a hole's fill depends on data d cells away through the interpolation operators, whose
entries decay like rho^d (cubic cardinal spline: rho = 2 - sqrt 3 = 0.268); with margin M the window
changes the fill by about rho^M times the data's variation near the hole.  We allow 0.35^M (a 30 %
safety margin on rho) times the range of the known data in the grid, and check the geometric decay itself.
"""

import os

import numpy as np
import pytest

import fairspline as fs
from fairspline.core import hole_windows as hw
from fairspline.core import solvers


def _terrain(n=(70, 90), seed=0):
    """A rough, terrain-like height field (sum of random waves of decreasing amplitude) on a unit lattice."""
    rng = np.random.default_rng(seed)
    I, J = np.meshgrid(np.arange(n[0], dtype=float), np.arange(n[1], dtype=float), indexing="ij")
    z = np.zeros(n)
    for k in range(1, 25):
        a, b, ph = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0, 2 * np.pi)
        z += 100.0 / k * np.sin(0.05 * k * (a * I + b * J) + ph)
    return np.dstack([I, J, z])


def _discs(shape, centres, radii):
    I, J = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    miss = np.zeros(shape, bool)
    for (ci, cj), r in zip(centres, radii):
        miss |= (I - ci) ** 2 + (J - cj) ** 2 <= r * r
    return ~miss


def _fill(G, mask, **kw):
    fit = fs.interpolate_surface(G, mask=mask, adp=False, **kw)
    return fit.surface(*fit.parameters)[..., 2]


def test_window_fill_equals_global_fill_within_the_margin_bound(monkeypatch):
    G = _terrain()
    mask = _discs(G.shape[:2], [(20, 20), (45, 65)], [5, 7])
    G[~mask] = np.nan
    ref = _fill(G, mask, local=False)
    span = float(np.ptp(G[..., 2][mask]))
    diffs = {}
    for M in (4, 6, 8, 10):
        monkeypatch.setattr(hw.hole_windows, "__defaults__", (M, np.inf))
        windows = hw.hole_windows(mask)
        assert windows is not None and len(windows) == 2  # the two holes are solved apart
        assert all(w[0].stop - w[0].start < G.shape[0] for w, _ in windows)
        diffs[M] = float(np.abs(_fill(G, mask) - ref)[~mask].max())
        assert diffs[M] <= 0.35**M * span, (M, diffs[M], span)
    # geometric decay, about rho^2 per two cells of margin
    assert diffs[10] < 0.2 * diffs[6]
    assert diffs[8] < 0.3 * diffs[6]


def test_default_margin_meets_the_bound_and_measured_cells_stay_interpolated():
    G = _terrain(seed=2)
    mask = _discs(G.shape[:2], [(25, 30), (30, 70)], [6, 4])
    G[~mask] = np.nan
    fit = fs.interpolate_surface(G, mask=mask, adp=False)
    W = fit.surface(*fit.parameters)
    ref = _fill(G, mask, local=False)
    span = float(np.ptp(G[..., 2][mask]))
    assert np.abs(W[..., 2] - ref)[~mask].max() <= 0.35**hw.WINDOW_MARGIN * span
    assert np.abs(W[mask] - G[mask]).max() <= 1e-8 * span  # interpolation: every measured cell exact


def test_windows_fall_back_to_global_when_they_cover_the_grid():
    mask = np.ones((30, 30), bool)
    mask[10:20, 10:20] = False  # margin 10 around it: the whole grid
    assert hw.hole_windows(mask) is None
    assert hw.hole_windows(np.ones((5, 5), bool)) == []


def test_direct_solve_equals_conjugate_gradients(monkeypatch):
    """The dense factorisation of H_yy (small grids) against the CG iteration on the same problem."""
    G = _terrain((40, 50), seed=4)
    mask = _discs(G.shape[:2], [(20, 25)], [6])
    G[~mask] = np.nan
    direct = _fill(G, mask, local=False)
    assert solvers.solve_masked_grid.iterations == 0
    monkeypatch.setattr(solvers, "_DIRECT", 0)
    cg = _fill(G, mask, local=False)
    assert solvers.solve_masked_grid.iterations > 0
    assert np.abs(direct - cg)[~mask].max() <= 1e-7 * float(np.ptp(G[..., 2][mask]))


def test_auto_alpha_is_the_fill_at_the_chosen_alpha_and_prefers_tension_on_rough_data():
    G = _terrain(seed=5)
    mask = _discs(G.shape[:2], [(20, 25), (48, 60)], [6, 6])
    G[~mask] = np.nan
    fit = fs.interpolate_surface(G, mask=mask, adp=False, alpha="auto")
    assert fit.alpha is not None and fit.alpha[0] in hw.AUTO_ALPHAS
    same = fs.interpolate_surface(G, mask=mask, adp=False, alpha=fit.alpha)
    # the chooser's fill uses the interpolation operators of its middle candidate: the end conditions at
    # the window's edges differ, which reaches the hole to the windows' own accuracy
    span = float(np.ptp(G[..., 2][mask]))
    W, S = (f.surface(*f.parameters)[..., 2] for f in (fit, same))
    assert np.abs(W - S)[~mask].max() <= 0.35**hw.WINDOW_MARGIN * span
    assert np.abs(W - S)[~mask].max() > 0 or fit.alpha[0] == np.sqrt(hw.AUTO_ALPHAS[0] * hw.AUTO_ALPHAS[-1])
    # smooth data (a quadratic) need no tension: the least alpha predicts the rim best
    I, J = G[..., 0], G[..., 1]
    Q = np.dstack([I, J, 0.01 * (I - 30) ** 2 + 0.02 * (J - 40) ** 2 + 0.005 * I * J])
    Q[~mask] = np.nan
    assert fs.interpolate_surface(Q, mask=mask, adp=False, alpha="auto").alpha[0] == min(hw.AUTO_ALPHAS)
    with pytest.raises(fs.FairsplineError, match="thin-plate"):
        fs.interpolate_surface(G, mask=mask, alpha="auto", energy="paper")


@pytest.mark.skipif(
    not os.path.exists(
        os.path.join(os.path.dirname(__import__("matplotlib").__file__), "mpl-data", "sample_data", "topobathy.npz")
    ),
    reason="matplotlib ships no topobathy.npz",
)
def test_topobathy_window_fill_equals_global():
    import matplotlib

    path = os.path.join(os.path.dirname(matplotlib.__file__), "mpl-data", "sample_data", "topobathy.npz")
    z = np.load(path)["topo"].astype(float)
    I, J = np.meshgrid(np.arange(z.shape[0], dtype=float), np.arange(z.shape[1], dtype=float), indexing="ij")
    G = np.dstack([I, J, z])
    mask = _discs(z.shape, [(25, 30), (60, 90)], [6, 8])
    G[~mask] = np.nan
    span = float(np.ptp(z))
    for adp in (False, True):
        fit = fs.interpolate_surface(G, mask=mask, adp=adp)
        glob = fs.interpolate_surface(G, mask=mask, adp=adp, local=False)
        assert fit.segments == glob.segments
        d = np.abs(fit.surface(*fit.parameters)[..., 2] - glob.surface(*glob.parameters)[..., 2])[~mask].max()
        assert d <= 0.35**hw.WINDOW_MARGIN * span, d


def test_windows_pieces_match_scipy_ndimage():
    """The grown mask, its labels and boxes equal scipy.ndimage's maximum filter, label and find_objects
    (computed independently), on random masks with several pieces, margins and edge contact."""
    from scipy import ndimage

    from fairspline.core.hole_windows import _grow, _pieces

    rng = np.random.default_rng(0)
    for _ in range(200):
        nu, nv = (int(x) for x in rng.integers(1, 50, 2))
        m = int(rng.integers(0, 12))
        missing = rng.random((nu, nv)) < 0.05 * rng.random()
        want = ndimage.maximum_filter(missing.view(np.uint8), size=2 * m + 1, mode="constant") > 0
        grown = _grow(_grow(missing, m, 0), m, 1)
        np.testing.assert_array_equal(grown, want)
        lab, _ = ndimage.label(want)
        got_lab, got_boxes = _pieces(grown)
        np.testing.assert_array_equal(got_lab, lab)
        assert got_boxes == ndimage.find_objects(lab)

"""Fairing that acts on the measured data (issue 11): the penalised fits against dense linear algebra, the
lambda search, noisy curves with a known truth, bounded fills on a real DEM at every tolerance, masked and
complete fits agreeing, and closed curves."""

import os
import warnings

import numpy as np
import pytest
from scipy.interpolate import griddata, splev, splprep
from scipy.spatial import cKDTree

import fairspline as fs
from fairspline.core.bspline import collocation, stiffness
from fairspline.core.energies import grid_energy_terms
from fairspline.core.smoothing import PenalizedCurve, PenalizedGrid, periodic_wrap, solve_for_tolerance

# ----------------------------------------------------------------------------- the systems, densely


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("p", [2, 3, 5])
def test_penalized_curve_equals_dense_normal_equations(closed, p):
    rng = np.random.default_rng(p)
    L, m = 17, 60
    t = np.sort(rng.uniform(0, L, m))
    P = rng.standard_normal((m, 3))
    lam, a, b = 0.7, 0.3, 1.0
    pc = PenalizedCurve(t, P, L, p, a, b, closed=closed)
    V, ss = pc.fit(lam)
    B = collocation(t, L, p).toarray()
    K = (a * stiffness(L, p, 1) + b * stiffness(L, p, 2)).toarray()
    if closed:  # the same curve in its L periodic control points
        W = periodic_wrap(L, p).toarray()
        B, K = B @ W, W.T @ K @ W
    ref = np.linalg.solve(B.T @ B + lam * K, B.T @ P)
    ref_open = periodic_wrap(L, p).toarray() @ ref if closed else ref
    np.testing.assert_allclose(V, ref_open, rtol=0, atol=1e-10)
    assert ss == pytest.approx(float(np.sum((P - B @ ref) ** 2)), rel=1e-10)


@pytest.mark.parametrize("energy", ["thin-plate", "paper"])
def test_penalized_grid_equals_dense_normal_equations(energy):
    rng = np.random.default_rng(1)
    nu, nv, Lu, Lv = 30, 24, 11, 8
    tu, tv = np.arange(nu) * Lu / (nu - 1), np.arange(nv) * Lv / (nv - 1)
    Z = rng.standard_normal((nu, nv, 3))
    terms = grid_energy_terms(energy, (Lu, Lv), (3, 3), (0.01, 0.02), (1.0, 0.5))
    basis = (terms[0][1], terms[0][2]) if energy == "paper" else (stiffness(Lu, 3, 2), stiffness(Lv, 3, 2))
    pg = PenalizedGrid(tu, tv, Z, (Lu, Lv), (3, 3), terms, basis)
    lam = 3.0
    V, ss = pg.fit(lam)
    B = np.kron(collocation(tu, Lu, 3).toarray(), collocation(tv, Lv, 3).toarray())
    K = sum(w * np.kron(Mu.toarray(), Mv.toarray()) for w, Mu, Mv in terms)
    ref = np.linalg.solve(B.T @ B + lam * K, B.T @ Z.reshape(-1, 3)).reshape(Lu + 3, Lv + 3, 3)
    np.testing.assert_allclose(V, ref, rtol=0, atol=1e-8)
    assert ss == pytest.approx(float(np.sum((Z.reshape(-1, 3) - B @ ref.reshape(-1, 3)) ** 2)), rel=1e-8)


def test_lambda_search_meets_the_tolerance_from_below():
    rng = np.random.default_rng(2)
    nu, nv, L = 40, 30, (12, 9)
    tu, tv = np.arange(nu) * L[0] / (nu - 1), np.arange(nv) * L[1] / (nv - 1)
    Z = rng.standard_normal((nu, nv, 3))
    terms = grid_energy_terms("thin-plate", L, (3, 3), (0.0, 0.0), (1.0, 1.0))
    pg = PenalizedGrid(tu, tv, Z, L, (3, 3), terms, (stiffness(L[0], 3, 2), stiffness(L[1], 3, 2)))
    rms0 = np.sqrt(pg.fit(0.0)[1] / (nu * nv - 1))
    rms_inf = np.sqrt(pg.fit(1e12 * pg.scale)[1] / (nu * nv - 1))  # the energy's own minimiser: a plane
    assert rms_inf > 1.02 * rms0
    for tol in np.linspace(rms0, rms_inf, 5)[1:-1]:
        lam, (V, ss), rms = solve_for_tolerance(lambda x: (pg.fit(x), pg.fit(x)[1]), tol, pg.scale, nu * nv)
        assert rms <= tol and rms >= 0.99 * tol and lam > 0
    # beyond the energy's own minimiser: the largest lambda tried, still within the tolerance
    lam, _, rms = solve_for_tolerance(lambda x: (None, pg.fit(x)[1]), 1.01 * rms_inf, pg.scale, nu * nv)
    assert rms <= 1.01 * rms_inf


# ----------------------------------------------------------------------------- noisy curves, known truth


def _truth(s):
    return np.c_[s, 0.1 * np.sin(4 * np.pi * s)]


def _truth_curvature(s):
    y1, y2 = 0.4 * np.pi * np.cos(4 * np.pi * s), -1.6 * np.pi**2 * np.sin(4 * np.pi * s)
    return y2 / (1 + y1**2) ** 1.5


def _sign_changes(k, eps):
    k = k[np.abs(k) > eps]
    return int(np.sum(np.diff(np.sign(k)) != 0))


@pytest.mark.parametrize("degree", [2, 3, 4, 5])
def test_noisy_curves_are_fair_and_accurate(degree):
    """A 160-point arc with 3 inflections and noise up to the point spacing, fitted at the noise-level
    tolerance with the library's defaults: no extra inflections, no curvature spikes, and the true points
    recovered better than FITPACK (splprep, same s) recovers them."""
    S = np.linspace(0, 1, 4001)
    kt = _truth_curvature(S)
    eps = 0.02 * np.abs(kt).max()
    assert _sign_changes(kt, eps) == 3
    m = 160
    s = np.linspace(0, 1, m)
    P0 = _truth(s)
    h = float(np.median(np.linalg.norm(np.diff(P0, axis=0), axis=1)))
    tree = cKDTree(_truth(S))
    geo = []
    for noise in (0.5, 1.0):
        for seed in range(4):
            sigma = noise * h
            P = P0 + np.random.default_rng(seed).normal(scale=sigma, size=P0.shape)
            tol = sigma * np.sqrt(2)  # the noise's RMS over both coordinates
            fit = fs.approximate_curve(P, tolerance=tol, degree=degree)
            assert fit.rms_error <= tol and fit.rms_error >= 0.98 * tol and fit.smoothing > 0
            t = np.linspace(0, fit.segments, 3000)
            k = fit.curve.curvature(t)["curvature"]
            assert _sign_changes(k, eps) <= 3 + 2
            assert np.abs(k).max() <= 3 * np.abs(kt).max()
            tck, u = splprep(P.T, s=m * tol**2, k=degree)
            # the true points: where each measured point was taken
            ours = np.sqrt(np.mean(np.sum((fit.curve(fit.parameters) - P0) ** 2, axis=1)))
            theirs = np.sqrt(np.mean(np.sum((np.array(splev(u, tck)).T - P0) ** 2, axis=1)))
            assert ours <= theirs
            # and the shape: distance from the fitted curve to the true one
            d = lambda C: np.sqrt(np.mean(tree.query(C)[0] ** 2))
            geo.append(d(fit.curve(t)) / d(np.array(splev(np.linspace(0, 1, 3000), tck)).T))
    # as close to the true shape as FITPACK is, on average (it wins some seeds, we win others)
    assert np.mean(geo) <= 1.1


def test_paper_smoothing_on_noisy_curves_is_the_knot_count_alone():
    # the paper's formulation keeps lambda 0 and meets the tolerance with the least segments
    m = 160
    s = np.linspace(0, 1, m)
    P = _truth(s) + np.random.default_rng(0).normal(scale=0.004, size=(m, 2))
    fit = fs.approximate_curve(P, tolerance=0.006, smoothing="paper")
    assert fit.smoothing == 0.0 and fit.rms_error <= 0.006
    assert fs.approximate_curve(P, segments=fit.segments - 1, smoothing="paper").rms_error > 0.006


# ----------------------------------------------------------------------------- fills bounded, a real DEM


def _dem():
    import matplotlib

    path = os.path.join(os.path.dirname(matplotlib.__file__), "mpl-data", "sample_data", "jacksboro_fault_dem.npz")
    if not os.path.exists(path):
        pytest.skip("matplotlib ships no jacksboro_fault_dem.npz")
    Z = np.load(path)["elevation"].astype(float)[::2, ::2].T
    I, J = np.meshgrid(np.arange(Z.shape[0]), np.arange(Z.shape[1]), indexing="ij")
    return np.dstack([I * 1.0, J * 1.0, Z]), Z, I, J


def _blobs(I, J, seed, fraction=0.10):
    rng = np.random.default_rng(seed)
    miss = np.zeros(I.shape, bool)
    while miss.mean() < fraction:
        c = rng.uniform(0.15, 0.85, 2) * I.shape
        r = rng.uniform(0.02, 0.05) * min(I.shape)
        miss |= (I - c[0]) ** 2 + (J - c[1]) ** 2 <= r * r
    return ~miss


@pytest.mark.parametrize("seed", [7, 8])
def test_dem_fills_stay_bounded_at_every_tolerance(seed):
    """From 10% of the relief down to the noise level, the fill of 10% blob holes is never much worse than
    linear interpolation across the hole (or, where the fit itself is coarse, about the tolerance)."""
    G, Z, I, J = _dem()
    mask = _blobs(I, J, seed)
    g = G.copy()
    g[~mask] = np.nan
    lin = griddata(np.c_[I[mask], J[mask]], Z[mask], np.c_[I[~mask], J[~mask]], method="linear")
    lin_rms, lin_max = np.sqrt(np.nanmean((lin - Z[~mask]) ** 2)), np.nanmax(np.abs(lin - Z[~mask]))
    relief = float(np.ptp(Z))
    noise = fs.approximate_surface(g, mask=mask, tolerance="auto").tolerance
    for tol in list(relief * np.array([0.1, 0.03, 0.01, 0.003])) + [noise]:
        for smoothing in ("auto", "paper"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    f = fs.approximate_surface(g, mask=mask, tolerance=tol, smoothing=smoothing)
                except fs.FairsplineError as e:
                    # plain least squares (the paper's) cannot reach the noise level: said, not blown up
                    assert smoothing == "paper" and tol < 0.01 * relief and "cannot be reached" in str(e)
                    continue
            assert f.rms_error <= tol
            e = f.surface(*f.parameters)[..., 2][~mask] - Z[~mask]
            rms, mx = np.sqrt(np.mean(e**2)), np.abs(e).max()
            assert rms <= max(1.5 * lin_rms, 1.2 * tol), (tol, smoothing, rms, lin_rms)
            assert mx <= max(2.0 * lin_max, 4.0 * tol), (tol, smoothing, mx, lin_max)


# ----------------------------------------------------------------------------- masked == complete where full


def test_masked_and_complete_fits_agree_where_the_mask_is_full():
    rng = np.random.default_rng(4)
    x = np.linspace(0, 1, 40)
    X, Y = np.meshgrid(x, x[:33], indexing="ij")
    G = np.dstack([X, Y, np.sin(3 * X) * np.cos(2 * Y) + 0.01 * rng.standard_normal(X.shape)])
    full = np.ones(X.shape, bool)
    pairs = [
        (fs.interpolate_surface(G), fs.interpolate_surface(G, mask=full)),
        (fs.approximate_surface(G, segments=(9, 7)), fs.approximate_surface(G, mask=full, segments=(9, 7))),
        (fs.approximate_surface(G, tolerance=0.012), fs.approximate_surface(G, mask=full, tolerance=0.012)),
    ]
    for a, b in pairs:
        assert a.segments == b.segments
        np.testing.assert_array_equal(a.surface.coefficients, b.surface.coefficients)
    # and a masked interpolation with one missing cell is the complete one where that cell is what the
    # energy chose: refitting with the chosen value gives the same surface
    mask = full.copy()
    mask[20, 15] = False
    m = fs.interpolate_surface(G, mask=mask)
    G2 = G.copy()
    G2[20, 15] = m.surface(*m.parameters)[20, 15]
    np.testing.assert_allclose(fs.interpolate_surface(G2).surface.coefficients, m.surface.coefficients, atol=1e-9)


# ----------------------------------------------------------------------------- closed curves


def _periodic_dense_interpolation(P, p, alpha, beta):
    """min V^T K V over the L = m periodic control points with the curve through point i at t = i."""
    m = len(P)
    W = periodic_wrap(m, p).toarray()
    B = collocation(np.arange(m, dtype=float), m, p).toarray() @ W
    K = W.T @ (alpha * stiffness(m, p, 1) + beta * stiffness(m, p, 2)).toarray() @ W
    M = np.block([[K, B.T], [B, np.zeros((m, m))]])
    return np.linalg.solve(M, np.vstack([np.zeros((m, P.shape[1])), P]))[:m]


@pytest.mark.parametrize("p", [2, 3, 4, 5])
def test_closed_interpolation_is_periodic_and_equals_dense(p):
    th = np.linspace(0, 2 * np.pi, 23, endpoint=False)
    P = np.c_[np.cos(th) * (1 + 0.2 * np.cos(3 * th)), np.sin(th), 0.1 * np.sin(2 * th)]
    fit = fs.interpolate_curve(P, closed=True, degree=p, adp=False)
    assert fit.closed and fit.segments == len(P)
    np.testing.assert_allclose(fit.curve(fit.parameters), P, atol=1e-10)
    ref = _periodic_dense_interpolation(P, p, 1.0, 1.0)
    np.testing.assert_allclose(fit.curve.coefficients[: len(P)], ref, atol=1e-9)
    L = fit.segments
    for d in range(p):  # C^(p-1) across the seam: no kink where the loop closes
        a, b = fit.curve.derivative([0.0], d), fit.curve.derivative([L - 1e-12], d)
        np.testing.assert_allclose(a, b, atol=1e-6 * (1 + np.abs(a).max()))
    np.testing.assert_allclose(fit.curve([L + 0.3]), fit.curve([0.3]), atol=1e-12)  # t taken modulo L
    # a repeated first point at the end is the same loop
    again = fs.interpolate_curve(np.r_[P, P[:1]], closed=True, degree=p, adp=False)
    np.testing.assert_allclose(again.curve.coefficients, fit.curve.coefficients, atol=1e-12)


def test_closed_approximation_smooths_a_noisy_loop_without_a_seam():
    th = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    truth = np.c_[np.cos(th), 0.6 * np.sin(th)]
    P = truth + np.random.default_rng(5).normal(scale=0.01, size=truth.shape)
    fit = fs.approximate_curve(P, tolerance=0.014, closed=True)
    assert fit.closed and fit.rms_error <= 0.014
    t = np.linspace(0, fit.segments, 4000, endpoint=False)
    k = fit.curve.curvature(t)["curvature"]
    assert np.all(k > 0)  # an ellipse: convex all the way round
    np.testing.assert_allclose(
        fit.curve.derivative([0.0], 2), fit.curve.derivative([fit.segments - 1e-12], 2), atol=1e-6
    )
    # the paper's formulation closes too
    paper = fs.approximate_curve(P, tolerance=0.014, closed=True, smoothing="paper")
    assert paper.closed and paper.rms_error <= 0.014

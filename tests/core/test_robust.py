"""Robust fitting (core/robust.py) against planted truths: outliers at known indices, quantised data with a
known noise, Gaussian noise that must reject nothing."""

import warnings

import numpy as np
import pytest

import fairspline as fs
from fairspline.core import robust as R
from fairspline.core.errors import FairsplineWarning


def _sheet(n=48, sigma=0.01, seed=0):
    x = np.linspace(0, 3, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    Z = 0.4 * np.sin(X) * np.cos(1.3 * Y)
    rng = np.random.default_rng(seed)
    return np.stack([X, Y, Z + rng.normal(scale=sigma, size=Z.shape)], -1), Z


def _arc(m=400, seed=0, outliers=0.02, k=20.0):
    s = np.linspace(0, 1, m)
    P0 = np.c_[s, 0.1 * np.sin(4 * np.pi * s)]
    h = float(np.median(np.linalg.norm(np.diff(P0, axis=0), axis=1)))
    rng = np.random.default_rng(seed)
    sigma = 0.3 * h
    P = P0 + rng.normal(scale=sigma, size=P0.shape)
    out = np.sort(rng.choice(np.arange(10, m - 10), int(outliers * m), replace=False))
    ang = rng.uniform(0, 2 * np.pi, out.size)
    P[out] += k * sigma * np.c_[np.cos(ang), np.sin(ang)]
    return P, out, sigma


def test_planted_spikes_on_a_grid_are_the_rejected_cells():
    G, _ = _sheet()
    rng = np.random.default_rng(5)
    cells = rng.choice(G.shape[0] * G.shape[1], 25, replace=False)
    i, j = np.divmod(cells, G.shape[1])
    G[i, j, 2] += rng.choice([-1, 1], cells.size) * rng.uniform(0.3, 1.0, cells.size)  # 30-100 sigma
    fit = fs.approximate_surface(G, tolerance="auto")
    got = {tuple(c) for c in fit.rejected.tolist()}
    assert got == set(zip(i.tolist(), j.tolist()))
    # the rejected cells are unknowns: the surface there is the sheet's, not the spike's
    u, v = fit.parameters
    S = fit.surface(u, v)
    truth = 0.4 * np.sin(G[..., 0]) * np.cos(1.3 * G[..., 1])
    assert np.abs(S[i, j, 2] - truth[i, j]).max() < 0.05
    plain = fs.approximate_surface(G, tolerance="auto", robust=False)
    assert fit.filled == len(got) and plain.rejected is None


def test_a_spike_on_the_rim_and_a_pair_side_by_side_are_found():
    G, _ = _sheet(seed=1)
    planted = {(0, 10), (20, 20), (20, 21), (47, 47)}
    for i, j in planted:
        G[i, j, 2] += 0.5
    found = R.grid_suspects(G, np.ones(G.shape[:2], bool), 0.01)
    assert {tuple(c) for c in np.argwhere(found).tolist()} == planted


def test_a_spike_along_a_grazing_ray_on_a_curved_flank_is_found():
    """A ridge z = -2 sqrt(x^2 + 1) seen along z (the side of a nose: its normal 50-65 degrees from the
    view) with spikes of 3-4 along z: their normal part is a third of that, and each raises the spreads of
    its 8 neighbours, so the 3 x 3 pooled spread alone finds 2-5 of these 20 (face000: 1 to 4 of 386
    spikes, up to 1 mm in the output).  The spread pooled over the cells 2 away finds every one and
    nothing else; the clean ridge loses no cell."""
    from fairspline.core.noise import estimate_noise_grid

    n = 41
    x = (np.arange(n) - n // 2) * 0.4
    X, Y = np.meshgrid(x, np.arange(n) * 0.4, indexing="ij")
    m = np.ones((n, n), bool)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        G = np.stack([X, Y, -2.0 * np.sqrt(X**2 + 1.0) + 0.01 * rng.standard_normal(X.shape)], -1)
        sigma = estimate_noise_grid(G, m)
        assert not R.grid_suspects(G, m, sigma).any()
        planted = {(i, j) for i in (14, 17, 23, 26) for j in (6, 13, 20, 27, 34)}
        for i, j in planted:
            G[i, j, 2] += rng.choice([-1, 1]) * rng.uniform(3.0, 4.0)
        assert {tuple(c) for c in np.argwhere(R.grid_suspects(G, m, sigma)).tolist()} == planted


def test_planted_outliers_on_a_curve_are_the_rejected_points():
    P, out, _ = _arc(seed=0)
    fit = fs.approximate_curve(P, tolerance="auto")
    assert fit.rejected.tolist() == out.tolist()
    assert fit.parameters.shape == (P.shape[0],) and np.all(np.diff(fit.parameters) > 0)


@pytest.mark.parametrize("seed", range(6))
def test_gaussian_noise_rejects_nothing_and_the_fit_is_the_plain_one(seed):
    # rejection at 6 robust deviations: a Gaussian sample passes with probability 1 - 2e-9
    G, _ = _sheet(seed=seed)
    fit = fs.approximate_surface(G, tolerance="auto")
    plain = fs.approximate_surface(G, tolerance="auto", robust=False)
    assert fit.rejected.shape == (0, 2)
    assert np.array_equal(fit.surface.coefficients, plain.surface.coefficients)
    P, _, _ = _arc(seed=seed, outliers=0.0)
    cf = fs.approximate_curve(P, tolerance="auto")
    cp = fs.approximate_curve(P, tolerance="auto", robust=False)
    assert cf.rejected.size == 0
    assert np.array_equal(cf.curve.coefficients, cp.curve.coefficients)


def test_the_papers_formulation_and_interpolation_fit_every_sample():
    P, _, _ = _arc(m=120, seed=3, outliers=0.05)
    a = fs.approximate_curve(P, tolerance=0.01, smoothing="paper")
    b = fs.approximate_curve(P, tolerance=0.01, smoothing="paper", robust=False)
    assert a.rejected is None and a.segments == b.segments
    assert np.array_equal(a.curve.coefficients, b.curve.coefficients)
    G, _ = _sheet(n=20)
    G[5, 5, 2] += 1.0
    s = fs.approximate_surface(G, segments=(8, 8))  # segments with the default smoothing: the paper's fit
    assert s.rejected is None


def test_quantisation_step_and_floor():
    rng = np.random.default_rng(0)
    v = np.round(rng.normal(size=5000) * 40) * 0.25
    assert R.quantisation_step(v) == pytest.approx(0.25)
    assert R.quantisation_step(rng.normal(size=5000)) == 0.0
    floor, steps = R.quantisation_floor(np.c_[v, v], normals=np.tile([0.0, 1.0], (10, 1)))
    assert steps == [pytest.approx(0.25)] * 2 and floor == pytest.approx(0.25 / np.sqrt(12))


def test_quantised_height_field_has_its_known_noise():
    # a smooth field stored as integers: the stored values are off the truth by the rounding, whose SD is
    # measured here independently of the estimator; the auto tolerance's noise is within 1.5x of it
    n = 96
    x = np.arange(n, dtype=float)
    X, Y = np.meshgrid(x, x, indexing="ij")
    F = 3.0 + 0.02 * (X - 40) ** 2 / 10 + 2 * np.sin(Y / 15)
    F[:, :30] = 3.0  # a flat background, a third of the grid
    Zq = np.round(F)
    known = float(np.std(Zq[:, 30:] - F[:, 30:]))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fit = fs.approximate_surface(np.stack([X, Y, Zq], -1), tolerance="auto")
    assert known / 1.5 <= fit.noise <= 1.5 * known
    notes = [str(x.message) for x in w if issubclass(x.category, FairsplineWarning)]
    assert sum("quantised" in t for t in notes) >= 1


def test_a_tolerance_below_the_noise_gets_one_notice():
    P, _, sigma = _arc(seed=1, outliers=0.0)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fs.approximate_curve(P, tolerance=0.3 * sigma)
    notes = [str(x.message) for x in w if "below the curve's estimated noise" in str(x.message)]
    assert len(notes) == 1
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fs.approximate_curve(P, tolerance=3 * sigma)
    assert not [x for x in w if "estimated noise" in str(x.message)]


def test_a_fine_lattice_under_coarse_noise_rejects_nothing_and_reads_its_noise():
    """Noise 4-10 times the lattice spacing (a height field on a fine lattice): the one-cell tangents of
    the noise estimate and of the Hampel test point at random there.  The estimate must still read the
    noise (a flat sheet: its normal is z), and a smooth sheet must lose no cell, while planted spikes of
    30 noise widths are still caught."""
    from fairspline.core.noise import estimate_noise_grid

    for n, sigma in ((250, 0.02), (400, 0.01)):
        x = np.linspace(0, 1, n)
        X, Y = np.meshgrid(x, x, indexing="ij")
        rng = np.random.default_rng(n)
        flat = np.dstack([X, Y, sigma * rng.standard_normal(X.shape)])
        assert abs(estimate_noise_grid(flat) / sigma - 1) < 0.05
        Z = 0.2 * np.sin(4 * np.pi * X) * np.cos(3 * np.pi * Y) + 0.1 * X
        G = np.dstack([X, Y, Z + sigma * rng.standard_normal(X.shape)])
        m = np.ones(X.shape, bool)
        assert not R.grid_suspects(G, m, estimate_noise_grid(G)).any()
        cells = rng.choice(n * n, 40, replace=False)
        i, j = np.divmod(cells, n)
        G[i, j, 2] += rng.choice([-1, 1], cells.size) * 30 * sigma
        found = R.grid_suspects(G, m, estimate_noise_grid(G))
        assert found[i, j].sum() >= 36 and found.sum() - found[i, j].sum() == 0


@pytest.mark.slow
def test_a_million_gaussian_cells_lose_nothing_and_planted_spikes_are_found():
    """1000 x 1000 height fields on [0, 1]^2 with z-noise 0.01 (the benchmark's fields and noise): noise along
    z on steep slopes, whose normal part (the noise estimate) is a fraction of it, made the first estimate
    reject 10 Gaussian cells of the field with detail.  None now on the smooth field; on the field with detail
    the Hampel ratio's heavy tail (a spread from 8 neighbours) still leaves at most a few per million,
    whatever the seed's luck.  Spikes of 20-40 noise widths along z are all found on the smooth field."""
    from fairspline.core.noise import estimate_noise_grid

    n = 1000
    x = np.linspace(0, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    smooth = 0.2 * np.sin(4 * np.pi * X) * np.cos(3 * np.pi * Y) + 0.1 * X
    smooth = smooth + 0.3 * np.exp(-((X - 0.35) ** 2 + (Y - 0.6) ** 2) / (2 * 0.08**2))
    detail = 0.2 * np.sin(4 * np.pi * X) * np.cos(3 * np.pi * Y) + 0.05 * np.sin(40 * np.pi * X * Y)
    detail = detail + 0.3 * np.exp(-((X - 0.35) ** 2 + (Y - 0.6) ** 2) / (2 * 0.03**2))
    m = np.ones(X.shape, bool)
    for seed in (5, 11):
        noise = 0.01 * np.random.default_rng(seed).standard_normal(X.shape)
        G = np.dstack([X, Y, smooth + noise])
        assert not R.grid_suspects(G, m, estimate_noise_grid(G)).any()
        D = np.dstack([X, Y, detail + noise])
        assert R.grid_suspects(D, m, estimate_noise_grid(D)).sum() <= 2  # 10 before, on seed 5
    rng = np.random.default_rng(3)
    cells = rng.choice(n * n, 60, replace=False)
    i, j = np.divmod(cells, n)
    G[i, j, 2] += rng.choice([-1, 1], cells.size) * rng.uniform(0.2, 0.4, cells.size)
    found = R.grid_suspects(G, m, estimate_noise_grid(G))
    assert found[i, j].all() and found.sum() == cells.size

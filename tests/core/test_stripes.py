"""Scanner stripes: the anisotropic bending energy against its integral, the residual correlations against
planted AR(1) noise, and the direction-aware fit against the isotropic one on stripes with a known truth."""

import numpy as np
import pytest
import reference_dense as R

import fairspline as fs
from fairspline.core.energies import grid_energy, grid_energy_terms
from fairspline.core.errors import FairsplineError
from fairspline.core.noise import estimate_noise_directions
from fairspline.core.stripes import (
    MAX_RATIO,
    check_anisotropy,
    directional_beta,
    residual_correlation,
    stripe_ratio,
)


@pytest.mark.parametrize("ratio", [1.0, 4.0, 0.1])
def test_anisotropic_thin_plate_equals_its_integral(ratio):
    # the energy of a random spline from its Kronecker terms against Gauss-Legendre quadrature of
    # alpha_u w_u^2 + alpha_v w_v^2 + beta_u w_uu^2 + 2 sqrt(beta_u beta_v) w_uv^2 + beta_v w_vv^2 over the
    # domain, the derivatives from the reference's own symbolic basis
    Lu, Lv, p = 5, 4, 3
    V = np.random.default_rng(3).normal(size=(Lu + p, Lv + p, 3))
    alpha = (0.3, 0.7)
    bu, bv = directional_beta((1.5, 1.5), ratio)
    assert np.isclose(bv / bu, ratio) and np.isclose(np.sqrt(bu * bv), 1.5)
    got = grid_energy(V, grid_energy_terms("thin-plate", (Lu, Lv), (p, p), alpha, (bu, bv)))
    x, w = np.polynomial.legendre.leggauss(6)  # exact for the products of cubic pieces' derivatives
    qu = np.concatenate([k + (x + 1) / 2 for k in range(Lu)])
    qv = np.concatenate([k + (x + 1) / 2 for k in range(Lv)])
    wu, wv = np.tile(w / 2, Lu), np.tile(w / 2, Lv)
    W = np.outer(wu, wv)[..., None]
    d = lambda a, b: R.surface_eval(V, qu, qv, p, a, b)
    want = float(
        np.sum(
            W
            * (
                alpha[0] * d(1, 0) ** 2
                + alpha[1] * d(0, 1) ** 2
                + bu * d(2, 0) ** 2
                + 2 * np.sqrt(bu * bv) * d(1, 1) ** 2
                + bv * d(0, 2) ** 2
            )
        )
    )
    assert got == pytest.approx(want, rel=1e-10)


def _ar1(rng, shape, rho, axis):
    """Unit-variance AR(1) noise along ``axis``, independent across it."""
    e = rng.normal(size=shape)
    x = np.moveaxis(e.copy(), axis, 0)
    s = np.sqrt(1 - rho * rho)
    for i in range(1, x.shape[0]):
        x[i] = rho * x[i - 1] + s * x[i]
    return np.moveaxis(x, 0, axis)


def test_residual_correlation_recovers_planted_ar1():
    rng = np.random.default_rng(0)
    r = _ar1(rng, (200, 300), 0.7, 1)
    mask = rng.random(r.shape) > 0.1
    ru, rv = residual_correlation(np.where(mask, r, np.nan), mask)
    assert abs(ru) < 0.03 and rv == pytest.approx(0.7, abs=0.03)
    # along u instead: the ratio turns over (bend more along u)
    ru2, rv2 = residual_correlation(r.T, mask.T)
    assert (ru2, rv2) == pytest.approx((rv, ru))


def test_stripe_ratio_is_the_noise_variance_ratio():
    assert stripe_ratio(0.02, 0.015) == pytest.approx(0.5625)
    assert stripe_ratio(0.01, 0.015) == pytest.approx(2.25)
    assert stripe_ratio(0.001, 1.0) == MAX_RATIO and stripe_ratio(1.0, 0.001) == 1 / MAX_RATIO
    assert stripe_ratio(np.nan, 0.01) == 1.0 and stripe_ratio(0.0, 0.01) == 1.0


def _striped_sheet(seed, transpose=False):
    """A smooth sheet with white noise plus stripes: an offset per lattice line along v (a scan line's own
    error: the same all along v, independent from line to line)."""
    rng = np.random.default_rng(seed)
    nu, nv = 120, 90
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1.3, nv), indexing="ij")
    z = 0.15 * np.sin(2.5 * u + 0.5) * np.cos(2 * v) + 0.1 * u * v
    noise = 0.002 * rng.normal(size=z.shape) + 0.008 * rng.normal(size=(nu, 1))
    g, truth = np.dstack([u, v, z + noise]), np.dstack([u, v, z])
    if transpose:
        g, truth = g.transpose(1, 0, 2), truth.transpose(1, 0, 2)
    mask = np.ones(g.shape[:2], bool)
    mask[50:58, 40:47] = False  # a hole, filled by the energy
    return g, truth, mask


def _truth_rms(fit, truth):
    u, v = fit.parameters
    return float(np.sqrt(np.mean((fit.surface(u, v)[..., 2] - truth[..., 2]) ** 2)))


@pytest.mark.parametrize("transpose", [False, True])
def test_direction_aware_fit_recovers_striped_truth_better(transpose):
    # at the same tolerance (the RMS of the noise), the fit that picks the stripes' direction itself and bends
    # more across them comes closer to the planted truth than the isotropic one (by at least 1 %), and the
    # same ratio the other way (bending along the stripes) further
    for seed in (1, 2, 3):
        g, truth, mask = _striped_sheet(seed, transpose)
        tol = float(np.sqrt(np.mean((g - truth)[mask][:, 2] ** 2)))
        kw = dict(mask=mask, tolerance=tol, robust=False)
        iso = fs.approximate_surface(g, **kw)
        an = fs.approximate_surface(g, anisotropy="auto", **kw)
        assert iso.anisotropy is None
        # the offsets vary along u (across the lines): bend more along u, or along v when transposed
        assert an.anisotropy == (MAX_RATIO if transpose else 1 / MAX_RATIO)
        assert an.rms_error <= tol
        wrong = fs.approximate_surface(g, anisotropy=1 / an.anisotropy, **kw)  # bending along the stripes
        e_iso, e_an, e_wrong = (_truth_rms(f, truth) for f in (iso, an, wrong))
        assert e_an < 0.99 * e_iso < e_wrong, (seed, e_an, e_iso, e_wrong)


def test_numeric_anisotropy_is_the_directional_beta():
    g, _, mask = _striped_sheet(4)
    a = fs.approximate_surface(g, mask=mask, segments=(20, 25), smoothing=0.5, robust=False, anisotropy=3.0)
    b = fs.approximate_surface(
        g, mask=mask, segments=(20, 25), smoothing=0.5, robust=False, beta=directional_beta((1.0, 1.0), 3.0)
    )
    assert a.anisotropy == 3.0
    np.testing.assert_array_equal(a.surface.coefficients, b.surface.coefficients)


def test_bad_anisotropy_raises():
    for bad in (0, -1, "sideways", np.nan, None):
        with pytest.raises(FairsplineError, match="anisotropy"):
            check_anisotropy(bad)
    assert check_anisotropy(" Auto ") == "auto" and check_anisotropy(2) == 2.0


def test_noise_directions_see_stripes_along_one_direction():
    # white noise of sigma 0.01 everywhere, plus a constant offset per line along v (noise varying only
    # along u): third differences along v see the white part alone, along u both
    rng = np.random.default_rng(5)
    nu, nv = 120, 150
    u, v = np.meshgrid(np.arange(nu) * 1.0, np.arange(nv) * 1.0, indexing="ij")
    z = 0.002 * (u - 60) ** 2 + 0.001 * (v - 75) ** 2
    offs = 0.01 * rng.normal(size=(nu, 1))
    g = np.dstack([u, v, z + 0.01 * rng.normal(size=z.shape) + offs])
    su, sv = estimate_noise_directions(g)
    # along u: white 0.01 and offsets 0.01 (each entering the differences like white noise): sqrt 2
    assert sv == pytest.approx(0.01, rel=0.08)
    assert su == pytest.approx(0.01 * np.sqrt(2), rel=0.08)
    assert estimate_noise_directions(g.transpose(1, 0, 2)) == pytest.approx((sv, su))

"""Fair interpolation with additional control points (ACP, the paper's baseline): against an independent
dense KKT solve on the same knots, its basis by the Cox-de Boor recursion and energy (1) by Gauss
quadrature (tests/core/reference_dense.py), for Table 1 and a 119-point face profile."""

import importlib.machinery
import importlib.util
import os
import warnings

import numpy as np
import pytest
import reference_dense as ref

import fairspline as fs

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _bench_profile():
    """The bench's Table 3 profile (scripts/bench, table3_profile): 119 noisy points with gaps."""
    pytest.importorskip("matplotlib")  # scripts/bench draws its plots with it
    path = os.path.join(ROOT, "scripts", "bench")
    loader = importlib.machinery.SourceFileLoader("fairspline_bench", path)
    spec = importlib.util.spec_from_loader(loader.name, loader)
    bench = importlib.util.module_from_spec(spec)
    loader.exec_module(bench)
    return bench.table3_profile()[0]


def _cases():
    yield "table1", ref.TABLE1
    yield "table2", ref.TABLE2
    rng = np.random.default_rng(3)
    yield "space", np.cumsum(rng.normal(size=(12, 3)), axis=0)


@pytest.fixture(scope="module")
def profile():
    return _bench_profile()


def _check(P, alpha=1.0, beta=1.0, p=3):
    fit = fs.interpolate_curve(P, dof="acp", alpha=alpha, beta=beta, degree=p)
    m = P.shape[0]
    assert fit.segments == 3 * (m - 1) and fit.curve.segments == 3 * (m - 1)
    np.testing.assert_array_equal(fit.parameters, 3.0 * np.arange(m))  # data at every third unit knot
    size = float(np.ptp(P, axis=0).max())
    assert np.abs(fit.curve(fit.parameters) - P).max() <= 1e-9 * size
    assert fit.inserted.size == 0 and fit.inserted_points.shape == (0, P.shape[1])
    dense = ref.fair_interpolate_acp(P, fit.parameters, alpha=alpha, beta=beta, p=p)
    np.testing.assert_allclose(dense["knots"], fit.curve.knots, rtol=0, atol=1e-12)
    scale = float(np.abs(dense["V"]).max())
    assert np.abs(fit.curve.coefficients - dense["V"]).max() <= 1e-9 * scale
    assert abs(fit.energy - dense["energy"]) <= 1e-9 * dense["energy"]
    # and the library's curve, not its V, has that energy: eq. (1) by quadrature of its own derivatives
    xg, wg = np.polynomial.legendre.leggauss(p + 2)
    x = (np.arange(fit.segments)[:, None] + 0.5 * (1 + xg)).ravel()
    w = np.tile(0.5 * wg, fit.segments)
    e = sum(
        weight * float(np.sum(w[:, None] * fit.curve.derivative(x, d) ** 2)) for weight, d in ((alpha, 1), (beta, 2))
    )
    assert abs(e - dense["energy"]) <= 1e-9 * dense["energy"]
    return fit, dense


@pytest.mark.parametrize("name,P", list(_cases()), ids=[c[0] for c in _cases()])
def test_acp_is_the_dense_constrained_minimiser(name, P):
    _check(P)
    _check(P, alpha=0.2, beta=1.0)
    _check(P, alpha=0.0, beta=1.0, p=4)


def test_acp_on_the_119_point_profile(profile):
    assert profile.shape == (119, 2)
    fit, _ = _check(profile)
    assert fit.segments == 354  # the paper's L for its 119 points


def test_acp_minimises_energy_over_interpolants_on_its_knots():
    P = ref.TABLE1
    fit, dense = _check(P)
    # any other interpolant on the same knots: the minimiser plus a null-space move of B
    B = ref.cox_de_boor(fit.parameters, dense["knots"], 3)
    null = np.linalg.svd(B)[2][B.shape[0] :].T
    rng = np.random.default_rng(0)
    for _ in range(5):
        W = dense["V"] + null @ rng.normal(scale=0.1, size=(null.shape[1], 2))
        assert np.abs(B @ W - P).max() < 1e-9
        assert np.einsum("id,ij,jd->", W, dense["K"], W) > fit.energy


def test_dense_reference_knows_the_uniform_basis():
    """The reference's Cox-de Boor basis and quadrature energy on unit knots are eq. (4)'s and the
    cardinal B-spline's: the two reference constructions agree, so neither is wrong alone."""
    L, p = 6, 3
    knots = np.arange(-p, L + p + 1, dtype=float)
    t = np.linspace(0, L, 37)
    for d in (0, 1, 2):
        np.testing.assert_allclose(ref.cox_de_boor(t, knots, p, d), ref.collocation(t, L, p, d), atol=1e-12)
    np.testing.assert_allclose(ref.quadrature_energy_matrix(knots, p, 1.0, 0.0), ref.assemble(L, p, 1), atol=1e-12)
    np.testing.assert_allclose(ref.quadrature_energy_matrix(knots, p, 0.0, 1.0), ref.assemble(L, p, 2), atol=1e-12)


def test_closed_acp_interpolates_on_3m_segments():
    theta = np.linspace(0, 2 * np.pi, 9, endpoint=False)
    P = np.c_[np.cos(theta), 0.6 * np.sin(theta)]
    fit = fs.interpolate_curve(P, dof="acp", closed=True)
    assert fit.segments == 27 and fit.curve.closed
    assert np.abs(fit.curve(fit.parameters) - P).max() <= 1e-9


def test_acp_is_linear_in_the_points():
    """The banded solve takes 20,000 points: 59,997 segments, where the dense KKT would be a matrix of
    80,000^2 doubles (51 GB)."""
    rng = np.random.default_rng(1)
    P = np.cumsum(rng.normal(size=(20000, 2)), axis=0)
    fit = fs.interpolate_curve(P, dof="acp")
    assert fit.segments == 59997
    assert np.abs(fit.curve(fit.parameters) - P).max() <= 1e-9 * np.ptp(P)


def test_bad_dof_says_what_to_do():
    with pytest.raises(fs.FairsplineError, match="dof='spline'.*'adp'.*'acp'"):
        fs.interpolate_curve(ref.TABLE1, dof="spline")
    with pytest.raises(fs.FairsplineError, match="dof"):
        fs.interpolate_curve(ref.TABLE1, dof=None)
    with pytest.raises(fs.FairsplineError, match="adp="):  # adp is still checked
        fs.interpolate_curve(ref.TABLE1, dof="acp", adp="sometimes")
    with pytest.raises(fs.FairsplineError, match="parameterization|chord"):
        fs.interpolate_curve(ref.TABLE1, dof="acp", parameterization="arc")
    with pytest.raises(fs.FairsplineError, match="at least 2"):
        fs.interpolate_curve([[0.0, 0.0]], dof="acp")


def test_adp_default_unchanged():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = fs.interpolate_curve(ref.TABLE1)
        b = fs.interpolate_curve(ref.TABLE1, dof="ADP")
    np.testing.assert_array_equal(a.curve.coefficients, b.curve.coefficients)
    assert a.segments < 24

"""The uniform B-spline basis, Gram and stiffness matrices against exact sympy integrals.

Expected values come from tests/reference_dense.py: the cardinal B-spline is built symbolically by
the truncated-power formula and integrated exactly; eq. (4) of the paper is checked literally.
"""

import numpy as np
import pytest
import reference_dense as R
import scipy.sparse
from scipy.interpolate import BSpline

import fairspline as fs

DEGREES = [2, 3, 4, 5]


def _dense(M):
    return M.toarray() if scipy.sparse.issparse(M) else np.asarray(M)


def test_reference_matches_eq4_literally():
    # sanity of the reference itself: sympy integrals are exactly the paper's matrices
    import sympy as sp

    assert R.local_stiffness_exact(3, 1) == sp.Matrix(R.K1S_PAPER * 120).applyfunc(
        lambda v: sp.Rational(int(round(v)), 120)
    )
    assert R.local_stiffness_exact(3, 2) == sp.Matrix(R.K2S_PAPER * 6).applyfunc(
        lambda v: sp.Rational(int(round(v)), 6)
    )
    # partition of unity and Gram rows summing to the integral of each basis piece
    assert sum(R.segment_basis(3)) == 1


@pytest.mark.parametrize("p", DEGREES)
@pytest.mark.parametrize("d", [0, 1, 2])
def test_local_stiffness_exact(p, d):
    got = np.asarray(fs.bspline.local_stiffness(p, d), dtype=float)
    want = R.local_stiffness(p, d)
    assert got.shape == (p + 1, p + 1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_cubic_stiffness_equals_eq4():
    np.testing.assert_allclose(np.asarray(fs.bspline.local_stiffness(3, 1)), R.K1S_PAPER, atol=1e-12)
    np.testing.assert_allclose(np.asarray(fs.bspline.local_stiffness(3, 2)), R.K2S_PAPER, atol=1e-12)


@pytest.mark.parametrize("p", DEGREES)
@pytest.mark.parametrize("d", [0, 1, 2])
@pytest.mark.parametrize("L", [1, 2, 7])
def test_assembled_stiffness(p, d, L):
    K = fs.bspline.stiffness(L, p, d)
    assert scipy.sparse.issparse(K)
    assert K.shape == (L + p, L + p)
    np.testing.assert_allclose(_dense(K), R.assemble(L, p, d), rtol=0, atol=1e-12)


@pytest.mark.parametrize("p", DEGREES)
@pytest.mark.parametrize("d", [0, 1, 2])
def test_collocation_against_scipy_and_reference(p, d):
    L = 6
    rng = np.random.default_rng(p * 10 + d)
    t = np.r_[0.0, np.sort(rng.uniform(0, L, 40)), np.arange(1.0, L), float(L)]
    B = fs.bspline.collocation(t, L, degree=p, deriv=d)
    assert B.shape == (t.size, L + p)
    B = _dense(B)
    knots = np.arange(-p, L + p + 1, dtype=float)
    if d == 0:
        S = BSpline.design_matrix(t, knots, p).toarray()
    else:
        S = np.column_stack([BSpline(knots, np.eye(L + p)[j], p)(t, nu=d) for j in range(L + p)])
    np.testing.assert_allclose(B, S, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, R.collocation(t, L, p, d), rtol=0, atol=1e-11)


def test_collocation_cubic_joints_are_eq7_rows():
    # at the joints the cubic basis is 1/6 [1 4 1] (the interior rows of eq. 7)
    L = 5
    B = _dense(fs.bspline.collocation(np.arange(L + 1.0), L, degree=3))
    for k in range(L + 1):
        row = np.zeros(L + 3)
        row[k : k + 3] = [1 / 6, 4 / 6, 1 / 6]
        np.testing.assert_allclose(B[k], row, atol=1e-14)


@pytest.mark.parametrize("p", DEGREES)
def test_gram_and_stiffness_are_integrals_of_products(p):
    # quadrature (Gauss-Legendre, exact for these polynomials) of the collocated derivatives
    L = 4
    x, w = np.polynomial.legendre.leggauss(p + 2)
    t = np.concatenate([s + (x + 1) / 2 for s in range(L)])
    ww = np.tile(w / 2, L)
    for d in (0, 1, 2):
        B = R.collocation(t, L, p, d)
        np.testing.assert_allclose(_dense(fs.bspline.stiffness(L, p, d)), B.T @ (ww[:, None] * B), atol=1e-11)


@pytest.mark.parametrize("p", DEGREES)
def test_curve_evaluation_and_derivatives(p):
    rng = np.random.default_rng(p)
    pts = rng.normal(size=(9, 3))
    fit = fs.interpolate_curve(pts, degree=p)
    c = fit.curve
    assert c.degree == p
    L = c.segments
    assert tuple(c.domain) == (0, L)
    V = np.asarray(c.coefficients)
    assert V.shape == (L + p, 3)
    t = np.linspace(0.013, L - 0.017, 61)
    np.testing.assert_allclose(c(t), R.evaluate(V, t, p), atol=1e-10)
    for order in range(1, p):
        np.testing.assert_allclose(c.derivative(t, order), R.evaluate(V, t, p, order), atol=1e-9)
    # central differences of the library's own evaluation
    h = 1e-5
    fd = (c(t + h) - c(t - h)) / (2 * h)
    np.testing.assert_allclose(c.derivative(t, 1), fd, atol=1e-6 * (1 + np.abs(fd).max()))
    fd2 = (c.derivative(t + h, 1) - c.derivative(t - h, 1)) / (2 * h)
    np.testing.assert_allclose(c.derivative(t, 2), fd2, atol=1e-5 * (1 + np.abs(fd2).max()))
    # to_scipy gives the same values
    s = c.to_scipy()
    assert isinstance(s, BSpline)
    np.testing.assert_allclose(s(t), c(t), atol=1e-12)
    np.testing.assert_allclose(s(t, nu=1), c.derivative(t, 1), atol=1e-10)


def test_surface_derivative_against_finite_differences():
    u = np.linspace(0, 1, 8)
    v = np.linspace(0, 1, 7)
    U, W = np.meshgrid(u, v, indexing="ij")
    grid = np.dstack([U, W, np.sin(2 * U) * np.cos(3 * W)])
    sfit = fs.interpolate_surface(grid)
    S = sfit.surface
    (u0, u1), (v0, v1) = S.domain
    uu = np.linspace(u0 + 0.1, u1 - 0.1, 9)
    vv = np.linspace(v0 + 0.1, v1 - 0.1, 8)
    V = np.asarray(S.coefficients)
    np.testing.assert_allclose(S(uu, vv), R.surface_eval(V, uu, vv), atol=1e-10)
    for du, dv in [(1, 0), (0, 1), (1, 1), (2, 0), (0, 2)]:
        np.testing.assert_allclose(S.derivative(uu, vv, du, dv), R.surface_eval(V, uu, vv, 3, du, dv), atol=1e-9)
    h = 1e-5
    fd = (S(uu + h, vv) - S(uu - h, vv)) / (2 * h)
    np.testing.assert_allclose(S.derivative(uu, vv, 1, 0), fd, atol=1e-6)

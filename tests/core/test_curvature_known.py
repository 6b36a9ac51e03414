"""Curvature of fitted curves and surfaces against analytic values on known shapes.

Expected values: sympy derivatives of the exact parametrisations, put through the textbook formulas
(normal = r_u x r_v normalised, H = (EN - 2FM + GL) / (2(EG - F^2)), k1 >= k2; kappa signed in 2-D,
torsion in 3-D).  The library's curvature is also checked against the same formulas applied to its
own derivatives (exactness of curvature.py), then against the truth (accuracy of the fit).
"""

import numpy as np
import pytest
import reference_dense as R
import sympy as sp

import fairspline as fs

us, vs = sp.symbols("u v", real=True)


def analytic_surface_curvature(expr, U, V):
    """expr: sympy 3-vector in (u, v); U, V: arrays of the same shape."""
    r = sp.Matrix(expr)
    parts = [r.diff(us), r.diff(vs), r.diff(us, 2), r.diff(us).diff(vs), r.diff(vs, 2)]
    fns = [sp.lambdify((us, vs), list(pp), "numpy") for pp in parts]
    arrs = []
    for f in fns:
        comps = [np.broadcast_to(np.asarray(c, float), U.shape) for c in f(U, V)]
        arrs.append(np.stack(comps, axis=-1))
    return R.surface_curvature(*arrs)


def sample(expr, u, v):
    f = sp.lambdify((us, vs), list(expr), "numpy")
    U, V = np.meshgrid(u, v, indexing="ij")
    return np.stack([np.broadcast_to(np.asarray(c, float), U.shape) for c in f(U, V)], -1), U, V


SHAPES = {
    # name: (parametrisation, u samples, v samples, truth on the sample grid)
    "plane": ([us, vs, 0.3 * us + 0.2 * vs + 1], np.linspace(-1, 1, 21), np.linspace(-1, 1, 19)),
    "sphere": (
        [2 * sp.sin(us) * sp.cos(vs), 2 * sp.sin(us) * sp.sin(vs), 2 * sp.cos(us)],
        np.linspace(0.6, 1.6, 41),
        np.linspace(0.0, 1.2, 41),
    ),
    "cylinder": ([1.5 * sp.cos(us), 1.5 * sp.sin(us), vs], np.linspace(0.0, 1.5, 41), np.linspace(0.0, 1.0, 31)),
    "saddle": ([us, vs, us**2 - vs**2], np.linspace(-0.5, 0.5, 41), np.linspace(-0.5, 0.5, 41)),
}
EXPECTED = {  # closed forms, outward normals (r_u x r_v) as parametrised above
    "sphere": dict(gaussian=0.25, mean=-0.5, k1=-0.5, k2=-0.5),
    "cylinder": dict(gaussian=0.0, mean=-1 / 3, k1=0.0, k2=-2 / 3),
}


def _interior(n, frac=0.25):
    a = int(round(n * frac))
    return slice(a, n - a)


def test_analytic_reference_closed_forms():
    for name, want in EXPECTED.items():
        expr, u, v = SHAPES[name]
        _, U, V = sample(expr, u, v)
        got = analytic_surface_curvature(expr, U, V)
        for key, val in want.items():
            np.testing.assert_allclose(got[key], val, atol=1e-12)
    # saddle at the origin: K = -4, H = 0, k1 = 2, k2 = -2
    got = analytic_surface_curvature(SHAPES["saddle"][0], np.zeros((1, 1)), np.zeros((1, 1)))
    assert got["gaussian"][0, 0] == pytest.approx(-4)
    assert got["mean"][0, 0] == pytest.approx(0, abs=1e-14)
    assert got["k1"][0, 0] == pytest.approx(2) and got["k2"][0, 0] == pytest.approx(-2)


def _check_library_formula(S, u, v):
    c = S.curvature(u, v)
    ref = R.surface_curvature(
        S.derivative(u, v, 1, 0),
        S.derivative(u, v, 0, 1),
        S.derivative(u, v, 2, 0),
        S.derivative(u, v, 1, 1),
        S.derivative(u, v, 0, 2),
    )
    for key in ("gaussian", "mean", "k1", "k2"):
        np.testing.assert_allclose(c[key], ref[key], rtol=1e-9, atol=1e-10)
    assert np.all(c["k1"] >= c["k2"] - 1e-12)
    return c


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("method", ["interpolate", "approximate"])
def test_surface_curvature_vs_analytic(name, method):
    expr, u, v = SHAPES[name]
    grid, U, V = sample(expr, u, v)
    if method == "interpolate":
        sfit = fs.interpolate_surface(grid)
        tol = 1e-3
    else:
        sfit = fs.approximate_surface(grid, segments=(len(u) // 2, len(v) // 2))
        tol = 5e-3
    pu, pv = (np.asarray(a, float) for a in sfit.parameters)
    iu, iv = _interior(len(u)), _interior(len(v))
    c = _check_library_formula(sfit.surface, pu[iu], pv[iv])
    truth = analytic_surface_curvature(expr, U[iu, iv], V[iu, iv])
    scale = np.max(np.abs(truth["k2"])) + np.max(np.abs(truth["k1"])) + 1e-300
    for key in ("gaussian", "mean", "k1", "k2"):
        s = scale**2 if key == "gaussian" else scale
        err = np.max(np.abs(c[key] - truth[key]))
        if name == "plane":
            assert err < 1e-8, (key, err)
        else:
            assert err / s < tol, (name, method, key, err / s)


def test_saddle_at_origin():
    expr, u, v = SHAPES["saddle"]
    grid, U, V = sample(expr, u, v)
    sfit = fs.interpolate_surface(grid)
    pu, pv = (np.asarray(a, float) for a in sfit.parameters)
    c = sfit.surface.curvature(pu[20:21], pv[20:21])  # the origin is sample (20, 20)
    assert c["gaussian"][0, 0] == pytest.approx(-4, rel=1e-3)
    assert c["mean"][0, 0] == pytest.approx(0, abs=1e-6)  # symmetric data: zero up to rounding
    assert c["k1"][0, 0] == pytest.approx(2, rel=1e-3)
    assert c["k2"][0, 0] == pytest.approx(-2, rel=1e-3)


# --------------------------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------------------------
def _curve_interior(fit, frac=0.25):
    a, b = fit.curve.domain
    return np.linspace(a + frac * (b - a), b - frac * (b - a), 101)


@pytest.mark.parametrize("method", ["interpolate", "approximate"])
def test_circle_curvature(method):
    Rr = 3.0
    th = np.linspace(0, 1.5 * np.pi, 61)
    P = np.c_[Rr * np.cos(th), Rr * np.sin(th)]  # counter-clockwise: kappa > 0
    fit = fs.interpolate_curve(P) if method == "interpolate" else fs.approximate_curve(P, segments=45)
    t = _curve_interior(fit)
    k = fit.curve.curvature(t)["curvature"]
    ref = R.curve_curvature(fit.curve.derivative(t, 1), fit.curve.derivative(t, 2))["curvature"]
    np.testing.assert_allclose(k, ref, rtol=1e-9)
    np.testing.assert_allclose(k, 1 / Rr, rtol=1e-3)
    # clockwise: sign flips
    fit2 = fs.interpolate_curve(P[::-1])
    np.testing.assert_allclose(fit2.curve.curvature(_curve_interior(fit2))["curvature"], -1 / Rr, rtol=1e-3)


@pytest.mark.parametrize("method", ["interpolate", "approximate"])
def test_helix_curvature_and_torsion(method):
    a, b = 2.0, 0.5
    s = np.linspace(0, 4 * np.pi, 121)
    P = np.c_[a * np.cos(s), a * np.sin(s), b * s]
    fit = fs.interpolate_curve(P) if method == "interpolate" else fs.approximate_curve(P, segments=90)
    t = _curve_interior(fit)
    c = fit.curve.curvature(t)
    d1, d2, d3 = (fit.curve.derivative(t, o) for o in (1, 2, 3))
    ref = R.curve_curvature(d1, d2, d3)
    np.testing.assert_allclose(c["curvature"], ref["curvature"], rtol=1e-9)
    np.testing.assert_allclose(c["torsion"], ref["torsion"], rtol=1e-9)
    # least squares on fewer segments than points is a little less accurate than interpolation
    np.testing.assert_allclose(c["curvature"], a / (a * a + b * b), rtol=1e-3 if method == "interpolate" else 3e-3)
    # torsion needs the third derivative, piecewise constant for cubics: a looser (but tight) bound
    np.testing.assert_allclose(c["torsion"], b / (a * a + b * b), rtol=2e-2)
    assert np.all(c["curvature"] >= 0)

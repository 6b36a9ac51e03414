"""The paper's Tables 1 and 2 (Fig. 1, 2, 4, 5): ADP counts, fair interpolation and approximation.

Every expected value is computed here or in tests/reference_dense.py from the paper's equations
(ADP rule; eq. 6-11 for interpolation; eq. 13-15 for approximation), never from the library.
"""

import numpy as np
import pytest
import reference_dense as R
from scipy.interpolate import make_interp_spline

import fairspline as fs

TABLES = {"table1": R.TABLE1, "table2": R.TABLE2}
WEIGHTS = [(1.0, 1.0), (1.0, 0.2), (0.2, 1.0)]  # Fig. 4/5a-b, Fig. 5b, Fig. 5c


def _by_hand_counts(P):
    """The ADP rule spelled out in plain Python (paper steps 1-3, DESIGN.md convention 2)."""
    d = [float(np.hypot(*(P[i + 1] - P[i]))) for i in range(len(P) - 1)]
    du = sum(d) / (len(P) - 1)
    return [max(1, int(np.floor(di / du + 0.5))) for di in d]


# --------------------------------------------------------------------------------------------
# ADP counts
# --------------------------------------------------------------------------------------------
def test_adp_counts_table1_by_hand():
    n = _by_hand_counts(R.TABLE1)
    # chords 2.06, 6.08, 1.49, 1.49, 5.39, 1.16, 1.00, 1.00; mean 2.458 -> ratios .84 2.47 .60 .60 2.19 ...
    assert n == [1, 2, 1, 1, 2, 1, 1, 1]
    assert list(R.adp_counts(R.TABLE1)) == n
    fit = fs.interpolate_curve(R.TABLE1)
    np.testing.assert_array_equal(fit.parameters, [0, 1, 3, 4, 5, 7, 8, 9, 10])
    np.testing.assert_array_equal(fit.inserted, [2, 6])
    assert fit.segments == 10


def test_adp_counts_table2_by_hand():
    n = _by_hand_counts(R.TABLE2)
    # chords ~1.00 1.00 1.02 1.17 5.69 1.17 1.02 1.00 1.00; mean 1.5645 -> interval 4 ratio 3.64
    assert n == [1, 1, 1, 1, 4, 1, 1, 1, 1]  # three unknown points, as p6, p7, p8 in Fig. 1
    fit = fs.interpolate_curve(R.TABLE2)
    np.testing.assert_array_equal(fit.parameters, [0, 1, 2, 3, 4, 8, 9, 10, 11, 12])
    np.testing.assert_array_equal(fit.inserted, [5, 6, 7])
    assert fit.segments == 12


def test_adp_counts_other_parameterizations():
    # centripetal: sqrt of chords; Table 2 interval 4 ratio 2.385/1.2056 = 1.98 -> 2 sub-intervals
    assert list(R.adp_counts(R.TABLE2, "centripetal")) == [1, 1, 1, 1, 2, 1, 1, 1, 1]
    assert list(R.adp_counts(R.TABLE1, "centripetal")) == [1, 2, 1, 1, 2, 1, 1, 1]
    fit = fs.interpolate_curve(R.TABLE2, parameterization="centripetal")
    np.testing.assert_array_equal(fit.inserted, [5])
    fit = fs.interpolate_curve(R.TABLE2, parameterization="uniform")
    assert len(fit.inserted) == 0
    fit = fs.interpolate_curve(R.TABLE1, adp=False)
    assert len(fit.inserted) == 0
    np.testing.assert_array_equal(fit.parameters, np.arange(9))


# --------------------------------------------------------------------------------------------
# Fair interpolation, eq. (9)-(11)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TABLES)
@pytest.mark.parametrize("alpha,beta", WEIGHTS)
def test_fair_interpolation_equals_dense_eq9_11(name, alpha, beta):
    P = TABLES[name]
    ref = R.fair_interpolate_curve(P, alpha=alpha, beta=beta)
    fit = fs.interpolate_curve(P, alpha=alpha, beta=beta)
    assert fit.segments == ref["L"] == fit.curve.segments
    np.testing.assert_allclose(fit.parameters, ref["params"], atol=0)
    np.testing.assert_allclose(fit.inserted, ref["inserted"], atol=0)
    np.testing.assert_allclose(fit.curve.coefficients, ref["V"], rtol=0, atol=1e-9)
    t = np.linspace(0, ref["L"], 501)
    np.testing.assert_allclose(fit.curve(t), R.evaluate(ref["V"], t, 3), rtol=0, atol=1e-9)
    np.testing.assert_allclose(fit.curve(fit.parameters), P, atol=1e-9)
    assert fit.energy == pytest.approx(ref["energy"], rel=1e-9)
    assert fit.rms_error == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", TABLES)
def test_fair_interpolation_without_adp(name):
    P = TABLES[name]
    ref = R.fair_interpolate_curve(P, adp=False)
    fit = fs.interpolate_curve(P, adp=False)
    np.testing.assert_allclose(fit.curve.coefficients, ref["V"], rtol=0, atol=1e-9)
    assert fit.energy == pytest.approx(ref["energy"], rel=1e-9)


def test_end_conditions_are_free_choice_of_rows_irrelevant():
    # the reference's own claim (DESIGN.md 3): eq. (7)'s rows 0, n vs random rows, same curve
    known, _ = R.layout(R.adp_counts(R.TABLE2))
    V1 = R.fair_interpolate_known(R.TABLE2, known, 13, kind="paper")[0]
    V2 = R.fair_interpolate_known(R.TABLE2, known, 13, kind="random", rng=7)[0]
    np.testing.assert_allclose(V1, V2, atol=1e-9)


# --------------------------------------------------------------------------------------------
# Fair approximation, eq. (13)-(15)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TABLES)
@pytest.mark.parametrize("L", [3, 5])
@pytest.mark.parametrize("alpha,beta", WEIGHTS)
def test_fair_approximation_equals_dense_eq13_15(name, L, alpha, beta):
    P = TABLES[name]
    ref = R.fair_approximate_curve(P, L, alpha=alpha, beta=beta)
    fit = fs.approximate_curve(P, segments=L, alpha=alpha, beta=beta)
    assert fit.segments == L == fit.curve.segments
    assert tuple(fit.curve.domain) == (0, L)
    np.testing.assert_allclose(fit.parameters, ref["params"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fit.inserted, ref["inserted"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fit.curve.coefficients, ref["V"], rtol=0, atol=1e-9)
    assert fit.rms_error == pytest.approx(ref["rms"], rel=1e-9, abs=1e-12)
    assert fit.energy == pytest.approx(ref["energy"], rel=1e-9)


def test_approximation_parameters_table1_L3():
    # N = 11 points (9 measured + 2 inserted) at t_k = k * 3 / 10
    fit = fs.approximate_curve(R.TABLE1, segments=3)
    np.testing.assert_allclose(fit.parameters, np.array([0, 1, 3, 4, 5, 7, 8, 9, 10]) * 0.3)
    np.testing.assert_allclose(fit.inserted, [0.6, 1.8])


# --------------------------------------------------------------------------------------------
# Inflections (Fig. 4, 5): the paper's claim that fairing removes extraneous inflections
# --------------------------------------------------------------------------------------------
KAPPA_EPS = 1e-6
END_FRACTION = 0.02  # "interior" inflections: farther than 2% of the domain from either end


def inflections_of(curve_like, t):
    """(total, interior) sign changes of the signed curvature sampled at t."""
    d1 = curve_like(t, 1)
    d2 = curve_like(t, 2)
    k = R.curve_curvature(d1, d2)["curvature"]
    keep = np.abs(k) > KAPPA_EPS
    s, tk = np.sign(k[keep]), t[keep]
    where = 0.5 * (tk[1:] + tk[:-1])[s[1:] != s[:-1]]
    span = t[-1] - t[0]
    interior = np.sum((where > t[0] + END_FRACTION * span) & (where < t[-1] - END_FRACTION * span))
    assert len(where) == R.count_inflections(k, KAPPA_EPS)
    return int(len(where)), int(interior)


def inflection_table():
    rows = {}
    for name, P in TABLES.items():
        r = {}
        d = np.linalg.norm(np.diff(P, axis=0), axis=1)
        u = np.r_[0, np.cumsum(d)]
        tt = np.linspace(0, u[-1], 20001)
        # Type 1 end conditions (tangents given): here the end chords' directions, unit speed
        clamped = ([(1, (P[1] - P[0]) / d[0])], [(1, (P[-1] - P[-2]) / d[-1])])
        for lab, bc in [
            ("scipy chord not-a-knot", None),
            ("scipy chord natural", "natural"),
            ("scipy chord clamped", clamped),
        ]:
            s = make_interp_spline(u, P, k=3, bc_type=bc)
            r[lab] = inflections_of(lambda x, o, s=s: s(x, nu=o), tt)
        for lab, kw in [
            ("fairspline adp=False", dict(adp=False)),
            ("fairspline ADP a=1 b=1", dict()),
            ("fairspline ADP a=1 b=0.2", dict(alpha=1.0, beta=0.2)),
            ("fairspline ADP a=0.2 b=1", dict(alpha=0.2, beta=1.0)),
        ]:
            fit = fs.interpolate_curve(P, **kw)
            t = np.linspace(0, fit.segments, 20001)
            r[lab] = inflections_of(fit.curve.derivative, t)
            # the library's curvature agrees with the derivative formula
            k_lib = fit.curve.curvature(t[::97])["curvature"]
            k_ref = R.curve_curvature(fit.curve.derivative(t[::97], 1), fit.curve.derivative(t[::97], 2))["curvature"]
            np.testing.assert_allclose(k_lib, k_ref, rtol=1e-9, atol=1e-12)
        rows[name] = r
    return rows


def data_polygon_inflections(P):
    """Sign changes of the turning of the data polygon (zero turns skipped): the data's own."""
    d = np.diff(P, axis=0)
    c = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    s = np.sign(c[np.abs(c) > 1e-12])
    return int(np.sum(s[1:] != s[:-1]))


# Measured (see the printout); (total, interior).  Honest reading:
#  * fair+ADP removes the extraneous inflections of the *uniform-parameter* plain interpolant
#    (adp=False: 8 -> 4 and 9 -> 5), which is what Fig. 4a/4c and 5a/5b show;
#  * against plain cubic interpolation on *chord-length* parameters it does not remove any: the
#    interior inflections are the same three (near x = 2.6, 5.4, 8.0 on Table 1; x = 1.2, 4.5, 7.8
#    on Table 2), and the free end conditions add tiny ones (|kappa| < 0.02) within 0.5% of the ends.
#  * the data polygons themselves turn sign 2 times (Table 1) and once (Table 2).
EXPECTED_INFLECTIONS = {
    "table1": {
        "scipy chord not-a-knot": (3, 3),
        "scipy chord natural": (3, 3),
        "scipy chord clamped": (5, 4),
        "fairspline adp=False": (8, 6),
        "fairspline ADP a=1 b=1": (4, 3),
        "fairspline ADP a=1 b=0.2": (4, 3),
        "fairspline ADP a=0.2 b=1": (4, 3),
    },
    "table2": {
        "scipy chord not-a-knot": (3, 3),
        "scipy chord natural": (3, 3),
        "scipy chord clamped": (5, 5),
        "fairspline adp=False": (9, 7),
        "fairspline ADP a=1 b=1": (5, 3),
        "fairspline ADP a=1 b=0.2": (5, 3),
        "fairspline ADP a=0.2 b=1": (5, 3),
    },
}


def test_inflection_counts(capsys):
    rows = inflection_table()
    with capsys.disabled():
        print()
        for name, r in rows.items():
            print(
                f"  inflections (total, interior) {name} [data polygon: "
                f"{data_polygon_inflections(TABLES[name])}]: " + ", ".join(f"{k}: {v}" for k, v in r.items())
            )
    assert data_polygon_inflections(R.TABLE1) == 2
    assert data_polygon_inflections(R.TABLE2) == 1
    for name in TABLES:
        r = rows[name]
        # the reference curve gives the same count as the library (same curve to 1e-9)
        ref = R.fair_interpolate_curve(TABLES[name])
        t = np.linspace(0, ref["L"], 20001)
        assert inflections_of(lambda x, o, V=ref["V"]: R.evaluate(V, x, 3, o), t) == r["fairspline ADP a=1 b=1"]
        # true: fairing with ADP has fewer inflections than the plain (uniform) interpolant
        for lab in ("fairspline ADP a=1 b=1", "fairspline ADP a=1 b=0.2", "fairspline ADP a=0.2 b=1"):
            assert r[lab][0] < r["fairspline adp=False"][0]
            assert r[lab][1] < r["fairspline adp=False"][1]
            # ... and no more interior ones than chord-length cubic interpolation (but not fewer)
            assert r[lab][1] == r["scipy chord not-a-knot"][1]
    assert rows == EXPECTED_INFLECTIONS

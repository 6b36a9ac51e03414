"""Property tests (hypothesis, bounded) on random data, degrees 2-5.

Interpolation goes through the data; fits are affine-equivariant; the fair interpolant has the least
energy among all interpolants on its knot vector (others built by the reference with perturbed
free unknowns, energies from the reference's own K); the least L meets the tolerance and L-1 does
not; curves equal the dense reference for all degrees.
"""

import re
import warnings

import numpy as np
import pytest
import reference_dense as R
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import fairspline as fs

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
seeds = st.integers(0, 2**32 - 1)
degrees = st.integers(2, 5)
dims = st.sampled_from([2, 3])


def random_points(seed, dim, m_min=4, m_max=11):
    """A walk with uneven steps (some long ones, so that ADP inserts points)."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(m_min, m_max + 1))
    d = rng.normal(size=(m - 1, dim))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    lengths = rng.uniform(0.3, 1.5, m - 1)
    lengths[rng.random(m - 1) < 0.25] *= rng.uniform(2.5, 5.0)
    P = np.vstack([np.zeros(dim), np.cumsum(d * lengths[:, None], axis=0)])
    return P + rng.normal(size=dim) * 3


def weights(seed):
    rng = np.random.default_rng(seed + 1)
    return float(rng.choice([1.0, 0.2, 3.0])), float(rng.choice([1.0, 0.2, 3.0]))


@SETTINGS
@given(seed=seeds, p=degrees, dim=dims)
def test_interpolation_passes_through_points_and_equals_reference(seed, p, dim):
    P = random_points(seed, dim)
    alpha, beta = weights(seed)
    fit = fs.interpolate_curve(P, degree=p, alpha=alpha, beta=beta, adp="paper")  # the reference's rule
    scale = np.abs(P).max()
    np.testing.assert_allclose(fit.curve(fit.parameters), P, rtol=0, atol=1e-8 * scale)
    ref = R.fair_interpolate_curve(P, p=p, alpha=alpha, beta=beta)
    np.testing.assert_array_equal(fit.inserted, ref["inserted"])
    np.testing.assert_allclose(fit.curve.coefficients, ref["V"], rtol=0, atol=1e-8 * scale)
    assert fit.energy == pytest.approx(ref["energy"], rel=1e-7)


@SETTINGS
@given(seed=seeds, p=degrees, dim=dims, adp=st.booleans())
def test_fair_interpolant_has_least_energy(seed, p, dim, adp):
    P = random_points(seed, dim)
    alpha, beta = weights(seed)
    fit = fs.interpolate_curve(P, degree=p, alpha=alpha, beta=beta, adp="paper" if adp else False)
    rng = np.random.default_rng(seed + 2)
    n_sub = R.adp_counts(P) if adp else np.ones(len(P) - 1, int)
    known, inserted = R.layout(n_sub)
    N = len(P) + inserted.size
    K = R.energy_matrix(N - 1, p, alpha, beta)
    scale = np.abs(P).max()
    for kind in ("paper", "random"):
        # other interpolants on the same knot vector: random end conditions / inserted values
        V0, X0, _, _ = R.fair_interpolate_known(P, known, N, p=p, alpha=alpha, beta=beta, kind=kind, rng=seed)
        X = X0 + rng.normal(size=X0.shape) * rng.choice([1e-3, 0.1, 1.0])
        V, _, _, _ = R.fair_interpolate_known(
            P, known, N, p=p, alpha=alpha, beta=beta, kind=kind, rng=seed, X_override=X
        )
        np.testing.assert_allclose(R.evaluate(V, known, p), P, atol=1e-8 * scale)
        e_other = float(np.einsum("id,ij,jd->", V, K, V))
        assert fit.energy <= e_other * (1 + 1e-9) + 1e-12
        # and the library's curve is the minimiser, so its energy is the reference optimum
        assert fit.energy == pytest.approx(float(np.einsum("id,ij,jd->", V0, K, V0)), rel=1e-7)


def _random_similarity(rng, dim):
    Q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    return Q * rng.uniform(0.2, 5.0), rng.normal(size=dim) * 10


def _random_affine(rng, dim):
    while True:
        A = rng.normal(size=(dim, dim))
        if np.linalg.cond(A) < 20:
            return A, rng.normal(size=dim) * 10


@SETTINGS
@given(seed=seeds, p=degrees, dim=dims, approx=st.booleans())
def test_affine_equivariance(seed, p, dim, approx):
    rng = np.random.default_rng(seed)
    P = random_points(seed, dim, m_min=8, m_max=12)

    def run(Q, par):
        if approx:
            N = len(Q) + int(np.sum(R.adp_counts(Q, par) - 1))
            return fs.approximate_curve(
                Q, segments=max(1, min(4, N - p)), degree=p, parameterization=par, adp="paper", alpha=1.0
            )
        return fs.interpolate_curve(Q, degree=p, parameterization=par, adp="paper")

    # similarities keep chord ratios, hence the ADP layout; general affine maps with "uniform"
    for par, make in (("chord", _random_similarity), ("centripetal", _random_similarity), ("uniform", _random_affine)):
        A, b = make(rng, dim)
        f0 = run(P, par)
        f1 = run(P @ A.T + b, par)
        np.testing.assert_allclose(f1.parameters, f0.parameters, atol=1e-12)
        np.testing.assert_allclose(f1.inserted, f0.inserted, atol=1e-12)
        t = np.linspace(*f0.curve.domain, 57)
        want = f0.curve(t) @ A.T + b
        np.testing.assert_allclose(f1.curve(t), want, rtol=0, atol=1e-8 * np.abs(want).max())


@SETTINGS
@given(seed=seeds, p=degrees, dim=dims, pick=st.floats(0.05, 0.95))
def test_least_L_meets_tolerance_and_L_minus_1_does_not(seed, p, dim, pick):
    rng = np.random.default_rng(seed)
    P = random_points(seed, dim, m_min=10, m_max=16) + rng.normal(size=(1, dim)) * 0.0
    P = P + rng.normal(scale=0.05, size=P.shape)  # a little noise
    r = int(np.sum(R.adp_counts(P) - 1))
    N = len(P) + r
    # well-posed L only: A = B^T B nonsingular (L + p <= N) and fewer unknown points than the
    # control points can absorb (r < L + p - 1), else the fair X is not unique
    Ls = [L for L in range(1, N - p + 1) if r < L + p - 1]
    try:
        rms = [R.fair_approximate_curve(P, L, p=p)["rms"] for L in Ls]
    except np.linalg.LinAlgError:
        # more inserted points in one segment than its p + 1 basis functions tell apart: X is not
        # unique and the reference's eq. (11) is singular (seed 206336, p 2), so there is no answer to check
        assume(False)
    lo, hi = min(rms), max(rms)
    # below Ls[0] the fair approximation degenerates to a constant curve (the unknown points can
    # absorb every non-constant control mode, see the report); keep the tolerance under those
    # the degenerate L below Ls[0] (and the search passing through them) warn that the fit is not
    # unique: recorded and checked to come from those L only, not let through
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        degenerate = [
            fs.approximate_curve(P, segments=L, degree=p, adp="paper", alpha=1.0).rms_error for L in range(1, Ls[0])
        ]
        hi = min([hi] + [0.999 * e for e in degenerate])
        assume(hi > lo)
        tol = lo + pick * (hi - lo)
        fit = fs.approximate_curve(
            P, tolerance=tol, degree=p, smoothing="paper", adp="paper", alpha=1.0
        )  # the paper's least L
        L = fit.segments
        assert fit.rms_error <= tol
        scale = np.abs(P).max()
        # within 50 times the backward-stable bound cond * eps * |V| (as in test_near_degenerate_accuracy)
        ref = R.fair_approximate_curve(P, L, p=p)
        bound = 50 * R.approx_condition(P, L, p=p) * np.finfo(float).eps * np.abs(ref["V"]).max()
        if L + p == N:
            # A is square: the fit interpolates every point, so rms is 0 in exact arithmetic; the dense
            # reference (K_A = A^-T K A^-1) loses about 1e-6 here to conditioning, so compare to 0
            assert fit.rms_error <= max(1e-6 * scale, bound) and rms[Ls.index(L)] <= max(1e-5 * scale, bound)
        else:
            assert fit.rms_error == pytest.approx(rms[Ls.index(L)], rel=1e-6, abs=max(1e-7 * scale, bound))
        if L > 1:
            prev = fs.approximate_curve(P, segments=L - 1, degree=p, adp="paper", alpha=1.0)
            assert prev.rms_error > tol
            if L - 1 in Ls:
                # the dense reference is only as accurate as its conditioning allows (seed 198545170, p 5:
                # cond 2.4e8, the reference off by 3e-6 where 50-digit arithmetic puts ours within 3e-9)
                ref1 = R.fair_approximate_curve(P, L - 1, p=p)
                bound1 = 50 * R.approx_condition(P, L - 1, p=p) * np.finfo(float).eps * np.abs(ref1["V"]).max()
                assert prev.rms_error == pytest.approx(rms[Ls.index(L - 1)], rel=1e-6, abs=max(1e-7 * scale, bound1))
    for w in caught:
        text = str(w.message)
        assert issubclass(w.category, fs.FairsplineWarning) and "the fit is not unique" in text, text
        k = int(re.search(r"against (\d+) control points", text).group(1))
        if r < k - 1:
            # the other source of the warning: the KKT's banded LU met a pivot at rounding level. That is
            # an X not unique, or (seed 312807093, p 5, L 7: a false alarm, the dense eq. (11) solves) an
            # ill-conditioned one; the dense reference must then be ill-conditioned too (cond 2.5e8 there,
            # at most 3e7 at the well-posed L of that seed)
            assert R.approx_condition(P, k - p, p=p) > 1e8, text
    if Ls[0] > 1:
        assert caught  # the degenerate fits above did warn


@SETTINGS
@given(seed=seeds, p=degrees, dim=dims, frac=st.floats(0.2, 0.9))
def test_approximation_equals_reference(seed, p, dim, frac):
    P = random_points(seed, dim, m_min=8, m_max=14)
    alpha, beta = weights(seed)
    r = int(np.sum(R.adp_counts(P) - 1))
    N = len(P) + r
    L = max(r - p + 2, 1, int(frac * (N - p)))
    # well-conditioned problems only here; near-degenerate ones: test_near_degenerate_accuracy
    assume(R.approx_condition(P, L, p=p, alpha=alpha, beta=beta) < 1e4)
    ref = R.fair_approximate_curve(P, L, p=p, alpha=alpha, beta=beta)
    fit = fs.approximate_curve(P, segments=L, degree=p, alpha=alpha, beta=beta, adp="paper")
    scale = np.abs(P).max()
    vscale = max(scale, np.abs(ref["V"]).max())  # near-degenerate L can give wild polygons
    np.testing.assert_allclose(fit.curve.coefficients, ref["V"], rtol=0, atol=1e-8 * vscale)
    assert fit.rms_error == pytest.approx(ref["rms"], rel=1e-7, abs=1e-10 * vscale)
    assert fit.energy == pytest.approx(ref["energy"], rel=1e-6, abs=1e-10 * vscale**2)


# ill-conditioned eq. (11) (the unknowns nearly absorb every control mode): the dense eq. (11)
# solve (checked against a 40-digit mpmath solve: error 3e-10) stays accurate; the library lost
# ~4 more digits (error 2.7e-6 on control points of size 8) when this was written.
NEAR_DEGENERATE = [(5, 2, 3, 0.25)]


@pytest.mark.parametrize("seed,p,dim,frac", NEAR_DEGENERATE)
def test_near_degenerate_accuracy(seed, p, dim, frac):
    P = random_points(seed, dim, m_min=8, m_max=14)
    alpha, beta = weights(seed)
    r = int(np.sum(R.adp_counts(P) - 1))
    N = len(P) + r
    L = max(r - p + 2, 1, int(frac * (N - p)))
    assert (L, r, N) == (5, 5, 17)
    assert R.approx_condition(P, L, p=p, alpha=alpha, beta=beta) > 1e6
    ref = R.fair_approximate_curve(P, L, p=p, alpha=alpha, beta=beta)
    fit = fs.approximate_curve(P, segments=L, degree=p, alpha=alpha, beta=beta, adp="paper")
    # 50 times the backward-stable bound  cond * eps * |V|
    cond = R.approx_condition(P, L, p=p, alpha=alpha, beta=beta)
    atol = 50 * cond * np.finfo(float).eps * np.abs(ref["V"]).max()
    assert atol < 3e-7
    np.testing.assert_allclose(fit.curve.coefficients, ref["V"], rtol=0, atol=atol)


def test_bad_input_raises_fairspline_error():
    assert issubclass(fs.FairsplineError, ValueError)
    P = R.TABLE1
    bad = [
        lambda: fs.interpolate_curve(P[:1]),
        lambda: fs.interpolate_curve(np.r_[P, [[np.nan, 1.0]]]),
        lambda: fs.approximate_curve(P),
        lambda: fs.approximate_curve(P, segments=3, tolerance=0.1),
        lambda: fs.approximate_curve(P, segments=9),  # L + 3 > N = 11
        lambda: fs.interpolate_curve(P, degree=1),
        lambda: fs.interpolate_curve(P, alpha=-1.0),
        lambda: fs.interpolate_curve(P, parameterization="foo"),
        lambda: fs.interpolate_surface(np.zeros((5, 5))),
        lambda: fs.interpolate_surface(np.random.default_rng(0).random((5, 5, 3)), mask=np.ones((4, 5), bool)),
        lambda: fs.interpolate_surface(np.random.default_rng(0).random((5, 5, 3)), energy="foo"),
    ]
    for f in bad:
        with pytest.raises(fs.FairsplineError):
            f()
    fs.approximate_curve(P, segments=8)  # the largest valid L

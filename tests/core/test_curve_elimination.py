# SPDX-License-Identifier: GPL-3.0-or-later
"""Curves in O(N) memory: the interpolation with its constraints eliminated against the banded KKT system
and the paper's dense eq. (9)-(11); the block-wise passes against their whole-array formulas."""

import numpy as np
import pytest
import reference_dense as R

import fairspline as fs
from fairspline.core.parameterize import adp_counts
from fairspline.core.solvers import AxisSolver, EliminatedInterpolation


def _case(rng, N, p):
    known = rng.random(N) < rng.uniform(0.3, 1.0)
    known[0] = known[-1] = True
    alpha, beta = (0.0, 1.0) if rng.random() < 0.3 else (float(rng.uniform(0, 2)), float(rng.uniform(0.01, 2)))
    P = rng.normal(size=(int(known.sum()), 3)) * 10 ** rng.uniform(-3, 3)
    return known, alpha, beta, P


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("seed", range(6))
def test_elimination_equals_dense_paper(seed, p):
    # eq. (9)-(11) literally: V = A^-1 (D X + D0), X from the dense K_A = A^-T K A^-1
    rng = np.random.default_rng(seed)
    for _ in range(10):
        N = int(rng.integers(2, 30))
        known, alpha, beta, P = _case(rng, N, p)
        V_ref, *_ = R.fair_interpolate_known(P, np.flatnonzero(known), N, alpha=alpha, beta=beta, p=p)
        V, X = EliminatedInterpolation(known, degree=p, alpha=alpha, beta=beta).solve(P)
        scale = np.abs(V_ref).max()
        np.testing.assert_allclose(V, V_ref, rtol=0, atol=1e-9 * scale)
        # the inserted points lie on the curve, and the measured ones are interpolated
        B = R.collocation(np.arange(N, dtype=float), N - 1, p)
        np.testing.assert_allclose(B[known] @ V, P, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(X, B[~known] @ V, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("p", [2, 3])
def test_elimination_equals_banded_kkt(p):
    # the saddle-point system (V and the multipliers, banded LU) against the eliminated one: the same
    # minimiser, to rounding, on curves short (the band held whole) and long (held as its ends)
    rng = np.random.default_rng(10 + p)
    for N in [2, 3, 5, 9, 13, 40, 300, 2000]:
        for _ in range(4):
            known, alpha, beta, P = _case(rng, N, p)
            kkt = AxisSolver(known, mode="interpolate", degree=p, alpha=alpha, beta=beta)
            V0, X0 = kkt.solve(P)
            new = EliminatedInterpolation(known, degree=p, alpha=alpha, beta=beta)
            V1, X1 = new.solve(P)
            scale = np.abs(V0).max()
            np.testing.assert_allclose(V1, V0, rtol=0, atol=1e-10 * scale)
            np.testing.assert_allclose(X1, X0, rtol=0, atol=1e-10 * scale)
            assert new.energy(V1) == pytest.approx(kkt.energy(V0), rel=1e-9, abs=1e-12 * scale**2)


def test_elimination_over_many_blocks():
    # 200,000 points (several blocks of the assembly) with runs of gaps: against the banded KKT
    rng = np.random.default_rng(7)
    N = 200_000
    known = rng.random(N) < 0.8
    known[0] = known[-1] = True
    P = np.cumsum(rng.normal(size=(int(known.sum()), 2)), axis=0)
    V0, X0 = AxisSolver(known, mode="interpolate", degree=3).solve(P)
    V1, X1 = EliminatedInterpolation(known, degree=3).solve(P)
    scale = np.abs(V0).max()
    np.testing.assert_allclose(V1, V0, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(X1, X0, rtol=0, atol=1e-10 * scale)


def test_approximation_by_blocks_equals_collocation_matrix():
    # B_K^T P by blocks of points against the sparse collocation matrix, over several blocks
    rng = np.random.default_rng(3)
    N = 150_001
    known = np.ones(N, bool)
    s = AxisSolver(known, mode="approximate", segments=N // 10, degree=3)
    P = rng.normal(size=(N, 3))
    np.testing.assert_allclose(s._bkt(P), s.BK.T @ P, rtol=0, atol=1e-12 * np.abs(P).sum(axis=0).max())
    fit = fs.approximate_curve(np.c_[np.arange(N) * 1e-3, P[:, :2]], segments=N // 10)
    B = fs.core.bspline.collocation(fit.parameters, fit.segments, 3)
    Q = np.c_[np.arange(N) * 1e-3, P[:, :2]]
    res = Q - B @ fit.curve.coefficients
    assert fit.rms_error == pytest.approx(np.sqrt((res * res).sum() / (N - 1)), rel=1e-10)
    # the normal equations B^T B V = B^T P hold (the plain least-squares fit, no inserted points)
    g = B.T @ res
    assert np.abs(g).max() <= 1e-9 * np.abs(B.T @ Q).max()


def test_blockwise_chords_and_gaps():
    # adp_counts over 300,000 points (five blocks) with planted gaps: every gap found, nothing else,
    # and the whole-array chord formula gives the same counts under the paper's rule
    rng = np.random.default_rng(5)
    m = 300_000
    x = np.arange(m, dtype=float)
    for g in (1000, 65_536, 131_070, 250_000):  # gaps of 5 spacings, some at block edges
        x[g:] += 4.0
    P = np.c_[x, 1e-3 * rng.normal(size=m)]
    counts = adp_counts(P)
    assert sorted(np.flatnonzero(counts > 1)) == [999, 65_535, 131_069, 249_999]
    chord = np.linalg.norm(np.diff(P, axis=0), axis=1)
    paper = np.maximum(1, np.floor(chord / chord.mean() + 0.5)).astype(np.int64)
    np.testing.assert_array_equal(adp_counts(P, rule="paper"), paper)


def test_interpolation_keeps_public_results():
    # through the public API: the curve passes through every point and the parameters are the joints
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 20, 400))
    P = np.c_[np.cos(t), np.sin(t), 0.1 * t]
    for p in (2, 3, 4):  # 4: the banded KKT system, kept for degrees whose rows are not tridiagonal
        fit = fs.interpolate_curve(P, degree=p, adp="paper")
        np.testing.assert_allclose(fit.curve(fit.parameters), P, rtol=0, atol=1e-9)
        assert len(fit.inserted) > 0


def test_input_left_alone():
    # the tridiagonal solves overwrite their right-hand sides: a column-major input (contiguous columns)
    # must not be the one overwritten
    P = np.asfortranarray(np.c_[np.arange(10.0), [0.0, 0.1, 0.2, 0.4, 1.0, 6.6, 7.2, 7.4, 7.5, 7.6]])
    before = P.copy()
    fs.interpolate_curve(P)
    fs.interpolate_curve(P, degree=2)
    np.testing.assert_array_equal(P, before)


def test_public_interpolation_of_a_long_curve_equals_the_kkt():
    # above the size where interpolate_curve eliminates the constraints: its control points against the
    # banded saddle-point system's on the same layout
    from fairspline.core.curves import _ELIMINATE

    rng = np.random.default_rng(4)
    N = _ELIMINATE + 5000
    t = np.sort(rng.uniform(0, 50, N))
    P = np.c_[np.cos(t), np.sin(t), 0.05 * t]
    for p in (2, 3):
        fit = fs.interpolate_curve(P, degree=p, adp="paper")
        assert len(fit.inserted) > 0
        known = np.zeros(N + len(fit.inserted), bool)
        known[fit.parameters.astype(int)] = True
        V, _ = AxisSolver(known, mode="interpolate", degree=p).solve(P)
        np.testing.assert_allclose(fit.curve.coefficients, V, rtol=0, atol=1e-10 * np.abs(V).max())

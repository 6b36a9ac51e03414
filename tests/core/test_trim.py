# SPDX-License-Identifier: GPL-3.0-or-later
"""The trim curve of a CAD face (core.trim.fair_closed_curve) on the engine's periodic machinery gives
the curve the CAD writer's own dense solve gave, within 1e-9: that solve, with its own wrap of the
collocation matrix and its own assembly of the periodic bending matrix from the local stiffness, is
kept here as the independent reference."""

import numpy as np
import pytest
import scipy.sparse as sp

from fairspline import FairsplineError
from fairspline.core.bspline import UniformBSpline, collocation, local_stiffness
from fairspline.core.trim import fair_closed_curve


def reference(points, *, tolerance, degree=3, smoothing=0.01):
    """The dense solve io/cad.py carried before the trim moved to the core."""
    P = np.asarray(points, float)
    if np.allclose(P[0], P[-1]):
        P = P[:-1]
    step = np.linalg.norm(np.diff(np.vstack([P, P[:1]]), axis=0), axis=1)
    keep = step > 1e-12 * max(float(np.abs(P).max()), 1e-300)
    P, step = P[keep], step[keep]
    m = len(P)
    s = np.concatenate([[0.0], np.cumsum(step)[:-1]]) / step.sum()
    p = int(degree)
    K_loc = local_stiffness(p, 2)
    L = max(4, min(m, int(np.ceil(m / 16))))
    while True:
        B = collocation(s * L, L, p).tocoo()
        B = sp.csr_matrix((B.data, (B.row, B.col % L)), shape=(B.shape[0], L))
        K = np.zeros((L, L))
        idx = (np.arange(L)[:, None] + np.arange(p + 1)) % L
        for seg in range(L):
            K[np.ix_(idx[seg], idx[seg])] += K_loc
        A = (B.T @ B).toarray()
        lam = smoothing * m / L * np.trace(A) / max(np.trace(K), 1e-300)
        c = np.linalg.solve(A + lam * K, B.T @ P)
        dev = float(np.linalg.norm(B @ c - P, axis=1).max())
        if dev <= tolerance or L >= m:
            break
        L = min(m, 2 * L)
    return UniformBSpline(c[np.arange(L + p) % L], p)


def staircase(seed, n=40):
    """The boundary of a random blob of grid cells, as the CAD writer traces one (cell corners)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    r = 12 + 3 * np.sin(np.arctan2(i - n / 2, j - n / 2) * 3 + rng.random() * 6)
    inside = np.hypot(i - n / 2, j - n / 2) < r
    import contourpy

    (line, *_) = contourpy.contour_generator(z=np.pad(inside, 1).astype(float)).lines(0.5)
    return line


CASES = [
    (
        "circle",
        np.c_[
            np.cos(np.linspace(0, 2 * np.pi, 90, endpoint=False)), np.sin(np.linspace(0, 2 * np.pi, 90, endpoint=False))
        ]
        * 20,
        0.05,
    ),
    ("noisy 3-D loop", None, 0.2),
    ("staircase 1", "stair1", 1.0),
    ("staircase 2", "stair2", 1.0),
]


@pytest.mark.parametrize("degree", [2, 3, 5])
@pytest.mark.parametrize("name, pts, tol", CASES, ids=[c[0] for c in CASES])
def test_the_trim_curve_is_the_dense_solves(name, pts, tol, degree):
    if pts is None:
        t = np.linspace(0, 2 * np.pi, 150, endpoint=False)
        pts = np.c_[np.cos(t), np.sin(t), 0.3 * np.sin(3 * t)] * 10 + np.random.default_rng(3).normal(0, 0.05, (150, 3))
    elif isinstance(pts, str):
        pytest.importorskip("contourpy")
        pts = staircase(int(pts[-1]))
    got, ref = fair_closed_curve(pts, tolerance=tol, degree=degree), reference(pts, tolerance=tol, degree=degree)
    assert got.segments == ref.segments and got.degree == ref.degree
    scale = np.abs(ref.coefficients).max()
    np.testing.assert_allclose(got.coefficients, ref.coefficients, rtol=0, atol=1e-9 * scale)


def test_too_few_points():
    with pytest.raises(FairsplineError, match="at least 3 distinct points"):
        fair_closed_curve([[0, 0], [1, 1], [0, 0]], tolerance=1)

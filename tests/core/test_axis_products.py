"""The B_K^T product of the separable fit's passes (core/solvers.py, ``AxisSolver._bkt``), against the
collocation matrix of the measured points, on both of its paths: runs of points summed for every column
at once (a grid's lines: many columns, sorted parameters) and a bincount per column (few columns)."""

import numpy as np
import pytest

from fairspline.core.bspline import collocation
from fairspline.core.solvers import AxisSolver


@pytest.mark.parametrize(
    "N, L, k, p", [(425, 275, 600, 3), (300, 200, 70, 2), (3000, 200, 70, 3), (97, 13, 50, 5), (1000, 50, 3, 3)]
)
def test_bkt_is_the_collocation_transpose_product(N, L, k, p):
    rng = np.random.default_rng(N + L + k)
    known = rng.random(N) > 0.2
    known[[0, -1]] = True
    s = AxisSolver(known, mode="approximate", segments=L, degree=p, alpha=1.0, beta=1.0)
    flat = rng.standard_normal((int(known.sum()), k))
    want = collocation(s.t[known], L, p).toarray().T @ flat
    assert np.allclose(s._bkt(flat), want, rtol=0, atol=1e-12 * np.abs(want).max())

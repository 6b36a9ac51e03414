# SPDX-License-Identifier: GPL-3.0-or-later
"""Do two sets of triangles cut through each other?  (numpy only; used to guard hole patches.)

Two triangles that share no vertex intersect when an edge of one crosses the other (coplanar contact
aside, which a patch over a height field cannot make with a surface elsewhere).  An edge p -> q crosses
triangle (a, b, c) when p and q lie on opposite sides of its plane and the line through them passes
inside it: the three signed volumes of (p, q) with the triangle's edges have one sign.
"""

from __future__ import annotations

import numpy as np

__all__ = ["triangles_cross"]

_PAIRS = 1 << 20  # triangle pairs per numpy chunk


def _vol(a, b, c, d):
    return np.einsum("...i,...i->...", np.cross(b - a, c - a), d - a)


def _edge_crosses(p, q, a, b, c):
    dp, dq = _vol(a, b, c, p), _vol(a, b, c, q)
    s1, s2, s3 = _vol(p, q, a, b), _vol(p, q, b, c), _vol(p, q, c, a)
    side = dp * dq < 0
    inside = ((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0))
    return side & inside


def triangles_cross(A, B):
    """(len(A),) bool: which triangles of A cross some triangle of B.

    Parameters
    ----------
    A, B : (n, 3, 3) and (m, 3, 3) triangle corner coordinates, sharing no vertex.

    Returns
    -------
    (n,) bool array
    """
    A = np.asarray(A, float).reshape(-1, 3, 3)
    B = np.asarray(B, float).reshape(-1, 3, 3)
    out = np.zeros(len(A), bool)
    if not len(A) or not len(B):
        return out
    alo, ahi, blo, bhi = A.min(1), A.max(1), B.min(1), B.max(1)
    step = max(1, _PAIRS // len(B))
    for i0 in range(0, len(A), step):
        i = np.arange(i0, min(len(A), i0 + step))
        near = np.all((alo[i, None] <= bhi[None]) & (blo[None] <= ahi[i, None]), axis=-1)
        ia, ib = np.nonzero(near)
        if not len(ia):
            continue
        ta, tb = A[i[ia]], B[ib]
        hit = np.zeros(len(ia), bool)
        for k in range(3):
            hit |= _edge_crosses(ta[:, k], ta[:, (k + 1) % 3], tb[:, 0], tb[:, 1], tb[:, 2])
            hit |= _edge_crosses(tb[:, k], tb[:, (k + 1) % 3], ta[:, 0], ta[:, 1], ta[:, 2])
        out[i[ia[hit]]] = True
    return out

# SPDX-License-Identifier: GPL-3.0-or-later
"""Trim curves: the fair closed curve a CAD face's boundary loop becomes.

A trim bounds the largest deviation from its polygon, not the RMS that
:func:`fairspline.approximate_curve` with ``closed=True`` bounds: two loops a cell apart must not cross.
The periodic machinery is the engine's (:func:`fairspline.core.smoothing.periodic_wrap`); the contour
tracing of a footprint stays with the CAD writers (it needs contourpy).
"""

from __future__ import annotations

import numpy as np

from .bspline import UniformBSpline, collocation, stiffness
from .errors import FairsplineError
from .smoothing import periodic_wrap

__all__ = ["fair_closed_curve"]


def fair_closed_curve(points, *, tolerance, degree=3, smoothing=0.01):
    r"""A fair closed uniform B-spline curve near the closed polygon ``points`` (m, dim).

    L periodic control points :math:`c` on unit knots minimise :math:`\|B W c - P\|^2 + \lambda\, c^T W^T
    K_2 W c` (the paper's bending energy, eq. 1 with :math:`\alpha = 0`, summed around the loop; W maps
    the L periodic control points to the L + p of the open spline), the points at chord-length
    parameters; :math:`\lambda` is ``smoothing`` times the points per segment (relative to the traces),
    and L the least of a doubling sequence whose largest deviation is at most ``tolerance``.

    Parameters
    ----------
    points : (m, dim) array_like
        The polygon, its first point optionally repeated at the end.
    tolerance : float
        The largest distance allowed from a point to the curve (at the point's parameter).
    degree : int
        The curve's degree.
    smoothing : float
        The bending weight per point and segment (see above).

    Returns
    -------
    UniformBSpline
        L segments, L + p coefficients of which the last p repeat the first p: closed, :math:`C^{p-1}`
        at the seam, exactly as a closed curve of the engine would be.

    Raises
    ------
    FairsplineError
        Fewer than 3 distinct points.

    Examples
    --------
    >>> import numpy as np
    >>> s = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> c = fair_closed_curve(np.c_[np.cos(s), np.sin(s)] * 10, tolerance=0.05)
    >>> bool(np.allclose(c.coefficients[: c.degree], c.coefficients[-c.degree :]))
    True
    """
    P = np.asarray(points, float)
    if np.allclose(P[0], P[-1]):
        P = P[:-1]
    m = len(P)
    if m < 3:
        raise FairsplineError(f"a closed curve needs at least 3 distinct points, got {m}")
    step = np.linalg.norm(np.diff(np.vstack([P, P[:1]]), axis=0), axis=1)
    keep = step > 1e-12 * max(float(np.abs(P).max()), 1e-300)
    P, step = P[keep], step[keep]
    m = len(P)
    s = np.concatenate([[0.0], np.cumsum(step)[:-1]]) / step.sum()
    p = int(degree)
    L = max(4, min(m, int(np.ceil(m / 16))))
    while True:
        W = periodic_wrap(L, p)
        B = collocation(s * L, L, p) @ W  # periodic: coefficient j is control point j mod L
        K = (W.T @ stiffness(L, p, 2) @ W).toarray()
        A = (B.T @ B).toarray()
        lam = smoothing * m / L * np.trace(A) / max(np.trace(K), 1e-300)
        c = np.linalg.solve(A + lam * K, B.T @ P)
        dev = float(np.linalg.norm(B @ c - P, axis=1).max())
        if dev <= tolerance or L >= m:
            break
        L = min(m, 2 * L)
    return UniformBSpline(c[np.arange(L + p) % L], p)

# SPDX-License-Identifier: GPL-3.0-or-later
r"""A parameter domain for any hole: the mean-value map of its rings onto a disc (Floater, 2003).

Numbers in, numbers out.  The faces around a hole form an annulus: its inner boundary is the rim, its
outer one the edge of the rings.  Closing the hole with a fan of triangles to one extra vertex (the
rim's centroid) makes it a topological disc, which :func:`disc_map` maps onto the plane:

* the outer boundary is fixed on a circle by arc length, the circle's length equal to the boundary's
  (so that the domain is in mesh units);
* every other vertex is the mean-value combination of its neighbours,

  .. math::

     \sum_j w_{ij} (u_j - u_i) = 0, \qquad
     w_{ij} = \frac{\tan(\delta_{ij}/2) + \tan(\gamma_{ij}/2)}{\lVert x_j - x_i \rVert},

  :math:`\delta_{ij}`, :math:`\gamma_{ij}` the angles at :math:`x_i` of the two triangles beside edge
  ij.  These weights are positive for every non-degenerate triangle, so by Tutte's theorem in
  Floater's form (each interior vertex a convex combination of its neighbours, the boundary convex)
  the map is a bijection of the disc onto the circle's interior: no triangle flips, whatever the shape
  of the surface around the hole (a wrap over more than a hemisphere, a tight tube, a coarse ring).
  The weights reproduce planar meshes (a planar disc is mapped by an affine-looking, fold-free map).

The image of the rim is then a simple polygon in the plane, and the ring vertices are data over it.

References
----------
M. S. Floater, Mean value coordinates, Computer Aided Geometric Design 20 (2003) 19-27.
W. T. Tutte, How to draw a graph, Proc. London Math. Soc. 13 (1963) 743-768.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import FairsplineError
from .meshtopo import boundary_loops, sorted_unique

__all__ = ["DiscMap", "NoDiscMap", "disc_map", "mean_value_weights"]


class NoDiscMap(FairsplineError):
    """The rings around a hole are not an annulus (another hole, a handle, a pinch in them)."""


@dataclass(frozen=True)
class DiscMap:
    """A hole's rings mapped onto a disc.

    vertices : (n,) mesh indices of the ring vertices (rim included).  uv : (n, 2) their images.
    rim_uv : (m, 2) the rim's images in loop order.  faces : (k, 3) the ring faces, indexing ``vertices``.
    outer : indices into ``vertices`` of the outer boundary, in order.  radius : the circle's radius.
    """

    vertices: np.ndarray
    uv: np.ndarray
    rim_uv: np.ndarray
    faces: np.ndarray
    outer: np.ndarray
    radius: float


def mean_value_weights(P, faces):
    """The (n, n) sparse matrix of Floater's mean-value weights ``w_ij`` of a triangle mesh.

    Parameters
    ----------
    P : (n, 3) vertex positions.  faces : (k, 3) int.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``W[i, j] = (tan(delta_ij / 2) + tan(gamma_ij / 2)) / |x_j - x_i|`` over the (one or two)
        triangles beside edge ij; not symmetric.
    """
    import scipy.sparse as sp

    n = len(P)
    rows, cols, vals = _mean_value_entries(P, faces)
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()


def _mean_value_entries(P, faces):
    """(rows, cols, values) of the weights of :func:`mean_value_weights`, an edge's once per triangle
    beside it (to be summed)."""
    f = np.asarray(faces, np.int64)
    rows, cols, vals = [], [], []
    for c in range(3):
        i, j, k = f[:, c], f[:, (c + 1) % 3], f[:, (c + 2) % 3]
        a, b = P[j] - P[i], P[k] - P[i]
        la, lb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        # tan(theta / 2) = |a x b| / (|a||b| + a.b), stable for every angle in (0, pi)
        t = np.linalg.norm(np.cross(a, b), axis=1) / np.maximum(la * lb + (a * b).sum(1), 1e-300)
        rows += [i, i]
        cols += [j, k]
        vals += [t / np.maximum(la, 1e-300), t / np.maximum(lb, 1e-300)]
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


# free vertices up to which the map is solved by a dense LU in numpy (2/3 n^3 flops: 10 ms at 600)
_DENSE_MAP = 800


def _solve_map(P, faces, outer, uv_outer):
    r"""The images of the vertices not on ``outer``: :math:`\sum_j w_{ij} (u_j - u_i) = 0` at each, the
    ``outer`` ones fixed at ``uv_outer``.  Dense numpy up to :data:`_DENSE_MAP` of them (no scipy to
    import), scipy's sparse LU beyond."""
    n = len(P)
    fixed = np.zeros(n, bool)
    fixed[outer] = True
    free = np.flatnonzero(~fixed)
    if free.size > _DENSE_MAP:
        import scipy.sparse as sp
        from scipy.sparse.linalg import spsolve

        W = mean_value_weights(P, faces)
        L = (W - sp.diags(np.asarray(W.sum(1)).ravel())).tocsr()
        A = L[free][:, free].tocsc()
        b = -(L[free][:, np.flatnonzero(fixed)] @ uv_outer)
        return np.asarray(spsolve(A, b)).reshape(-1, 2)
    rows, cols, vals = _mean_value_entries(P, faces)
    W = np.zeros((n, n))
    np.add.at(W, (rows, cols), vals)
    L = W - np.diag(W.sum(1))
    try:
        return np.linalg.solve(L[np.ix_(free, free)], -(L[np.ix_(free, np.flatnonzero(fixed))] @ uv_outer))
    except np.linalg.LinAlgError:
        return np.full((free.size, 2), np.nan)


def disc_map(V, loop, ring_faces, cap=None):
    """Map a hole's rings, the hole closed by a fan or a cap, onto a disc (see the module's notes).

    Parameters
    ----------
    V : (N, 3) mesh vertex positions.
    loop : (m,) int, the rim in the direction the faces around it run.
    ring_faces : (k, 3) int, the faces around the hole (mesh indices), an annulus with ``loop`` as its
        inner boundary.
    cap : (points, faces), optional
        A stand-in surface over the hole that closes the disc instead of the fan: ``points`` (c, 3), and
        ``faces`` indexing ``[loop, points]`` (rim vertex i is i), each rim edge used the other way round
        from the faces around it (as :func:`fairspline.core.hole_fairing.faired_patch` gives).  Only its
        shape enters the weights; a cap that looks like the missing surface gives the hole an image of
        its size and shape.

    Returns
    -------
    DiscMap

    Raises
    ------
    NoDiscMap
        Where the rings are not an annulus with the rim as one of its boundaries, or where a triangle's
        image is flipped or degenerate (only rounding can do that: a sliver of zero area).
    """
    loop = np.asarray(loop, np.int64)
    F = np.asarray(ring_faces, np.int64).reshape(-1, 3)
    used = sorted_unique(np.r_[F.ravel(), loop])
    lut = np.full(int(used.max()) + 1, -1, np.int64)
    lut[used] = np.arange(len(used))
    f = lut[F]
    rim = lut[loop]
    n = len(used)
    loops = boundary_loops(f, n)
    rim_set = set(rim.tolist())
    outer = [lp for lp in loops if not set(lp.tolist()) <= rim_set]
    inner = [lp for lp in loops if set(lp.tolist()) <= rim_set]
    if len(loops) != 2 or len(outer) != 1 or len(inner) != 1 or len(set(outer[0].tolist())) != len(outer[0]):
        raise NoDiscMap(
            f"the rings around the hole are not an annulus ({len(loops)} boundary loops: another hole, a "
            "handle or a pinch within the rings)"
        )
    outer = outer[0]
    if len(rim_set & set(outer.tolist())):
        raise NoDiscMap("the rings around the hole are only one face wide at the rim (the rim touches their edge)")
    if cap is None:  # the fan: rim edge a -> b (as the faces run) gets the face (b, a, centre)
        extra = V[loop].mean(0)[None]
        fan = np.stack([np.roll(rim, -1), rim, np.full(len(rim), n)], 1)
    else:
        extra = np.asarray(cap[0], float).reshape(-1, 3)
        cf = np.asarray(cap[1], np.int64)
        fan = np.where(cf < len(rim), rim[np.minimum(cf, len(rim) - 1)], n + cf - len(rim))
    allf = np.concatenate([f, fan])
    P = np.concatenate([V[used], extra])
    n_all = len(P)
    e = np.sort(np.concatenate([allf[:, [0, 1]], allf[:, [1, 2]], allf[:, [2, 0]]]), 1)
    edges = sorted_unique(e[:, 0] * n_all + e[:, 1])  # the distinct edges, one key each
    if n_all - len(edges) + len(allf) != 1:
        raise NoDiscMap("the rings around the hole, closed over it, are not a disc (a handle within the rings)")
    seg = np.linalg.norm(P[np.roll(outer, -1)] - P[outer], axis=1)
    total = float(seg.sum())
    if not total > 0:
        raise NoDiscMap("the rings' outer boundary has no length")
    radius = total / (2 * np.pi)
    theta = 2 * np.pi * np.r_[0.0, np.cumsum(seg)[:-1]] / total
    uv = np.zeros((n_all, 2))
    uv[outer] = radius * np.c_[np.cos(theta), np.sin(theta)]
    fixed = np.zeros(n_all, bool)
    fixed[outer] = True
    uv[~fixed] = _solve_map(P, allf, outer, uv[fixed])
    if not np.all(np.isfinite(uv)):
        raise NoDiscMap("the disc map's system is singular (degenerate faces around the hole)")
    t = uv[allf]
    area = (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0])
    if not (area > 1e-14 * radius * radius).all():
        raise NoDiscMap(f"the disc map flips or collapses {int((area <= 0).sum())} triangle(s) (slivers)")
    return DiscMap(used, uv[:n], uv[rim], f, outer, radius)

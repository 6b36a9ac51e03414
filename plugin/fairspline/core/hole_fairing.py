# SPDX-License-Identifier: GPL-3.0-or-later
"""A refined, faired triangulation of one hole in a triangle mesh (after Liepa, 2003).

Numbers in, numbers out.  The hole's rim (a simple loop of mesh vertices) is laid out in a plane — its
projection onto its least-squares plane where that is a simple polygon, else a circle by arc length,
which exists for any loop — and triangulated there with points of a lattice spaced like the rim's
edges (:func:`fairspline.core.triangulate.triangulate_polygon`).  The new vertices are then placed in
space by fairing with the rim and the mesh around it fixed: ``L^k x = 0`` at every new vertex, ``L``
the Laplacian of the mesh with the patch in it,

* ``k = 1``: a membrane through the rim alone;
* ``k = 2``: the thin plate (bi-Laplacian); its rows at the rim reach the first ring of mesh vertices
  outside it, so the patch continues the surface's tangent plane across the rim;
* ``k = 3``: minimum variation of curvature; two rings fixed, so the curvature continues too.

The first solve uses umbrella weights (``(L x)_i = mean_{j ~ i} x_j − x_i``), the next ones the
cotangent weights of the patch as it then lies, divided by the vertex areas (the discrete
Laplace-Beltrami operator), as in Liepa's scheme.  Each row of ``L`` sums to zero, so a rim and rings
in one plane give a patch in that plane, exact to rounding.

References
----------
P. Liepa, Filling holes in meshes, Eurographics Symposium on Geometry Processing, 2003.
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError
from .meshtopo import sorted_setdiff
from .triangulate import lattice_points, polygon_is_simple, triangulate_polygon

__all__ = ["FairedPatch", "rim_domain", "faired_patch", "is_planar"]


class FairedPatch(tuple):
    """(points, faces, domain): new vertices (k, 3); faces (t, 3) indexing ``[loop, new vertices]``
    (rim vertex i is index i, new vertex j is ``len(loop) + j``), each rim edge ``loop[i] ->
    loop[i + 1]`` used the other way round; ``domain`` = "plane" or "circle"."""

    __slots__ = ()

    def __new__(cls, points, faces, domain):
        return super().__new__(cls, (points, faces, domain))

    points = property(lambda self: self[0])
    faces = property(lambda self: self[1])
    domain = property(lambda self: self[2])


def _plane(points):
    c = points.mean(0)
    _, s, vt = np.linalg.svd(points - c, full_matrices=False)
    return c, vt, s


def is_planar(points, tol):
    """Whether the points lie within ``tol`` of their least-squares plane (at least 3 points).

    Parameters
    ----------
    points : (m, 3) array_like
    tol : float
        The largest distance from the plane that counts as on it.

    Returns
    -------
    bool
    """
    p = np.asarray(points, float)
    if len(p) < 3:
        return False
    c, vt, _ = _plane(p)
    return bool(np.abs((p - c) @ vt[2]).max() <= tol)


def rim_domain(rim, kind="auto"):
    """A simple planar polygon for a closed loop of 3-D points, one 2-D vertex per rim vertex.

    The projection onto the loop's least-squares plane where it is simple (lengths kept as they are);
    otherwise the loop laid on a circle of its own length by arc length, which is simple for any loop.

    Parameters
    ----------
    rim : (m, 3) array_like
        The loop's points in order, the first not repeated.
    kind : {"auto", "circle"}
        ``"circle"`` skips the projection.

    Returns
    -------
    (m, 2) array, str ("plane" or "circle")
    """
    rim = np.asarray(rim, float)
    if kind != "circle":
        c, vt, _ = _plane(rim)
        flat = (rim - c) @ vt[:2].T
        if kind == "plane" or polygon_is_simple(flat):
            return flat, "plane"
    seg = np.linalg.norm(np.roll(rim, -1, axis=0) - rim, axis=1)
    total = float(seg.sum())
    if not total > 0:
        raise FairsplineError("the hole's rim has no length (all its vertices coincide)")
    t = 2 * np.pi * np.r_[0.0, np.cumsum(seg)[:-1]] / total
    r = total / (2 * np.pi)
    return np.stack([r * np.cos(t), r * np.sin(t)], 1), "circle"


def _laplacian_entries(P, faces, n, cotangent):
    """(rows, cols, values) of the (n, n) Laplacian ``(L x)_i = sum_j w_ij (x_j - x_i) / sum_j w_ij`` of
    the triangles, each entry once (the diagonal last): w_ij = 1 per edge (umbrella), or the cotangent
    weights (cot a + cot b) / 2 of the two angles facing edge ij, summed over its two triangles and
    clamped to stay positive (obtuse pairs), so that every row still sums to zero."""
    f = np.asarray(faces, np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    if cotangent:
        k = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])  # the corner facing edge ij
        a, b = P[i] - P[k], P[j] - P[k]
        w = 0.5 * (a * b).sum(1) / np.maximum(np.linalg.norm(np.cross(a, b), axis=1), 1e-300)
    else:
        w = np.ones(len(i))
    key, inv = np.unique(np.r_[i, j] * n + np.r_[j, i], return_inverse=True)  # the edges, both ways
    W = np.bincount(inv.ravel(), np.r_[w, w], minlength=len(key))
    if cotangent:  # one weight per edge pair; clamp the non-positive sums (obtuse on both sides)
        W = np.maximum(W, 1e-3 * max(float(np.abs(W).mean()), 1e-300))
    else:
        W[:] = 1.0
    r, c = np.divmod(key, n)
    d = np.bincount(r, W, minlength=n)
    has = d > 0
    if cotangent:  # Laplace-Beltrami: divide by the vertex's area (a third of its triangles')
        area = np.linalg.norm(np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]]), axis=1) / 6.0
        scale = np.bincount(f.ravel(), np.repeat(area, 3), minlength=n)
    else:
        scale = d
    inv_s = np.where(has, 1.0 / np.where(has & (scale > 0), scale, 1.0), 0.0)
    diag = np.arange(n)
    return np.r_[r, diag], np.r_[c, diag], np.r_[inv_s[r] * W, -inv_s * d]


def _laplacian(P, faces, n, cotangent):
    """The Laplacian of :func:`_laplacian_entries` as a scipy sparse (n, n) matrix."""
    import scipy.sparse as sp  # here, not at import: only large holes are faired through it

    rows, cols, vals = _laplacian_entries(P, faces, n, cotangent)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def _laplacian_dense(P, faces, n, cotangent):
    """The Laplacian of :func:`_laplacian_entries` as a dense (n, n) numpy array (no scipy)."""
    rows, cols, vals = _laplacian_entries(P, faces, n, cotangent)
    L = np.zeros((n, n))
    L[rows, cols] = vals
    return L


# new vertices up to which a hole is faired by dense numpy (products of some n^2 k flops, n the vertices
# with the rings: 20-50 ms at 350), beyond which the sparse LU pays for importing scipy
_DENSE_FAIR = 400


def _fair(V, loop, tri, k, faces, order, iterations, sparse=None):
    """Positions of the ``k`` new vertices solving ``L^order x = 0`` there, every other vertex fixed.

    ``(L^order x)_i`` at a new vertex reaches ``order`` edges out, so the rim and the first
    ``order - 1`` rings of the mesh around it enter as fixed values (``faces`` must hold them).  The
    first solve uses umbrella weights; each of ``iterations`` more uses the cotangent weights of the
    previous solution (the discrete Laplace-Beltrami operator of the patch as it lies).  Up to
    :data:`_DENSE_FAIR` new vertices in numpy (``L^order`` applied to the unit vectors of the new
    vertices and to the fixed positions, then one dense solve), beyond that (or ``sparse=True``) by
    scipy's sparse LU.
    """
    sparse = k > _DENSE_FAIR if sparse is None else bool(sparse)
    m = len(loop)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    others = sorted_setdiff(f, loop)
    gid = np.r_[np.asarray(loop, np.int64), np.full(k, -1), others]  # local -> mesh vertex (-1: new)
    allf = np.concatenate([tri, _local_faces(gid, f)])
    n = len(gid)
    free = np.arange(m, m + k)
    fixed = np.r_[np.arange(m), np.arange(m + k, n)]
    P = np.zeros((n, 3))
    P[fixed] = V[gid[fixed]]
    P[free] = P[:m].mean(0)
    step = _step_sparse if sparse else _step_dense
    for it in range(1 + int(iterations)):
        sol = step(P, allf, n, it > 0, free, fixed, order)
        if sol is None or not np.all(np.isfinite(sol)):
            break
        P[free] = sol
    return P[free]


def _step_dense(P, allf, n, cotangent, free, fixed, order):
    L = _laplacian_dense(P, allf, n, cotangent)
    # (L^order)[free] applied to [the unit vectors of the new vertices | the fixed positions], each
    # product only at the rows the next one reads (the new vertices, then one ring more each time)
    rows = [free]
    for _ in range(order - 1):
        rows.insert(0, np.flatnonzero((L[rows[0]] != 0).any(0)))
    R = rows[0]
    Y = np.concatenate([L[np.ix_(R, free)], L[np.ix_(R, fixed)] @ P[fixed]], axis=1)
    for R_prev, R in zip(rows[:-1], rows[1:]):
        Y = L[np.ix_(R, R_prev)] @ Y
    k = len(free)
    try:
        return np.linalg.solve(Y[:, :k], -Y[:, k:])
    except np.linalg.LinAlgError:
        return None


def _step_sparse(P, allf, n, cotangent, free, fixed, order):
    from scipy.sparse.linalg import spsolve

    L = _laplacian(P, allf, n, cotangent)
    M = L[free]
    for _ in range(order - 1):
        M = M @ L
    M = M.tocsc()
    return np.asarray(spsolve(M[:, free].tocsc(), -(M[:, fixed] @ P[fixed]))).reshape(len(free), 3)


def _local_faces(gid, f):
    """The faces f (mesh indices) in the local numbering ``gid`` (local -> mesh vertex, -1 unused)."""
    lut = {int(g): i for i, g in enumerate(gid) if g >= 0}
    return np.vectorize(lut.__getitem__, otypes=[np.int64])(f) if len(f) else np.zeros((0, 3), np.int64)


def faired_patch(V, loop, faces, order=2, density=1.0, iterations=2, domain="auto"):
    """Triangulate and fair one hole (see the module's notes).

    Parameters
    ----------
    V : (n, 3) vertex positions of the mesh.
    loop : (m,) int, the hole's rim, a simple loop running the way the faces around it run.
    faces : (t, 3) int, the mesh's faces around the hole: at least those within ``order`` rings of
        the rim (more do no harm).
    order : 1 (membrane through the rim), 2 (thin plate, the first ring outside fixed too) or 3
        (minimum variation of curvature, two rings fixed).
    density : the lattice spacing in the domain is the mean length of the domain's rim edges divided
        by ``density``: at 1 the patch's faces are sized like the rim's edges.
    iterations : solves with cotangent weights after the first with umbrella weights.
    domain : "auto", "plane" or "circle", as :func:`rim_domain` lays out the rim.

    Returns
    -------
    FairedPatch
    """
    loop = np.asarray(loop, np.int64)
    m = len(loop)
    if m < 3:
        raise FairsplineError("a hole's rim needs at least 3 vertices")
    poly, kind = rim_domain(V[loop], domain)
    h = float(np.mean(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1))) / float(density)
    pts = lattice_points(poly, h) if m > 3 else np.zeros((0, 2))
    tri = np.asarray(triangulate_polygon(poly, pts), np.int64)
    # the patch must use each rim edge i -> i+1 the other way round from the faces around it
    he = set(zip(tri[:, 0].tolist(), tri[:, 1].tolist())) | set(zip(tri[:, 1].tolist(), tri[:, 2].tolist()))
    he |= set(zip(tri[:, 2].tolist(), tri[:, 0].tolist()))
    if (0, 1) in he:
        tri = tri[:, ::-1].copy()
    k = len(pts)
    if not k:
        return FairedPatch(np.zeros((0, 3)), tri, kind)
    sol = _fair(V, loop, tri, k, faces, int(order), iterations)
    if not np.all(np.isfinite(sol)):
        raise FairsplineError("the fairing system of a hole is singular")
    return FairedPatch(sol, tri, kind)

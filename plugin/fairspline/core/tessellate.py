"""Surface -> vertices, faces and normals, trimmed to a footprint of grid cells.

The surface is sampled on a lattice ``resolution`` times as dense as the parameter grid: sample
(a, b) sits at fractional grid indices (a / r, b / r), mapped to parameters by interpolating the
parameters of the grid rows and columns, and is kept when its nearest grid cell is in the footprint.
Each lattice quad with four kept corners becomes two triangles, split along the shorter diagonal.
"""
from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = ["lattice", "tessellate", "grid_faces", "boundary_loops"]

MAX_VERTICES = 50_000_000


def lattice(params, resolution):
    """Fractional grid indices and parameters of the samples along one direction."""
    n = len(params)
    count = max(2, int(round((n - 1) * float(resolution))) + 1)
    s = np.linspace(0.0, n - 1, count)
    return s, np.interp(s, np.arange(n), params)


def grid_faces(keep, points=None):
    """Triangles of a (nu, nv) lattice of vertices numbered row-major, over quads with 4 kept corners."""
    nu, nv = keep.shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    q = keep[:-1, :-1] & keep[1:, :-1] & keep[:-1, 1:] & keep[1:, 1:]
    a, b, c, d = idx[:-1, :-1][q], idx[1:, :-1][q], idx[1:, 1:][q], idx[:-1, 1:][q]
    if points is not None:  # split along the shorter diagonal
        p = points.reshape(-1, points.shape[-1])
        flip = np.linalg.norm(p[a] - p[c], axis=1) > np.linalg.norm(p[b] - p[d], axis=1)
    else:
        flip = np.zeros(a.shape, bool)
    t1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    t2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return np.concatenate([t1, t2])


def _no_pinches(keep, rounds=8):
    """Grow ``keep`` where two kept pieces touch only at a corner or through one pinched vertex.

    Such contacts make non-manifold (bow-tie) vertices once quads are triangulated; the surface is
    defined there anyway, so we add the quads' missing corners instead of dropping faces.
    """
    keep = keep.copy()
    for _ in range(rounds):
        q = keep[:-1, :-1] & keep[1:, :-1] & keep[:-1, 1:] & keep[1:, 1:]  # quads
        # a vertex shared by two quads that touch only diagonally
        a, b = q[:-1, :-1] & q[1:, 1:] & ~q[1:, :-1] & ~q[:-1, 1:], q[1:, :-1] & q[:-1, 1:] & ~q[:-1, :-1] & ~q[1:, 1:]
        bad = a | b
        # diagonal vertex pairs with both other corners missing
        d1 = keep[:-1, :-1] & keep[1:, 1:] & ~keep[1:, :-1] & ~keep[:-1, 1:]
        d2 = keep[1:, :-1] & keep[:-1, 1:] & ~keep[:-1, :-1] & ~keep[1:, 1:]
        if not (bad.any() or d1.any() or d2.any()):
            break
        i, j = np.nonzero(bad)  # fill the two missing quads around the pinched vertex (i+1, j+1)
        for di in range(3):
            for dj in range(3):
                keep[i + di, j + dj] = True
        for d in (d1, d2):
            i, j = np.nonzero(d)
            keep[i, j] = keep[i + 1, j] = keep[i, j + 1] = keep[i + 1, j + 1] = True
    return keep


def _drop_fragments(faces, n, min_faces):
    """Faces minus the pieces (connected through shared vertices) of fewer than ``min_faces`` faces."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    if not len(faces) or min_faces <= 1:
        return faces
    # vertex graph of the faces' edges; each face belongs to its first vertex's piece
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    piece = lab[faces[:, 0]]
    size = np.bincount(piece)
    return faces[size[piece] >= min_faces]


def tessellate(surface, params, footprint, resolution=1.0, min_faces=32):
    """Sample ``surface`` over ``footprint`` (nu, nv) bool of grid cells whose parameters are ``params``.

    Pieces of fewer than ``min_faces`` triangles (corner-touching fragments at the footprint's edge)
    are dropped.  Returns a dict: vertices (n, 3), faces (k, 3), normals (n, 3), u, v (n,) parameters, and
    ``lattice`` = (su, sv) fractional grid indices of the full lattice with ``keep`` its mask.
    """
    r = float(resolution)
    if not np.isfinite(r) or r <= 0:
        raise FairsplineError(f"resolution={resolution!r} must be a number > 0 (1 = one vertex per grid cell)")
    pu, pv = params
    count = [max(2, int(round((len(q) - 1) * r)) + 1) for q in (pu, pv)]  # as lattice() counts, before allocating
    if count[0] * count[1] > MAX_VERTICES:
        raise FairsplineError(f"resolution={resolution!r} asks for {count[0] * count[1]:,} vertices (limit "
                              f"{MAX_VERTICES:,}); give a smaller resolution")
    su, u = lattice(pu, r)
    sv, v = lattice(pv, r)
    fp = np.asarray(footprint, bool)
    iu = np.clip(np.rint(su).astype(int), 0, fp.shape[0] - 1)
    iv = np.clip(np.rint(sv).astype(int), 0, fp.shape[1] - 1)
    keep = _no_pinches(fp[np.ix_(iu, iv)])
    P = surface(u, v)
    N = surface.normal(u, v)
    faces = _drop_fragments(grid_faces(keep, P), keep.size, min_faces)
    # renumber to the vertices the faces use (a kept sample with no face around it is dropped)
    used = np.zeros(keep.size, bool)
    used[faces.ravel()] = True
    keep = used.reshape(keep.shape)
    new = np.full(keep.size, -1, np.int64)
    flat = np.flatnonzero(used)
    new[flat] = np.arange(flat.size)
    U, V = np.meshgrid(u, v, indexing="ij")
    return {"vertices": P.reshape(-1, P.shape[-1])[flat], "faces": new[faces], "normals": N.reshape(-1, 3)[flat],
            "u": U.ravel()[flat], "v": V.ravel()[flat], "lattice": (su, sv), "keep": keep,
            "lattice_params": (u, v)}


def boundary_loops(faces):
    """Number of boundary loops of a triangle mesh (connected pieces of edges used by one face)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    if not len(f):
        return 0
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    border = uniq[count == 1]
    if not len(border):
        return 0
    nodes, inv = np.unique(border, return_inverse=True)
    inv = inv.reshape(-1, 2)
    g = coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(nodes.size, nodes.size))
    return int(connected_components(g, directed=False)[0])

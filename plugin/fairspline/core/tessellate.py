"""Surface -> vertices, faces and normals, trimmed to a footprint of grid cells.

The surface is sampled on a lattice ``resolution`` times as dense as the parameter grid: sample
(a, b) sits at fractional grid indices (a / r, b / r), mapped to parameters by interpolating the
parameters of the grid rows and columns, and is kept when its nearest grid cell is in the footprint.
Each lattice quad with four kept corners becomes two triangles, split along the shorter diagonal.
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = ["lattice", "tessellate", "grid_faces", "lattice_fill"]

MAX_VERTICES = 50_000_000


def lattice(params, resolution):
    """Fractional grid indices and parameters of the samples along one direction."""
    n = len(params)
    count = max(2, int(round((n - 1) * float(resolution))) + 1)
    s = np.linspace(0.0, n - 1, count)
    return s, np.interp(s, np.arange(n), params)


def grid_faces(keep, points=None, cut=None):
    """Triangles of a (nu, nv) lattice of vertices numbered row-major, over quads with 4 kept corners
    (and, with ``cut`` (nu - 1, nv - 1) bool, not cut)."""
    nu, nv = keep.shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    q = keep[:-1, :-1] & keep[1:, :-1] & keep[:-1, 1:] & keep[1:, 1:]
    if cut is not None:
        q = _unpinch(q & ~np.asarray(cut, bool))
    a, b, c, d = idx[:-1, :-1][q], idx[1:, :-1][q], idx[1:, 1:][q], idx[:-1, 1:][q]
    if points is not None:  # split along the shorter diagonal
        p = points.reshape(-1, points.shape[-1])
        flip = np.linalg.norm(p[a] - p[c], axis=1) > np.linalg.norm(p[b] - p[d], axis=1)
    else:
        flip = np.zeros(a.shape, bool)
    t1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    t2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return np.concatenate([t1, t2])


def _unpinch(q, rounds=8):
    """Quads ``q`` minus one of every two that touch only at a corner (a bow-tie vertex, not a manifold);
    a cut cannot be healed by adding quads, as :func:`_no_pinches` does, without bridging it again."""
    q = q.copy()
    for _ in range(rounds):
        a = q[:-1, :-1] & q[1:, 1:] & ~q[1:, :-1] & ~q[:-1, 1:]
        b = q[1:, :-1] & q[:-1, 1:] & ~q[:-1, :-1] & ~q[1:, 1:]
        if not (a.any() or b.any()):
            break
        q[1:, 1:][a] = False
        q[1:, :-1][b] = False
    return q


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


def tessellate(surface, params, footprint, resolution=1.0, min_faces=32, progress=None, cut=None):
    """Sample ``surface`` over ``footprint`` (nu, nv) bool of grid cells whose parameters are ``params``.

    ``cut`` (nu - 1, nv - 1) bool: grid quads (between cells i..i+1, j..j+1) not to output (occlusion
    steps, :func:`fairspline.scan.step_cuts`); a lattice quad is cut when its centre lies in one, so
    the trim falls within a cell of the step.  Pieces of fewer than ``min_faces`` triangles
    (corner-touching fragments at the footprint's edge) are dropped.  Returns a dict: vertices (n, 3),
    faces (k, 3), normals (n, 3), u, v (n,) parameters, and ``lattice`` = (su, sv) fractional grid
    indices of the full lattice with ``keep`` its mask.  ``progress(fraction)``, if given, is called as
    the lattice is evaluated, block by block of rows (a fine lattice takes seconds).
    """
    r = float(resolution)
    if not np.isfinite(r) or r <= 0:
        raise FairsplineError(f"resolution={resolution!r} must be a number > 0 (1 = one vertex per grid cell)")
    pu, pv = params
    count = [max(2, int(round((len(q) - 1) * r)) + 1) for q in (pu, pv)]  # as lattice() counts, before allocating
    if count[0] * count[1] > MAX_VERTICES:
        raise FairsplineError(
            f"resolution={resolution!r} asks for {count[0] * count[1]:,} vertices (limit "
            f"{MAX_VERTICES:,}); give a smaller resolution"
        )
    su, u = lattice(pu, r)
    sv, v = lattice(pv, r)
    fp = np.asarray(footprint, bool)
    iu = np.clip(np.rint(su).astype(int), 0, fp.shape[0] - 1)
    iv = np.clip(np.rint(sv).astype(int), 0, fp.shape[1] - 1)
    keep = _no_pinches(fp[np.ix_(iu, iv)])
    cq = None
    if cut is not None:
        c = np.asarray(cut, bool)
        if c.shape != (fp.shape[0] - 1, fp.shape[1] - 1):
            want = (fp.shape[0] - 1, fp.shape[1] - 1)
            raise FairsplineError(f"cut has shape {c.shape}; give one flag per grid quad, {want}")
        qu = np.clip(np.floor((su[1:] + su[:-1]) / 2).astype(int), 0, c.shape[0] - 1)
        qv = np.clip(np.floor((sv[1:] + sv[:-1]) / 2).astype(int), 0, c.shape[1] - 1)
        cq = c[np.ix_(qu, qv)]
    P, N = _sampled(surface, u, v, progress)
    faces = _drop_fragments(grid_faces(keep, P, cq), keep.size, min_faces)
    # renumber to the vertices the faces use (a kept sample with no face around it is dropped)
    used = np.zeros(keep.size, bool)
    used[faces.ravel()] = True
    keep = used.reshape(keep.shape)
    new = np.full(keep.size, -1, np.int64)
    flat = np.flatnonzero(used)
    new[flat] = np.arange(flat.size)
    U, V = np.meshgrid(u, v, indexing="ij")
    return {
        "vertices": P.reshape(-1, P.shape[-1])[flat],
        "faces": new[faces],
        "normals": N.reshape(-1, 3)[flat],
        "u": U.ravel()[flat],
        "v": V.ravel()[flat],
        "lattice": (su, sv),
        "keep": keep,
        "lattice_params": (u, v),
    }


def _sampled(surface, u, v, progress, block=2**16):
    """``surface(u, v)`` and ``surface.normal(u, v)`` on the grid, in blocks of rows of about ``block``
    samples, calling ``progress(fraction)`` after each block; row blocks of a tensor-product evaluation
    give the same numbers as the whole grid."""
    if progress is None:
        return surface(u, v), surface.normal(u, v)
    rows = max(1, block // max(1, len(v)))
    P, N = [], []
    for i in range(0, len(u), rows):
        P.append(surface(u[i : i + rows], v))
        N.append(surface.normal(u[i : i + rows], v))
        progress(min(1.0, (i + rows) / len(u)))
    return np.concatenate(P), np.concatenate(N)


def lattice_fill(vertex_of_cell, cells, faces, fill, points=None, attach=None):
    """Triangles that complete an existing lattice triangulation over the quads of ``fill``.

    A range map's faces are lattice quads split into two triangles.  Every quad whose four corners are
    ``fill`` cells gets the triangles it lacks: both (split along the shorter diagonal, as
    :func:`grid_faces` does) where no face covers it, or the complementary half where one face covers
    half of it.  A quad touched by a face that is no half-quad is left alone.  The new triangles run
    like :func:`grid_faces`' (counter-clockwise in (u, v)).

    Parameters
    ----------
    vertex_of_cell : (nu, nv) int, the vertex at each cell (-1: none).
    cells : (n, 2) int, the (row, col) cell of each vertex (-1: none).
    faces : (k, 3) int, the existing triangles (vertex indices).
    fill : (nu, nv) bool, the cells the new triangles may use (each has a vertex).
    points : (n', 3) vertex positions, to pick the shorter diagonal (None: always a-c).
    attach : (nu, nv) bool, cells no face reaches yet (a range map's spurs, one cell wide): a quad with
        three ``fill`` corners, one of them such a cell, and no face on it gets the triangle of those
        three, so that the cell's vertex lies on a face too.

    Returns
    -------
    (m, 3) int array of new triangles.
    """
    nu, nv = fill.shape
    fc = np.asarray(cells)[np.asarray(faces, np.int64)]  # (k, 3, 2) cells of each face's corners
    valid = (fc >= 0).all(axis=(1, 2))
    fc = fc[valid]
    lo = fc.min(1)
    span = fc.max(1) - lo
    # covered[i, j, c]: the half of quad (i, j) without corner c (0: a=(i,j), 1: b=(i+1,j), 2: c=(i+1,j+1),
    # 3: d=(i,j+1)) is a face; blocked: a face other than a half-quad touches the quad
    covered = np.zeros((nu, nv, 4), bool)
    blocked = np.zeros((nu, nv), bool)
    half = (span == 1).all(axis=1)
    rel = fc[half] - lo[half, None]  # corners as 0/1 offsets
    code = rel[..., 0] + 2 * rel[..., 1]  # a=0, b=1, d=2, c=3
    bits = (1 << code).sum(1)
    distinct = np.array([bin(b).count("1") for b in bits]) == 3
    missing = np.full(len(bits), -1)
    for corner, bit in ((0, 1), (1, 2), (3, 4), (2, 8)):  # offset code -> corner label a, b, d, c
        missing[(bits == 15 - bit) & distinct] = corner
    q = lo[half][distinct]
    qi, qj = q[:, 0], q[:, 1]
    ok = (qi >= 0) & (qi < nu - 1) & (qj >= 0) & (qj < nv - 1)
    covered[qi[ok], qj[ok], missing[distinct][ok]] = True
    other = np.ones(len(fc), bool)
    other[np.flatnonzero(half)[distinct]] = False
    for (i0, j0), (si, sj) in zip(lo[other], span[other]):  # every quad the face may overlap
        blocked[max(i0 - 1, 0) : min(i0 + si + 1, nu - 1), max(j0 - 1, 0) : min(j0 + sj + 1, nv - 1)] = True
    f = fill
    quad = f[:-1, :-1] & f[1:, :-1] & f[1:, 1:] & f[:-1, 1:] & ~blocked[:-1, :-1]
    cov = covered[:-1, :-1]
    n_cov = cov.sum(-1)
    V = vertex_of_cell
    a, b, c, d = V[:-1, :-1], V[1:, :-1], V[1:, 1:], V[:-1, 1:]
    out = []
    empty = quad & (n_cov == 0)
    if empty.any():
        A, B, C, D = a[empty], b[empty], c[empty], d[empty]
        if points is not None:
            P = np.asarray(points, float)
            flip = np.linalg.norm(P[A] - P[C], axis=1) > np.linalg.norm(P[B] - P[D], axis=1)
        else:
            flip = np.zeros(A.shape, bool)
        out.append(np.where(flip[:, None], np.stack([A, B, D], 1), np.stack([A, B, C], 1)))
        out.append(np.where(flip[:, None], np.stack([B, C, D], 1), np.stack([A, C, D], 1)))
    one = quad & (n_cov == 1)
    if one.any():
        m = np.argmax(cov[one], axis=-1)  # the corner the covering face lacks
        A, B, C, D = a[one], b[one], c[one], d[one]
        # the complementary half: the missing corner with the covering face's diagonal
        comp = np.select(
            [(m == k)[:, None] for k in range(4)],
            [np.stack([A, B, D], 1), np.stack([A, B, C], 1), np.stack([B, C, D], 1), np.stack([A, C, D], 1)],
        )
        out.append(comp)
    if attach is not None:
        corners = np.stack([f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]], -1)  # a, b, c, d
        at = np.stack([attach[:-1, :-1], attach[1:, :-1], attach[1:, 1:], attach[:-1, 1:]], -1)
        three = (corners.sum(-1) == 3) & (at & corners).any(-1) & (n_cov == 0) & ~blocked[:-1, :-1]
        if three.any():
            m = np.argmin(corners[three], axis=-1)  # the missing corner
            A, B, C, D = a[three], b[three], c[three], d[three]
            out.append(
                np.select(
                    [(m == k)[:, None] for k in range(4)],
                    [np.stack([B, C, D], 1), np.stack([A, C, D], 1), np.stack([A, B, D], 1), np.stack([A, B, C], 1)],
                )
            )
    return np.concatenate(out).astype(np.int64) if out else np.zeros((0, 3), np.int64)

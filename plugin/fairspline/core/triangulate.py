# SPDX-License-Identifier: GPL-3.0-or-later
"""Planar triangulation of a hole: a simple polygon (its rim, projected) plus points inside it.

:func:`triangulate_polygon` is a constrained Delaunay triangulation built the classic way, so that it
is valid for every simple polygon: ear clipping gives *a* triangulation of the polygon, Lawson's edge
flips make it Delaunay where the rim allows, and each interior point is then inserted into the
triangle holding it and the triangulation re-flipped around it.  No polygon edge is ever flipped or
split, so the result meets the rim edge for edge: stitched to the mesh, every rim edge gets exactly
its second face.  :func:`lattice_points` places the interior points on a triangular lattice at a
given spacing, clear of the rim.  numpy only; the loops are over the hole's own points.
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = [
    "signed_area",
    "polygon_is_simple",
    "points_in_polygon",
    "distance_to_polygon",
    "lattice_points",
    "triangulate_polygon",
]

_CHUNK = 1 << 18  # pair evaluations per numpy chunk


def signed_area(poly):
    """Shoelace area of a closed polygon.

    Parameters
    ----------
    poly : (n, 2) array_like

    Returns
    -------
    float
        Positive when the vertices run counter-clockwise.
    """
    p = np.asarray(poly, float)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def _normalised(p):
    """Coordinates relative to the centroid, in units of the polygon's size: the predicates' tolerances
    are then relative, and far-off origins cost no precision."""
    p = np.asarray(p, float)
    c = p.mean(0)
    size = float(np.ptp(p, axis=0).max()) if len(p) else 0.0
    return (p - c) / (size if size > 0 else 1.0), c, size


def _orient(a, b, c):
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def polygon_is_simple(poly, rel_tol=1e-9):
    """Whether a closed polygon has no repeated vertex, no fold back along a line, and no two
    non-adjacent edges that meet.

    Parameters
    ----------
    poly : (n, 2) array_like
    rel_tol : float
        Touching within this share of the polygon's size counts as meeting.

    Returns
    -------
    bool
    """
    p, _, size = _normalised(poly)
    n = len(p)
    if n < 3 or size <= 0:
        return False
    size = 1.0
    a, b = p, np.roll(p, -1, axis=0)
    eps = rel_tol * size * size
    if np.any(np.linalg.norm(b - a, axis=1) <= rel_tol * size):
        return False
    # adjacent edges meet only at their shared vertex: no fold back along a line
    d0, d1 = a - np.roll(a, 1, axis=0), b - a
    turn = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
    if np.any((np.abs(turn) <= eps) & ((d0 * d1).sum(1) < 0)):
        return False
    step = max(1, _CHUNK // n)
    j = np.arange(n)
    for i0 in range(0, n, step):
        i = np.arange(i0, min(n, i0 + step))[:, None]
        o1 = _orient(a[i], b[i], a[None, j])
        o2 = _orient(a[i], b[i], b[None, j])
        o3 = _orient(a[None, j], b[None, j], a[i])
        o4 = _orient(a[None, j], b[None, j], b[i])
        meet = (o1 * o2 <= eps * np.abs(o1 + o2) + eps * eps) & (o3 * o4 <= eps * np.abs(o3 + o4) + eps * eps)
        # degenerate (collinear) pairs pass the sign test: they meet only if their boxes overlap
        lo_i, hi_i = np.minimum(a[i], b[i]), np.maximum(a[i], b[i])
        lo_j, hi_j = np.minimum(a[j], b[j])[None], np.maximum(a[j], b[j])[None]
        meet &= np.all((lo_i <= hi_j + rel_tol * size) & (lo_j <= hi_i + rel_tol * size), axis=-1)
        adjacent = (j[None] == i) | (j[None] == (i + 1) % n) | ((j[None] + 1) % n == i)
        if np.any(meet & ~adjacent):
            return False
    return True


def points_in_polygon(points, poly):
    """Which points lie inside a closed polygon (even-odd rule).

    Parameters
    ----------
    points : (m, 2) array_like
    poly : (n, 2) array_like

    Returns
    -------
    (m,) bool ndarray
    """
    pts = np.asarray(points, float).reshape(-1, 2)
    p = np.asarray(poly, float)
    a, b = p, np.roll(p, -1, axis=0)
    inside = np.zeros(len(pts), bool)
    step = max(1, _CHUNK // max(len(p), 1))
    for k in range(0, len(pts), step):
        x, y = pts[k : k + step, :1], pts[k : k + step, 1:]
        crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
        inside[k : k + step] = (np.count_nonzero(crosses & (x < xc), axis=1) % 2) == 1
    return inside


def distance_to_polygon(points, poly):
    """Distance from each point to the nearest edge of a closed polygon.

    Parameters
    ----------
    points : (m, 2) array_like
    poly : (n, 2) array_like

    Returns
    -------
    (m,) ndarray
    """
    pts = np.asarray(points, float).reshape(-1, 2)
    p = np.asarray(poly, float)
    a, d = p, np.roll(p, -1, axis=0) - p
    dd = np.maximum((d * d).sum(1), 1e-300)
    out = np.empty(len(pts))
    step = max(1, _CHUNK // max(len(p), 1))
    for k in range(0, len(pts), step):
        q = pts[k : k + step, None, :] - a[None]
        t = np.clip((q * d[None]).sum(-1) / dd[None], 0.0, 1.0)
        out[k : k + step] = np.sqrt(((q - t[..., None] * d[None]) ** 2).sum(-1).min(axis=1))
    return out


def lattice_points(poly, spacing, clearance=0.6):
    """Points of a triangular lattice of ``spacing`` inside the polygon, at least ``clearance`` x
    ``spacing`` from its edges (so that no sliver triangle meets the rim).

    Parameters
    ----------
    poly : (n, 2) closed polygon.  spacing : lattice step (> 0).  clearance : share of the step.

    Returns
    -------
    (m, 2) array
    """
    p = np.asarray(poly, float)
    h = float(spacing)
    if not np.isfinite(h) or h <= 0:
        raise FairsplineError(f"lattice spacing {spacing!r} must be a positive number")
    lo, hi = p.min(0), p.max(0)
    dy = h * np.sqrt(3.0) / 2.0
    c = p.mean(0)  # a lattice point on the centroid: round holes get a symmetric lattice
    R = int(np.ceil(max(hi[1] - c[1], c[1] - lo[1]) / dy)) + 1
    C = int(np.ceil(max(hi[0] - c[0], c[0] - lo[0]) / h)) + 1
    if (2 * R + 1) * (2 * C + 1) > 50_000_000:
        raise FairsplineError(
            f"a hole of {np.round(hi - lo, 6).tolist()} at a spacing of {h:.3g} needs "
            f"{(2 * R + 1) * (2 * C + 1):,} lattice points; give a coarser resolution"
        )
    r, k = np.meshgrid(np.arange(-R, R + 1), np.arange(-C, C + 1), indexing="ij")
    x = c[0] + k * h + (r % 2) * (h / 2.0)
    y = c[1] + r * dy
    pts = np.stack([x.ravel(), y.ravel()], 1)
    pts = pts[points_in_polygon(pts, p)]
    if len(pts):
        pts = pts[distance_to_polygon(pts, p) >= clearance * h]
    return pts


def _incircle(pa, pb, pc, pd):
    """> 0 when pd lies inside the circle through the counter-clockwise triangle (pa, pb, pc)."""
    ax, ay = pa[0] - pd[0], pa[1] - pd[1]
    bx, by = pb[0] - pd[0], pb[1] - pd[1]
    cx, cy = pc[0] - pd[0], pc[1] - pd[1]
    sa, sb, sc = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    return ax * (by * sc - sb * cy) - ay * (bx * sc - sb * cx) + sa * (bx * cy - by * cx)


def _orient2(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


class _Mesh2D:
    """Counter-clockwise triangles with a directed-edge -> triangle map; flips rewrite in place.

    Points are Python float pairs (the predicates run on scalars, where numpy's call overhead would
    dominate); ``eps`` is the in-circle threshold below which cocircular points are left alone, so
    that rounding cannot make two flips undo each other for ever.
    """

    def __init__(self, P, capacity):
        self.P = [(float(x), float(y)) for x, y in P]
        self.X, self.Y = [p[0] for p in self.P], [p[1] for p in self.P]
        size = float(np.ptp(P, axis=0).max()) if len(P) else 1.0
        self.eps = 1e-12 * size**4
        self.T = [None] * capacity
        self.n = 0
        self.edge = {}
        self.last = 0

    def _set(self, t, a, b, c):
        self.T[t] = (a, b, c)
        self.edge[(a, b)] = t
        self.edge[(b, c)] = t
        self.edge[(c, a)] = t

    def add(self, a, b, c):
        t = self.n
        self.n += 1
        self._set(t, a, b, c)
        return t

    def _drop(self, t):
        a, b, c = self.T[t]
        for e in ((a, b), (b, c), (c, a)):
            if self.edge.get(e) == t:
                del self.edge[e]

    def third(self, t, a, b):
        """The vertex of triangle t opposite its edge a -> b."""
        x, y, z = self.T[t]
        return z if (x, y) == (a, b) else (x if (y, z) == (a, b) else y)

    def legalize(self, edges):
        # flip edge a -> b when the vertex across it lies in the circle of its triangle, then re-check
        # the quad's outer edges; inlined (no method calls, the predicates written out as in _incircle
        # and _orient2, on coordinate lists), as a fill's lattice of some 1000 points makes some 30,000
        # of these checks
        stack = list(edges)
        guard = 0
        limit = 1000 * (self.n + 10) ** 2
        edge, T, eps = self.edge, self.T, self.eps
        X, Y = self.X, self.Y
        get = edge.get
        pop, extend = stack.pop, stack.extend
        while stack:
            a, b = pop()
            guard += 1
            if guard > limit:
                raise RuntimeError("edge flipping did not terminate")
            t1 = get((a, b))
            if t1 is None:  # a rim edge: never flipped
                continue
            t2 = get((b, a))
            if t2 is None:
                continue
            x, y, z = T[t1]
            c = z if (x == a and y == b) else (x if (y == a and z == b) else y)
            x2, y2, z2 = T[t2]
            d = z2 if (x2 == b and y2 == a) else (x2 if (y2 == b and z2 == a) else y2)
            # _incircle(P[a], P[b], P[c], P[d])
            xd, yd = X[d], Y[d]
            ax, ay = X[a] - xd, Y[a] - yd
            bx, by = X[b] - xd, Y[b] - yd
            cx, cy = X[c] - xd, Y[c] - yd
            sa, sb, sc = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
            if ax * (by * sc - sb * cy) - ay * (bx * sc - sb * cx) + sa * (bx * cy - by * cx) <= eps:
                continue
            # not a convex quad: _orient2(P[c], P[a], P[d]) <= 0 or _orient2(P[d], P[b], P[c]) <= 0
            xc, yc = X[c], Y[c]
            if (X[a] - xc) * (yd - yc) - (Y[a] - yc) * (xd - xc) <= 0:
                continue
            if (X[b] - xd) * (yc - yd) - (Y[b] - yd) * (xc - xd) <= 0:
                continue
            for e in ((x, y), (y, z), (z, x)):  # _drop(t1)
                if get(e) == t1:
                    del edge[e]
            for e in ((x2, y2), (y2, z2), (z2, x2)):  # _drop(t2)
                if get(e) == t2:
                    del edge[e]
            T[t1] = (c, a, d)
            edge[(c, a)] = t1
            edge[(a, d)] = t1
            edge[(d, c)] = t1
            T[t2] = (d, b, c)
            edge[(d, b)] = t2
            edge[(b, c)] = t2
            edge[(c, d)] = t2
            extend(((a, d), (d, b), (b, c), (c, a)))

    def _locate(self, q):
        """(triangle, barycentric coordinates) of the triangle holding q: a walk from the last
        triangle, or a scan of all of them when the walk meets the rim (a concave hole)."""
        P, X, Y, T, get = self.P, self.X, self.Y, self.T, self.edge.get
        qx, qy = q
        t = self.last
        for _ in range(self.n + 1):
            a, b, c = T[t]
            for u, v in ((a, b), (b, c), (c, a)):
                xu, yu = X[u], Y[u]
                if (X[v] - xu) * (qy - yu) - (Y[v] - yu) * (qx - xu) < 0:  # _orient2(P[u], P[v], q) < 0
                    nt = get((v, u))
                    break
            else:
                break
            if nt is None:
                t = None
                break
            t = nt
        else:
            t = None
        if t is None:
            T = np.array(self.T[: self.n])
            Q = np.array(P)
            a, b, c = Q[T[:, 0]], Q[T[:, 1]], Q[T[:, 2]]
            qa = np.asarray(q)
            w = np.stack([_orient(b, c, qa), _orient(c, a, qa), _orient(a, b, qa)], 1)
            t = int(np.argmax(w.min(1) / np.maximum(_orient(a, b, c), 1e-300)))
        a, b, c = self.T[t]
        area = _orient2(P[a], P[b], P[c])
        lam = (_orient2(P[b], P[c], q) / area, _orient2(P[c], P[a], q) / area, _orient2(P[a], P[b], q) / area)
        return t, lam

    def insert(self, p):
        """Insert point index p, which lies inside the triangulated region."""
        t, lam = self._locate(self.P[p])
        if min(lam) < -1e-9:
            raise RuntimeError(f"point {p} lies outside the triangulation")
        x, y, z = self.T[t]
        k = int(np.argmin(lam))
        if lam[k] > 1e-9:  # strictly inside: three triangles
            self._drop(t)
            self._set(t, p, x, y)
            self.add(p, y, z)
            self.last = self.add(p, z, x)
            self.legalize([(x, y), (y, z), (z, x)])
            return
        # on the edge opposite vertex k: split the two triangles that share it
        e = [(y, z), (z, x), (x, y)][k]
        opp = [x, y, z][k]
        s = self.edge.get((e[1], e[0]))
        if s is None:
            raise RuntimeError(f"point {p} lies on a rim edge")
        d = self.third(s, e[1], e[0])
        self._drop(t)
        self._drop(s)
        self._set(t, e[0], p, opp)
        self.add(p, e[1], opp)
        self._set(s, e[1], p, d)
        self.last = self.add(p, e[0], d)
        self.legalize([(e[1], opp), (opp, e[0]), (e[0], d), (d, e[1])])


def _ear_clip(P, n):
    """Triangles of the counter-clockwise simple polygon P[:n] (ear clipping)."""
    prev = list(range(-1, n - 1))
    prev[0] = n - 1
    nxt = list(range(1, n + 1))
    nxt[-1] = 0
    alive = np.ones(n, bool)
    size = float(np.ptp(P[:n], axis=0).max())
    eps = 1e-14 * size * size

    def convex(i):
        return _orient(P[prev[i]], P[i], P[nxt[i]]) > eps

    def is_ear(i):
        if not convex(i):
            return False
        a, b, c = P[prev[i]], P[i], P[nxt[i]]
        others = np.flatnonzero(alive)
        others = others[(others != i) & (others != prev[i]) & (others != nxt[i])]
        if not len(others):
            return True
        q = P[others]
        # a vertex on the ear's boundary blocks it too (it would make a zero-area sliver elsewhere)
        inside = (_orient(a, b, q) >= -eps) & (_orient(b, c, q) >= -eps) & (_orient(c, a, q) >= -eps)
        return not inside.any()

    tris = []
    ear = [is_ear(i) for i in range(n)]
    left = n
    i = 0
    stall = 0
    while left > 3:
        if ear[i] and alive[i]:
            a, c = prev[i], nxt[i]
            tris.append((a, i, c))
            alive[i] = False
            nxt[a], prev[c] = c, a
            left -= 1
            ear[a], ear[c] = is_ear(a), is_ear(c)
            i = c
            stall = 0
            continue
        i = nxt[i]
        stall += 1
        if stall > left:  # only degenerate (collinear) ears left: clip the flattest convex-or-straight one
            cand = [j for j in np.flatnonzero(alive) if _orient(P[prev[j]], P[j], P[nxt[j]]) >= -eps]
            if not cand:
                raise FairsplineError("the hole's rim, projected on its plane, could not be triangulated")
            ear[cand[0]] = True
            i = cand[0]
            stall = 0
    rest = [j for j in range(n) if alive[j]]
    a = rest[0]
    tris.append((prev[a], a, nxt[a]) if _orient(P[prev[a]], P[a], P[nxt[a]]) >= 0 else (a, prev[a], nxt[a]))
    return tris


def triangulate_polygon(poly, points=None):
    """Constrained Delaunay triangulation of a simple polygon and points strictly inside it.

    Parameters
    ----------
    poly : (n, 2) simple polygon, either orientation.
    points : (m, 2) points inside it (each at some distance from the rim), or None.

    Returns
    -------
    (k, 3) int array of counter-clockwise triangles indexing ``vstack([poly, points])``; every polygon
    edge is an edge of exactly one triangle and ``k = n - 2 + 2 m``.
    """
    poly = np.asarray(poly, float)
    pts = np.zeros((0, 2)) if points is None else np.asarray(points, float).reshape(-1, 2)
    n, m = len(poly), len(pts)
    _, centre, size = _normalised(poly)
    poly, pts = (poly - centre) / (size or 1.0), (pts - centre) / (size or 1.0)
    if n < 3:
        raise FairsplineError("a polygon needs at least 3 vertices")
    flip = signed_area(poly) < 0
    order = np.arange(n)[::-1] if flip else np.arange(n)
    P = np.vstack([poly[order], pts])
    mesh = _Mesh2D(P, n - 2 + 2 * m)
    for t in _ear_clip(P, n):
        mesh.add(*t)
    mesh.legalize([e for e in list(mesh.edge)])
    for p in range(n, n + m):
        mesh.insert(p)
    T = np.array(mesh.T[: mesh.n], np.int64).reshape(-1, 3)
    if flip:  # back to the caller's numbering of the polygon
        T = np.where(T < n, order[np.minimum(T, n - 1)], T)
    return T

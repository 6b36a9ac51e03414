# SPDX-License-Identifier: GPL-3.0-or-later
"""A hole's neighbourhood -> a local height-field grid + mask: the scan strategy of hole filling.

The rim of a hole and a few rings of faces around it are seen from a local plane (origin at the rim's
centroid, normal ``n``).  If every ring face faces that plane and the rings project without folding
over themselves or over the hole, the neighbourhood is a height field over the plane: it is sampled on
a square lattice of cells (the mesh's piecewise-linear surface at each cell centre), the cells inside
the rim are the unknowns and the cells outside the rings are free as well.  Otherwise the hole is not
a height field in that frame (a tube, a fold, an outer border); :class:`OpenHole` says why.

The plane's normal is the best of three candidates — the area-weighted normal of the ring faces, the
rim's vector area and the least principal axis of the ring vertices — each refined to maximise the
least cosine between ``n`` and a ring face's normal (a subgradient ascent on the cone of normals).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.disc_map import DiscMap, NoDiscMap, disc_map
from ..core.errors import FairsplineError
from ..core.meshtopo import median, sorted_unique
from ..core.triangulate import points_in_polygon, polygon_is_simple, signed_area

__all__ = ["OpenHole", "HoleGrid", "DiscGrid", "hole_frame", "hole_grid", "disc_grid", "MIN_COS"]

#: the most cells along each side of a disc domain's grid (:func:`disc_grid`)
MAX_DISC_CELLS = 64

#: least cosine between the plane's normal and a ring face's normal: steeper than ~81 degrees, the
#: projection squeezes the rings too much to sample them as a height field
MIN_COS = 0.15


class OpenHole(FairsplineError):
    """This hole cannot be patched as a height field; the message is the reason it stays open."""


@dataclass(frozen=True)
class HoleGrid:
    """A hole's neighbourhood resampled as a height field over a local plane.

    origin : (3,) the rim's centroid.  axes : (3, 3) rows e1, e2, n (right-handed, n = e1 x e2, on the
    side the mesh's faces face).  cell : lattice step.  corner : (x, y) of cell (0, 0)'s centre.
    heights : (nu, nv, 1) height above the plane, NaN where unknown.  mask : (nu, nv) True = sampled.
    rim : (m, 2) the rim projected (loop order: clockwise seen from n).  min_cos : least n . face normal.
    hole_cells : (nu, nv) True inside the rim.
    """

    origin: np.ndarray
    axes: np.ndarray
    cell: float
    corner: tuple
    heights: np.ndarray
    mask: np.ndarray
    rim: np.ndarray
    min_cos: float
    hole_cells: np.ndarray

    def to_local(self, points):
        """World points in the hole's frame.

        Parameters
        ----------
        points : (n, 3) array_like

        Returns
        -------
        (n, 3) ndarray
            x, y in the plane and the height above it.
        """
        return (np.asarray(points, float) - self.origin) @ self.axes.T

    def to_world(self, local):
        """Points of the hole's frame in world coordinates (the inverse of :meth:`to_local`).

        Parameters
        ----------
        local : (n, 3) array_like
            x, y in the plane and the height above it.

        Returns
        -------
        (n, 3) ndarray
        """
        return self.origin + np.asarray(local, float) @ self.axes

    def to_cells(self, xy):
        """Plane coordinates as fractional cell indices of the grid.

        Parameters
        ----------
        xy : (n, 2) array_like

        Returns
        -------
        (n, 2) ndarray
            The row (along x) and column (along y) of each point; cell (i, j) has its centre at
            ``corner + cell * (i, j)``.
        """
        return (np.asarray(xy, float) - np.asarray(self.corner)) / self.cell


def _unit_normals(V, F):
    c = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = np.linalg.norm(c, axis=1)
    ok = area > 1e-6 * max(median(area), 1e-300)  # degenerate slivers have no direction
    return c[ok] / area[ok, None], c


def _refine(n, normals, steps=60):
    """Raise the least n . normal: step towards the worst-aligned normal, with shrinking steps."""
    best, best_val = n, float((normals @ n).min())
    cur = n
    for k in range(steps):
        worst = normals[np.argmin(normals @ cur)]
        cur = cur + (0.5 / (1 + k)) * worst
        cur /= np.linalg.norm(cur)
        val = float((normals @ cur).min())
        if val > best_val:
            best, best_val = cur, val
    return best, best_val


def hole_frame(vertices, loop, ring_faces):
    """The local frame of a hole: ``(origin, axes, min_cos)``.

    Parameters
    ----------
    vertices : (n, 3) mesh vertices.  loop : (m,) rim vertex indices in face order.
    ring_faces : (k, 3) the faces of the rings around the rim.

    Returns
    -------
    origin (3,), axes (3, 3) with rows e1, e2, n, and the least cosine between n and a ring face normal.
    """
    V = np.asarray(vertices, float)
    F = np.asarray(ring_faces, np.int64)
    rim = V[loop]
    origin = rim.mean(0)
    normals, raw = _unit_normals(V, F)
    if not len(normals):
        raise OpenHole("the faces around the hole are degenerate (zero area)")
    n_area = raw.sum(0)
    # the faces run the rim one way; a cap closing the hole runs it the other way round
    n_rim = -0.5 * np.cross(rim - origin, np.roll(rim, -1, axis=0) - origin).sum(0)
    pts = V[sorted_unique(F)]
    _, vec = np.linalg.eigh(np.cov((pts - pts.mean(0)).T))
    n_pca = vec[:, 0] * (1.0 if vec[:, 0] @ n_area >= 0 else -1.0)
    best, best_val = None, -np.inf
    for cand in (n_area, n_rim, n_pca):
        ln = np.linalg.norm(cand)
        if not ln > 0:
            continue
        n, val = _refine(cand / ln, normals)
        if val > best_val:
            best, best_val = n, val
    if best is None:
        raise OpenHole("the faces around the hole have no common direction")
    # e1 along the rim's longest extent, so that long holes get long grids, not diagonal ones
    d = rim - origin
    d -= np.outer(d @ best, best)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    e1 = vt[0] - (vt[0] @ best) * best
    if not np.linalg.norm(e1) > 0:
        e1 = np.cross(best, [1.0, 0.0, 0.0] if abs(best[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(best, e1)
    return origin, np.stack([e1, e2, best]), best_val


def _rasterize(xy, h, F, corner, cell, shape):
    """Heights of the projected faces at the cell centres they cover, and how many faces cover each."""
    nu, nv = shape
    tri = xy[F]  # (k, 3, 2)
    lo = np.floor((tri.min(1) - corner) / cell).astype(np.int64)
    hi = np.ceil((tri.max(1) - corner) / cell).astype(np.int64)
    span = int((hi - lo).max()) + 1
    off = np.arange(span)
    I = lo[:, 0, None, None] + off[None, :, None]
    J = lo[:, 1, None, None] + off[None, None, :]
    I, J = np.broadcast_arrays(I, J)
    k = np.broadcast_to(np.arange(len(F))[:, None, None], I.shape)
    ok = (I >= 0) & (I < nu) & (J >= 0) & (J < nv)
    I, J, k = I[ok], J[ok], k[ok]
    q = np.asarray(corner) + cell * np.stack([I, J], 1)
    a, b, c = tri[k, 0], tri[k, 1], tri[k, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        l0 = ((b[:, 0] - q[:, 0]) * (c[:, 1] - q[:, 1]) - (b[:, 1] - q[:, 1]) * (c[:, 0] - q[:, 0])) / area
        l1 = ((c[:, 0] - q[:, 0]) * (a[:, 1] - q[:, 1]) - (c[:, 1] - q[:, 1]) * (a[:, 0] - q[:, 0])) / area
    l2 = 1.0 - l0 - l1
    lam = np.stack([l0, l1, l2], 1)
    tol = 1e-9
    inside = (area > 0) & (lam.min(1) >= -tol)
    strict = (area > 0) & (lam.min(1) > 1e-6)
    heights = np.full(shape + h.shape[1:], np.nan)  # h: one value per vertex, or a row of them
    count = np.zeros(shape, np.int64)
    np.add.at(count, (I[strict], J[strict]), 1)
    hv = np.einsum("nk,nk...->n...", lam, h[F[k]])
    heights[I[inside], J[inside]] = hv[inside]
    return heights, count


def hole_grid(vertices, loop, ring_faces, ring_vertices, cell):
    """Resample a hole's neighbourhood on a local height-field grid (see the module docstring).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices.  loop : (m,) rim vertex indices in face order.
    ring_faces : (k, 3) faces of the rings around the rim.  ring_vertices : indices of the ring vertices
        off the rim.  cell : lattice step in mesh units.

    Returns
    -------
    HoleGrid

    Raises
    ------
    OpenHole
        When the neighbourhood is not a height field over any of the frames tried; the message says why.
    """
    V = np.asarray(vertices, float)
    F = np.asarray(ring_faces, np.int64)
    origin, axes, min_cos = hole_frame(V, loop, F)
    if min_cos < MIN_COS:
        angle = np.degrees(np.arccos(np.clip(min_cos, -1, 1)))
        raise OpenHole(
            f"not a height field over any local plane: the surface around it is a tube, a fold or a "
            f"wall (the best plane still meets a ring face at {angle:.0f} degrees; at most "
            f"{np.degrees(np.arccos(MIN_COS)):.0f} can be resampled)"
        )
    local = (V - origin) @ axes.T
    xy, h = local[:, :2], local[:, 2]
    rim = xy[loop]
    if not polygon_is_simple(rim):
        raise OpenHole("not a height field: the rim, seen from the best local plane, crosses itself (a fold)")
    if signed_area(rim) > 0:  # the faces run round the loop counter-clockwise: they lie inside it
        raise OpenHole("the loop bounds the surface rather than a hole (an outer border seen from its plane)")
    ring = np.asarray(ring_vertices, np.int64)
    if len(ring) and points_in_polygon(xy[ring], rim).any():
        raise OpenHole("not a height field: the surface around the hole folds back over it")
    used = sorted_unique(F)
    lo = xy[used].min(0) - cell
    hi = xy[used].max(0) + cell
    cells = np.ceil((hi - lo) / cell) + 1  # in floats: a far-off vertex would overflow int64 into a negative size
    if not np.all(np.isfinite(cells)) or cells[0] * cells[1] > 4_000_000:
        raise OpenHole(
            f"too large to resample: its grid would have {cells[0]:.0f} x {cells[1]:.0f} cells (give a smaller "
            "max_hole_size, or fewer rings)"
        )
    shape = (int(cells[0]), int(cells[1]))
    heights, count = _rasterize(xy, h, F, lo, cell, shape)
    if (count > 1).any():
        raise OpenHole(
            f"not a height field: the surface around the hole overlaps itself seen from its "
            f"plane ({int((count > 1).sum())} grid cells under two faces)"
        )
    I, J = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    centres = lo + cell * np.stack([I.ravel(), J.ravel()], 1)
    inside = points_in_polygon(centres, rim).reshape(shape)
    if (count[inside] > 0).any():
        raise OpenHole("not a height field: faces around the hole overlap it seen from its plane (a fold)")
    mask = np.isfinite(heights) & ~inside
    if not mask.any():
        raise OpenHole("no ring face around the hole could be sampled")
    heights[~mask] = np.nan
    return HoleGrid(
        origin, axes, float(cell), (float(lo[0]), float(lo[1])), heights[..., None], mask, rim, float(min_cos), inside
    )


@dataclass(frozen=True)
class DiscGrid:
    """A hole's neighbourhood resampled over its disc domain (:func:`disc_grid`).

    disc : the :class:`~fairspline.core.disc_map.DiscMap`.  cell : lattice step in the domain.
    corner : (u, v) of cell (0, 0)'s centre.  points : (nu, nv, 3) the surface's points at the cell
    centres, NaN where unknown.  mask : (nu, nv) True = sampled.  rim : (m, 2) the rim's image (loop
    order, clockwise).
    """

    disc: DiscMap
    cell: float
    corner: tuple
    points: np.ndarray
    mask: np.ndarray
    rim: np.ndarray

    def to_cells(self, uv):
        """Domain points as fractional cell indices (cell (i, j) is centred at ``corner + cell * (i, j)``).

        Parameters
        ----------
        uv : (n, 2) array_like

        Returns
        -------
        (n, 2) ndarray
        """
        return (np.asarray(uv, float) - np.asarray(self.corner)) / self.cell


def disc_grid(vertices, loop, ring_faces, cell_share, cap=None):
    """Resample a hole's neighbourhood over its disc domain: the ``x, y, z`` of the ring faces at the
    centres of a square lattice of the domain, the cells inside the rim's image (and outside the disc)
    unknown.

    The domain is :func:`fairspline.core.disc_map.disc_map`'s, which exists for any annulus of faces
    around the hole, a height field over some plane or not.  The lattice step is ``cell_share`` times the
    median length of the domain's edges of the faces at the rim, so that near the hole a cell is about
    ``cell_share`` of an edge, as with :func:`hole_grid` (coarser where that would give more than
    :data:`MAX_DISC_CELLS` cells a side).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices.  loop : (m,) rim vertex indices in face order.
    ring_faces : (k, 3) faces of the rings around the rim.  cell_share : float.
    cap : optional stand-in surface over the hole for the map (see :func:`~fairspline.core.disc_map.disc_map`).

    Returns
    -------
    DiscGrid

    Raises
    ------
    OpenHole
        Where the rings are no annulus (another hole or a handle in them) or their domain is degenerate.
    """
    V = np.asarray(vertices, float)
    try:
        dm = disc_map(V, loop, ring_faces, cap)
    except NoDiscMap as e:
        raise OpenHole(str(e)) from None
    f = dm.faces
    rim = np.zeros(len(dm.vertices), bool)
    rim[np.searchsorted(dm.vertices, np.asarray(loop, np.int64))] = True
    at_rim = rim[f].any(1)
    t = dm.uv[f[at_rim]]
    edge = median(np.linalg.norm(t[:, [1, 2, 0]] - t, axis=2))
    R = dm.radius
    # at most MAX_DISC_CELLS a side: rings of faces much larger than the rim's (a coarse mesh) would
    # otherwise ask for a grid of millions of cells, most of them far from the hole
    cell = max(float(cell_share) * edge, 2 * R / (MAX_DISC_CELLS - 3))
    cells = np.ceil(2 * R / cell) + 3
    if not np.isfinite(cells):
        raise OpenHole("the disc domain of the hole is degenerate (no length)")
    shape = (int(cells), int(cells))
    lo = np.array([-R - cell, -R - cell])
    pts, count = _rasterize(dm.uv, V[dm.vertices], f, lo, cell, shape)
    I, J = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    centres = lo + cell * np.stack([I.ravel(), J.ravel()], 1)
    inside = points_in_polygon(centres, dm.rim_uv).reshape(shape)
    mask = np.isfinite(pts[..., 0]) & ~inside
    pts[~mask] = np.nan
    return DiscGrid(dm, cell, (float(lo[0]), float(lo[1])), pts, mask, dm.rim_uv)

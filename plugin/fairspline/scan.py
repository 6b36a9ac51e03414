# SPDX-License-Identifier: GPL-3.0-or-later
"""Scan -> rectangular parameter grid + mask: the first stage of the pipeline.

A scan (vertices, optional faces, optional camera) becomes a :class:`ScanGrid`: a ``(nu, nv, 3)``
array of points on a rectangular parameter lattice, a ``(nu, nv)`` mask (True = measured) and the
cell of every input vertex.  The fairing stage treats unmeasured cells as unknown data points.

Strategies (``grid_from_points(..., strategy=...)``)
----------------------------------------------------
``camera``
    Range maps whose vertices lie on a camera (pixel) lattice.  The vertices are projected with the
    camera if one is given and usable (a dict as read by :func:`fairspline.io.read_scan`); otherwise
    onto the best-fit (PCA) plane, and the lattice is recovered from the mesh itself: range-map faces
    are grid quads split into triangles, so the edge directions cluster on two lattice axes with a
    common step.  With a camera, every vertex is snapped to the lattice by rounding; without one,
    integer steps are integrated along the mesh edges (so perspective drift cannot accumulate) and
    separate pieces are placed by a cubic map fitted on the largest piece.
``order``
    Organised scans: vertex ``k`` is cell ``(k // width, k % width)`` (row-major), or
    ``vertices.reshape(shape + (3,))``.  NaN vertices (and, with ``zero_is_missing``, exact
    ``(0, 0, 0)`` vertices, the PTX convention) are missing.
``plane``
    Unorganised single-sheet scans: project on the PCA plane and bin at ``cell_size`` (0: the median
    nearest-neighbour spacing); a cell's point is the mean of its vertices.
``cylinder``
    360 degree scans: bin by (height along the axis, arc length = angle x mean radius).  The axis is
    the largest principal direction unless ``axis`` is given; its position is a least-squares circle
    fit.  The angular direction ``v`` wraps: ``info["periodic"] == "v"``.
``auto``
    ``camera`` if a camera is given, else ``order`` if ``width`` or ``shape`` is given, else
    ``camera`` (lattice from the mesh) if the faces form a quad-like lattice (at least 90 % of edges
    are unit lattice steps), else ``plane``.

Height fields (DEMs) go through :func:`grid_from_heightfield`.

Conventions
-----------
* ``grid[i, j]``: ``i`` runs along ``u`` (first axis), ``j`` along ``v``.  Every strategy orients the
  grid so that ``dS/du x dS/dv`` points *outwards*: along the mesh's face normals when faces are given,
  towards the camera for range maps without faces, away from the axis for cylinders, and ``+z`` for
  height fields.  Mean-curvature signs downstream depend on this.
* ``mask`` is authoritative; ``grid`` is NaN where the mask is False.
* Floating islands (8-connected pieces of measured cells smaller than ``min_island``) are removed from
  ``mask`` and their vertices get ``vertex_cell == -1``; ``footprint`` holds the cells to output (see
  :func:`footprint`).
* ``info["collisions"]`` counts vertices that landed in an already occupied cell (vertices minus
  occupied cells); colliding vertices are averaged.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import csgraph, csr_matrix
from scipy.spatial import cKDTree

from .errors import FairsplineError

__all__ = ["ScanGrid", "grid_from_points", "grid_from_heightfield", "grid_from_scan", "footprint",
           "STRATEGIES"]

STRATEGIES = ("auto", "camera", "order", "plane", "cylinder")
_MAX_CELLS = 50_000_000


@dataclass(frozen=True)
class ScanGrid:
    """A scan resampled on a rectangular parameter grid.

    grid : (nu, nv, 3) float64, NaN where not measured.
    mask : (nu, nv) bool, True = measured (floating islands already removed).
    vertex_cell : (n_vertices, 2) int, the (row, col) cell of each input vertex, -1 if dropped.
    strategy : the strategy used (``auto`` resolved).
    info : counts and parameters (cells, measured, collisions, islands_dropped, island_cells_dropped,
        spacing, ...).
    footprint : (nu, nv) bool, the cells to output: measured cells plus filled holes and cracks.
    """

    grid: np.ndarray
    mask: np.ndarray
    vertex_cell: np.ndarray
    strategy: str
    info: dict = field(default_factory=dict)
    footprint: np.ndarray | None = None

    @property
    def shape(self):
        return self.mask.shape


# ----------------------------------------------------------------------------- helpers

def _as_vertices(vertices):
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise FairsplineError(f"vertices must be an (n, 3) array, got shape {v.shape}; pass x, y, z per row")
    if len(v) == 0:
        raise FairsplineError("the scan has no vertices; check that the file holds points")
    return v


def _as_faces(faces, n):
    if faces is None:
        return None
    f = np.asarray(faces)
    if f.size == 0:
        return None
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise FairsplineError(f"faces must be an (k, 3) integer array of vertex indices, got {f.shape} {f.dtype}")
    if f.min() < 0 or f.max() >= n:
        raise FairsplineError(f"faces refer to vertices outside 0..{n - 1}; the mesh is corrupt, re-export it")
    return f.astype(np.int64)


def _unique_edges(faces, n):
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e.sort(axis=1)
    e = e[e[:, 0] != e[:, 1]]
    key = np.sort(e[:, 0] * np.int64(n) + e[:, 1])
    key = key[np.r_[True, key[1:] != key[:-1]]]
    return np.stack([key // n, key % n], axis=1)


def _pca(v):
    c = v.mean(axis=0)
    d = v - c
    w, vec = np.linalg.eigh(d.T @ d)
    return c, vec[:, ::-1].T, w[::-1]  # rows: largest, middle, smallest direction


def _face_normal_sum(v, faces):
    if faces is None:
        return None
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    return np.cross(b - a, c - a)


def _nn_spacing(points):
    tree = cKDTree(points)
    d, _ = tree.query(points, k=2)
    d = d[:, 1]
    d = d[np.isfinite(d) & (d > 0)]
    if len(d) == 0:
        raise FairsplineError("all vertices coincide; the scan has no extent to grid")
    return float(np.median(d))


def _camera_projection(v, camera):
    """(q (n,2) pixel coordinates, depth (n,)) or None if the camera is not usable."""
    if not isinstance(camera, dict):
        return None
    try:
        pos = np.asarray(camera.get("position", camera.get("view_point")), dtype=float).reshape(3)
        rot = np.asarray(camera.get("rotation"), dtype=float).reshape(3, 3)
        focal = float(camera.get("focal", 1.0))
        px = np.asarray(camera.get("pixel_size", (1.0, 1.0)), dtype=float).reshape(-1)
        if px.size == 1:
            px = np.repeat(px, 2)
        center = np.asarray(camera.get("center", (0.0, 0.0)), dtype=float).reshape(2)
    except (TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rot)) and np.isfinite(focal) and focal > 0
            and np.all(px > 0) and np.all(np.isfinite(center))):
        return None
    if abs(abs(np.linalg.det(rot)) - 1) > 1e-3:
        return None
    pc = (v - pos) @ rot.T
    z = pc[:, 2]
    if np.mean(z < 0) > 0.5:  # conventions differ on whether the camera looks along +z or -z
        z = -z
    if np.mean(z > 0) < 0.99:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.stack([focal * pc[:, 0] / z / px[0] + center[0], focal * pc[:, 1] / z / px[1] + center[1]], axis=1)
    if not np.all(np.isfinite(q)):
        return None
    return q, z


def _lattice_frame(q, edges):
    """Lattice axes (2,2), steps (2,), the fraction of edges that are unit lattice steps (axis or
    diagonal), and per edge its integer step (e, 2) and whether it is a clean lattice step (e,)."""
    d = q[edges[:, 1]] - q[edges[:, 0]]
    L = np.hypot(d[:, 0], d[:, 1])
    ok = L > 0
    d, L = d[ok], L[ok]
    if len(L) < 4:
        return None
    short = L <= 1.2 * np.percentile(L, 30)
    th = np.arctan2(d[short, 1], d[short, 0])
    phi = np.angle(np.exp(4j * th).sum()) / 4
    axes = np.array([[np.cos(phi), np.sin(phi)], [-np.sin(phi), np.cos(phi)]])
    a, b = d @ axes[0], d @ axes[1]
    s = []
    for x, y in ((a, b), (b, a)):
        sel = np.abs(y) < 0.25 * np.abs(x)
        if not sel.any():
            return None
        s.append(float(np.median(np.abs(x[sel]))))
    steps = np.array(s)
    if not np.all(steps > 0):
        return None
    fa, fb = a / steps[0], b / steps[1]
    # Classify by direction (octant of the normalised edge) and check the length: robust to the
    # perspective and tilt drift of step lengths that a plain rounding test is not.
    psi = np.arctan2(fb, fa)
    octant = np.round(psi / (np.pi / 4))
    err = np.abs(psi - octant * np.pi / 4)
    ka, kb = np.round(np.cos(octant * np.pi / 4) * 1.2), np.round(np.sin(octant * np.pi / 4) * 1.2)
    ratio = np.hypot(fa, fb) / np.hypot(ka, kb)
    good = (err < np.radians(12)) & (ratio > 0.7) & (ratio < 1.4)
    k_full = np.zeros((len(ok), 2), dtype=np.int64)
    k_full[ok] = np.stack([ka, kb], axis=1).astype(np.int64)
    good_full = np.zeros(len(ok), bool)
    good_full[ok] = good
    return axes, steps, float(good.mean()), k_full, good_full


def _poly3(x):
    """Cubic polynomial features of (n, 3) coordinates (normalised first)."""
    x = (x - x.mean(axis=0)) / np.maximum(x.std(axis=0), 1e-12)
    cols = [np.ones(len(x))]
    k = x.shape[1]
    for i in range(k):
        cols.append(x[:, i])
    for i in range(k):
        for j in range(i, k):
            cols.append(x[:, i] * x[:, j])
    for i in range(k):
        for j in range(i, k):
            for m in range(j, k):
                cols.append(x[:, i] * x[:, j] * x[:, m])
    return np.stack(cols, axis=1)


def _lsq(A, y, limit=40000):
    """Least squares by normal equations on an evenly spread subsample (fast for tall, thin A)."""
    if len(A) > limit:
        sel = np.linspace(0, len(A) - 1, limit).astype(np.int64)
        A, y = A[sel], y[sel]
    return np.linalg.lstsq(A.T @ A, A.T @ y, rcond=None)[0]


def _phase(x):
    """Offset p so that x - p clusters on integers (circular mean)."""
    return np.angle(np.exp(2j * np.pi * x).mean()) / (2 * np.pi)


def _integrate_edges(n, edges, steps_int):
    """Integer lattice index of every vertex by summing edge steps along a BFS tree.

    Returns (idx (n,2) int, comp (n,) label).  Each connected piece is relative to its own root."""
    ncomp, comp = csgraph.connected_components(
        csr_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)), directed=False)
    roots = np.unique(comp, return_index=True)[1]
    m = len(edges)
    # Augmented graph: node n is a super-root joined to one root per piece (edge id m, step 0).
    rows = np.concatenate([edges[:, 0], edges[:, 1], np.full(len(roots), n)])
    cols = np.concatenate([edges[:, 1], edges[:, 0], roots])
    data = np.concatenate([np.arange(1, m + 1), -np.arange(1, m + 1), np.full(len(roots), m + 1)])
    g = csr_matrix((data.astype(np.float64), (rows, cols)), shape=(n + 1, n + 1))
    order, pred = csgraph.breadth_first_order(g, n, directed=True, return_predecessors=True)
    steps_ext = np.vstack([steps_int, [[0, 0]]])
    nodes = order[1:]
    par = pred[nodes]
    eid = np.asarray(g[par, nodes]).ravel().astype(np.int64)
    step = np.sign(eid)[:, None] * steps_ext[np.abs(eid) - 1]
    acc = np.zeros((n + 1, 2), dtype=np.int64)
    parent = np.full(n + 1, n, dtype=np.int64)
    acc[nodes] = step
    parent[nodes] = par
    while np.any(parent != n):
        acc = acc + acc[parent]
        parent = parent[parent]
    return acc[:n], comp


def _median_by_group(values, groups):
    """Median (lower) of integer ``values`` within each group label; returns per-element group medians."""
    order = np.lexsort((values, groups))
    g = groups[order]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    counts = np.diff(np.r_[starts, len(g)])
    med = values[order][starts + (counts - 1) // 2]
    out = np.empty(groups.max() + 1, dtype=values.dtype)
    out[g[starts]] = med
    return out[groups]


# ----------------------------------------------------------------------------- assembling a grid

def _bin(v, cells, shape, orient_ref=None, crop=True, periodic=None):
    """Average vertices into cells; returns grid, occupied mask, vertex_cell, collisions."""
    nu, nv = int(shape[0]), int(shape[1])
    if nu * nv > _MAX_CELLS:
        raise FairsplineError(f"the grid would have {nu} x {nv} cells (more than {_MAX_CELLS}); "
                              "use a larger cell_size")
    flat = cells[:, 0] * nv + cells[:, 1]
    cnt = np.bincount(flat, minlength=nu * nv)
    sums = np.stack([np.bincount(flat, weights=v[:, k], minlength=nu * nv) for k in range(3)], axis=1)
    occupied = cnt > 0
    grid = np.full((nu * nv, 3), np.nan)
    grid[occupied] = sums[occupied] / cnt[occupied, None]
    collisions = int(len(flat) - occupied.sum())
    return grid.reshape(nu, nv, 3), occupied.reshape(nu, nv), cells.copy(), collisions


def _grid_normal(grid, mask, periodic=None):
    g = grid
    if periodic == "v":
        g = np.concatenate([grid, grid[:, :1]], axis=1)
        mask = np.concatenate([mask, mask[:, :1]], axis=1)
    du = g[1:, :-1] - g[:-1, :-1]
    dv = g[:-1, 1:] - g[:-1, :-1]
    ok = mask[1:, :-1] & mask[:-1, 1:] & mask[:-1, :-1]
    if not ok.any():
        return None
    return np.cross(du[ok], dv[ok]), ok


def _orient(grid, mask, vertex_cell, ref, periodic=None):
    """Flip v if dS/du x dS/dv disagrees with the reference normal(s)."""
    if ref is None:
        return grid, mask, vertex_cell, False
    res = _grid_normal(grid, mask, periodic)
    if res is None:
        return grid, mask, vertex_cell, False
    nrm, ok = res
    if callable(ref):
        s = float(np.einsum("ij,ij->", nrm, ref(ok)))
    else:
        s = float(nrm.sum(axis=0) @ np.asarray(ref, dtype=float))
    if s >= 0:
        return grid, mask, vertex_cell, False
    nv = mask.shape[1]
    vc = vertex_cell.copy()
    sel = vc[:, 1] >= 0
    vc[sel, 1] = nv - 1 - vc[sel, 1]
    return grid[:, ::-1].copy(), mask[:, ::-1].copy(), vc, True


def _finish(v, grid, occupied, vertex_cell, strategy, info, min_island, crop=True, periodic=None):
    fp, kept, finfo = footprint(occupied, min_island=min_island, periodic=periodic)
    vc = vertex_cell.copy()
    valid = vc[:, 0] >= 0
    dropped = np.zeros(len(vc), bool)
    dropped[valid] = ~kept[vc[valid, 0], vc[valid, 1]]
    vc[dropped] = -1
    grid = grid.copy()
    grid[~kept] = np.nan
    if crop and fp.any():
        rows = np.flatnonzero(fp.any(axis=1))
        r0, r1 = rows[0], rows[-1] + 1
        if periodic == "v":
            c0, c1 = 0, fp.shape[1]
        else:
            cols = np.flatnonzero(fp.any(axis=0))
            c0, c1 = cols[0], cols[-1] + 1
        grid, kept, fp = grid[r0:r1, c0:c1], kept[r0:r1, c0:c1], fp[r0:r1, c0:c1]
        sel = vc[:, 0] >= 0
        vc[sel] -= (r0, c0)
        info["crop_offset"] = (int(r0), int(c0))
    info.update(
        cells=int(kept.size), measured=int(kept.sum()),
        measured_fraction=float(kept.mean()) if kept.size else 0.0,
        vertices_dropped=int((vc[:, 0] < 0).sum()),
        islands_dropped=finfo["islands_dropped"], island_cells_dropped=finfo["island_cells"],
        holes_filled=finfo["holes_filled"], cracks_filled=finfo["cracks_filled"],
        footprint_cells=int(fp.sum()),
    )
    if periodic:
        info["periodic"] = periodic
    return ScanGrid(grid=grid, mask=kept, vertex_cell=vc, strategy=strategy, info=info, footprint=fp)


# ----------------------------------------------------------------------------- strategies

def _grid_camera(v, faces, camera, min_island):
    n = len(v)
    info = {}
    proj = _camera_projection(v, camera) if camera is not None else None
    c, axes3, _ = _pca(v)
    if proj is not None:
        q, depth = proj
        info["lattice_from"] = "camera"
    else:
        if faces is None:
            why = "no camera was given" if camera is None else "the camera could not project the vertices"
            raise FairsplineError(
                f"grid=camera needs the scan's faces or a usable camera to recover the pixel lattice, but "
                f"{why} and the scan has no faces; use grid=plane (or grid=order with width for an "
                "organised point list)")
        d = v - c
        q = np.stack([d @ axes3[0], d @ axes3[1]], axis=1)
        depth = d @ axes3[2]
        info["lattice_from"] = "mesh"
    if faces is not None and proj is not None:  # a sample of the face edges is enough for the frame
        fs = faces[:: max(1, len(faces) // 40000)]
        edges = np.concatenate([fs[:, [0, 1]], fs[:, [1, 2]], fs[:, [2, 0]]])
    elif faces is not None:
        edges = _unique_edges(faces, n)
    else:  # camera without faces: nearest neighbours in the image give the lattice steps
        _, nb = cKDTree(q).query(q, k=5)
        edges = np.stack([np.repeat(np.arange(n), 4), nb[:, 1:].ravel()], axis=1)
        edges = edges[edges[:, 1] < n]
    frame = _lattice_frame(q, edges)
    if frame is None:
        raise FairsplineError("grid=camera: the mesh edges show no lattice directions (too few edges); "
                              "use grid=plane")
    axes, steps, fit = frame[:3]
    info.update(lattice_step=tuple(float(s) for s in steps), lattice_edge_fraction=fit)
    if fit < 0.75:
        raise FairsplineError(
            f"grid=camera: only {100 * fit:.0f}% of the mesh edges are steps of a pixel lattice, so this is "
            "not a range map; use grid=plane for a single-sheet scan or grid=cylinder for a 360 degree scan")
    frac = np.stack([q @ axes[0] / steps[0], q @ axes[1] / steps[1]], axis=1)
    if proj is not None:  # nearly affine; the depth terms absorb a range map's small parallax
        dn = (depth - depth.mean()) / max(depth.std(), 1e-12)
        feats = np.column_stack([np.ones(n), q, dn, q * dn[:, None], q * q, q[:, :1] * q[:, 1:]])
    else:
        feats = _poly3(np.column_stack([q, depth]))
    if proj is not None or faces is None:
        frac = frac - [_phase(frac[:, 0]), _phase(frac[:, 1])]
        idx = np.round(frac)
        for _ in range(2):  # refine the map from (pixel, depth) to lattice index, then re-round
            good = np.all(np.abs(frac - idx) < 0.3, axis=1)
            coef = _lsq(feats[good], idx[good])
            frac = feats @ coef
            idx = np.round(frac)
        idx = idx.astype(np.int64)
    else:
        k, good = frame[3], frame[4]
        local, comp = _integrate_edges(n, edges[good], k[good].astype(np.int64))
        main = np.argmax(np.bincount(comp))
        sel = comp == main
        coef = _lsq(feats[sel], local[sel].astype(float))
        pred = feats @ coef
        off = np.stack([_median_by_group(np.round(pred[:, j] - local[:, j]).astype(np.int64), comp)
                        for j in range(2)], axis=1)
        off[sel] = 0
        idx = local + off
        frac = pred
        bad = np.any(local[edges[good, 1]] - local[edges[good, 0]] != k[good], axis=1)
        info["inconsistent_edges"] = int(bad.sum())
    res = np.abs(frac - idx)
    info["lattice_residual_p99"] = float(np.percentile(res.max(axis=1), 99))
    idx -= idx.min(axis=0)
    shape = idx.max(axis=0) + 1
    grid, occ, vc, coll = _bin(v, idx, shape)
    info["collisions"] = coll
    info["spacing"] = float(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2)[
        occ[:, 1:] & occ[:, :-1]])) if (occ[:, 1:] & occ[:, :-1]).any() else 0.0
    if faces is not None:
        ref = _face_normal_sum(v, faces[:: max(1, len(faces) // 40000)]).sum(axis=0)
    else:
        ref = np.asarray(camera.get("position", camera.get("view_point")), float).reshape(3) - c
    grid, occ, vc, flipped = _orient(grid, occ, vc, ref)
    info["v_reversed"] = flipped
    return _finish(v, grid, occ, vc, "camera", info, min_island)


def _grid_order(v, width, shape, zero_is_missing, min_island):
    n = len(v)
    if shape is not None:
        try:
            rows, cols = (int(s) for s in shape)
        except (TypeError, ValueError):
            raise FairsplineError(f"shape must be (rows, cols), got {shape!r}") from None
    else:
        cols = int(width)
        if cols <= 0:
            raise FairsplineError("grid=order needs width (columns per row) or shape=(rows, cols); read the "
                                  "file's header for it (PTX gives it) or use grid=plane")
        if n % cols:
            raise FairsplineError(f"grid=order: {n} vertices do not split into rows of width {cols} "
                                  f"({n} = {n // cols} x {cols} + {n % cols}); check width, or use grid=plane")
        rows = n // cols
    if rows <= 0 or cols <= 0 or rows * cols != n:
        raise FairsplineError(f"grid=order: shape {rows} x {cols} = {rows * cols} cells but the scan has {n} "
                              "vertices; check the header or width, or use grid=plane")
    grid = v.reshape(rows, cols, 3).copy()
    meas = np.all(np.isfinite(grid), axis=2)
    if zero_is_missing:
        meas &= np.any(grid != 0, axis=2)
    grid[~meas] = np.nan
    vc = np.stack(np.divmod(np.arange(n), cols), axis=1)
    vc[~meas.ravel()] = -1
    info = {"collisions": 0, "missing_vertices": int((~meas).sum())}
    return _finish(v, grid, meas, vc, "order", info, min_island, crop=False)


def _layer_fraction(cellkey, h, gap):
    """Fraction of multiply occupied cells whose heights split into layers more than ``gap`` apart."""
    order = np.lexsort((h, cellkey))
    k, hs = cellkey[order], h[order]
    same = k[1:] == k[:-1]
    if not same.any():
        return 0.0
    layered = np.unique(k[1:][same & (np.diff(hs) > gap)])
    multi = np.unique(k[1:][same])
    return len(layered) / len(multi)


def _grid_plane(v, faces, camera, cell_size, min_island):
    c, axes, _ = _pca(v)
    nrm = axes[2]
    fn = _face_normal_sum(v, faces)
    if fn is not None:
        if fn.sum(axis=0) @ nrm < 0:
            nrm = -nrm
    elif isinstance(camera, dict) and camera.get("position") is not None:
        if (np.asarray(camera["position"], float) - c) @ nrm < 0:
            nrm = -nrm
    elif nrm[np.argmax(np.abs(nrm))] < 0:
        nrm = -nrm
    e1 = axes[0]
    e2 = np.cross(nrm, e1)
    d = v - c
    a, b, h = d @ e1, d @ e2, d @ nrm
    # Scan-line lattices (organised scans saved as point clouds): align the bins with the dominant
    # neighbour directions and centre them on the points, so that one point lands in one cell.
    q = np.stack([a, b], axis=1)
    sub = q[:: max(1, len(q) // 20000)]
    dist, nb = cKDTree(q).query(sub, k=5)
    nn = dist[:, 1][np.isfinite(dist[:, 1]) & (dist[:, 1] > 0)]
    if len(nn) == 0:
        raise FairsplineError("grid=plane: all vertices coincide in the best-fit plane; the scan has no extent")
    spacing2d = float(np.median(nn))
    if cell_size and cell_size > 0:
        cs = float(cell_size)
    else:  # 3-D spacing: a second sheet behind the first must not shrink the cells
        d3, _ = cKDTree(v).query(v[:: max(1, len(v) // 20000)], k=2)
        d3 = d3[:, 1][np.isfinite(d3[:, 1]) & (d3[:, 1] > 0)]
        cs = float(np.median(d3)) if len(d3) else spacing2d
    vec = (q[np.minimum(nb[:, 1:], len(q) - 1)] - sub[:, None, :]).reshape(-1, 2)
    lv = np.hypot(vec[:, 0], vec[:, 1])
    sel = (lv > 0) & (lv < 1.5 * spacing2d)
    rot = np.exp(4j * np.arctan2(vec[sel, 1], vec[sel, 0])).mean() if sel.any() else 0.0
    aligned = abs(rot) > 0.5
    if aligned:
        phi = np.angle(rot) / 4
        e1, e2 = np.cos(phi) * e1 + np.sin(phi) * e2, -np.sin(phi) * e1 + np.cos(phi) * e2
        a, b = d @ e1, d @ e2
        ph = (_phase(a / cs), _phase(b / cs))
    else:
        ph = (0.0, 0.0)
    info = {"spacing": cs, "normal": tuple(float(x) for x in nrm), "lattice_aligned": bool(aligned)}
    if fn is not None:
        area = np.linalg.norm(fn, axis=1)
        back = float(area[fn @ nrm < 0].sum() / max(area.sum(), 1e-300))
        info["back_facing_area"] = back
        if back > 0.1:
            raise FairsplineError(
                f"grid=plane: {100 * back:.0f}% of the surface area faces away from the best-fit plane, so the "
                "scan is closed or folds over itself and a planar grid would mix its sheets; use grid=cylinder "
                "for a 360 degree scan, or clean/crop the scan to a single sheet")
    cells = np.stack([np.round(a / cs - ph[0]), np.round(b / cs - ph[1])], axis=1).astype(np.int64)
    cells -= cells.min(axis=0)
    shape = cells.max(axis=0) + 1
    if shape[0] * shape[1] > _MAX_CELLS:
        raise FairsplineError(f"grid=plane: cell_size {cs:g} gives {shape[0]} x {shape[1]} cells; use a larger "
                              "cell_size")
    layered = _layer_fraction(cells[:, 0] * shape[1] + cells[:, 1], h, 4 * cs)
    info["layered_cells"] = layered
    if layered > 0.05:
        raise FairsplineError(
            f"grid=plane: {100 * layered:.0f}% of shared cells hold points more than 4 cells apart along the "
            "normal: the point cloud has two sheets (closed or folded scan); use grid=cylinder for a 360 degree "
            "scan, or clean/crop the scan to a single sheet")
    grid, occ, vc, coll = _bin(v, cells, shape)
    info["collisions"] = coll
    return _finish(v, grid, occ, vc, "plane", info, min_island)


def _circle_fit(p):
    A = np.column_stack([2 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(A, (p ** 2).sum(axis=1), rcond=None)
    ctr = sol[:2]
    r2 = sol[2] + ctr @ ctr
    return ctr, (np.sqrt(r2) if r2 > 0 else np.nan)


def _grid_cylinder(v, faces, axis, cell_size, min_island):
    c, axes, _ = _pca(v)
    if axis is not None:
        a = np.asarray(axis, dtype=float).reshape(3)
        if not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
            raise FairsplineError(f"grid=cylinder: axis must be a non-zero 3-vector, got {axis!r}")
        a = a / np.linalg.norm(a)
    else:
        a = axes[0]
    e1 = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    d = v - c
    p = np.stack([d @ e1, d @ e2], axis=1)
    ctr, R = _circle_fit(p)
    ext = np.ptp(p, axis=0).max()
    if not np.isfinite(R) or R > 10 * ext or R <= 0:
        ctr = p.mean(axis=0)
    p = p - ctr
    rad = np.hypot(p[:, 0], p[:, 1])
    R = float(rad.mean())
    if R <= 0:
        raise FairsplineError("grid=cylinder: every vertex lies on the axis; use grid=plane")
    h = d @ a
    theta = np.arctan2(-p[:, 1], p[:, 0])  # decreasing polar angle: dS/du x dS/dv points outwards
    cs = float(cell_size) if cell_size and cell_size > 0 else _nn_spacing(v)
    nang = max(3, int(round(2 * np.pi * R / cs)))
    t = theta / (2 * np.pi) * nang
    j = np.round(t - _phase(t)).astype(np.int64) % nang  # bins centred on scan lines, if any
    hh = h / cs
    i = np.round(hh - _phase(hh)).astype(np.int64)
    i -= i.min()
    shape = (int(i.max()) + 1, nang)
    if shape[0] * shape[1] > _MAX_CELLS:
        raise FairsplineError(f"grid=cylinder: cell_size {cs:g} gives {shape[0]} x {shape[1]} cells; use a "
                              "larger cell_size")
    info = {"spacing": cs, "radius": R, "axis": tuple(float(x) for x in a),
            "center": tuple(float(x) for x in c + ctr[0] * e1 + ctr[1] * e2), "angular_cells": nang}
    layered = _layer_fraction(i * nang + j, rad, 4 * cs)
    info["layered_cells"] = layered
    if layered > 0.05:
        raise FairsplineError(
            f"grid=cylinder: {100 * layered:.0f}% of shared cells hold points more than 4 cells apart in radius: "
            "the scan has several layers around the axis (folds, overhangs, or a wrong axis); pass the axis, "
            "clean the scan, or use grid=plane for a single sheet")
    cells = np.stack([i, j], axis=1)
    grid, occ, vc, coll = _bin(v, cells, shape)
    info["collisions"] = coll
    return _finish(v, grid, occ, vc, "cylinder", info, min_island, periodic="v")


# ----------------------------------------------------------------------------- public API

def grid_from_points(vertices, faces=None, *, strategy="auto", width=0, cell_size=0.0, camera=None,
                     shape=None, axis=None, zero_is_missing=False, min_island=200):
    """Resample scan vertices on a rectangular parameter grid.

    Parameters
    ----------
    vertices : (n, 3) array.  faces : (k, 3) int array or None.
    strategy : ``auto``, ``camera``, ``order``, ``plane`` or ``cylinder`` (see the module docstring).
    width : columns per row for ``order``.  shape : (rows, cols) for ``order`` (overrides width).
    cell_size : bin size for ``plane``/``cylinder`` (0: median nearest-neighbour spacing).
    camera : dict with ``position`` (3,), ``rotation`` (3, 3) (rows = camera x, y, z axes in world
        coordinates), ``focal``, ``pixel_size`` (2,), ``center`` (2,), as read by ``fairspline.io``.
    axis : cylinder axis direction (default: the largest principal direction).
    zero_is_missing : for ``order``, treat exact (0, 0, 0) vertices as missing (PTX convention).
    min_island : pieces of measured cells smaller than this are dropped (0 keeps all).

    Returns
    -------
    ScanGrid
    """
    v = _as_vertices(vertices)
    strategy = str(strategy).strip().lower()
    if strategy not in STRATEGIES:
        raise FairsplineError(f"unknown grid strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")
    if not np.all(np.isfinite(v)) and strategy != "order" and not (strategy == "auto" and (width or shape)):
        raise FairsplineError("the scan has NaN or infinite vertex coordinates; only grid=order accepts "
                              "missing (NaN) vertices; remove them or use grid=order with width")
    f = _as_faces(faces, len(v))
    min_island = int(min_island)
    if strategy == "auto":
        if camera is not None and _camera_projection(v, camera) is not None:
            strategy = "camera"
        elif width or shape is not None:
            strategy = "order"
        elif f is not None and len(v) >= 16:
            c, axes3, _ = _pca(v)
            q = (v - c) @ axes3[:2].T
            fr = _lattice_frame(q, _unique_edges(f, len(v)))
            strategy = "camera" if fr is not None and fr[2] >= 0.85 else "plane"
        else:
            strategy = "plane"
        auto = True
    else:
        auto = False
    if strategy == "camera":
        out = _grid_camera(v, f, camera, min_island)
    elif strategy == "order":
        out = _grid_order(v, width, shape, zero_is_missing, min_island)
    elif strategy == "plane":
        out = _grid_plane(v, f, camera, cell_size, min_island)
    else:
        out = _grid_cylinder(v, f, axis, cell_size, min_island)
    out.info["auto"] = auto
    return out


def grid_from_heightfield(z, spacing=1.0, origin=(0.0, 0.0), nodata=None, *, min_island=0):
    """A height field / DEM ``z`` of shape (ny, nx) as a complete grid.

    Sample ``z[r, c]`` sits at ``x = origin[0] + c * sx``, ``y = origin[1] + r * sy`` (rows run along y,
    as with ``numpy.meshgrid(x, y)``); ``spacing`` is ``s`` or ``(sx, sy)``.  NaN and ``nodata`` samples
    are missing.  The grid is indexed ``grid[i, j] = (x_i, y_j, z[j, i])``, shape (nx, ny, 3), so that
    ``dS/du x dS/dv`` points to ``+z``; ``vertex_cell`` refers to the samples in ``z.ravel()`` order.
    """
    zz = np.asarray(z, dtype=np.float64)
    if zz.ndim != 2 or min(zz.shape) < 1:
        raise FairsplineError(f"a height field must be a 2-D array (ny, nx), got shape {zz.shape}")
    sp = np.broadcast_to(np.asarray(spacing, dtype=float).reshape(-1), (2,)) if np.size(spacing) in (1, 2) else None
    if sp is None or not np.all(np.isfinite(sp)) or np.any(sp <= 0):
        raise FairsplineError(f"height field spacing must be a positive number or (sx, sy), got {spacing!r}")
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.size != 2 or not np.all(np.isfinite(o)):
        raise FairsplineError(f"height field origin must be (x0, y0), got {origin!r}")
    ny, nx = zz.shape
    meas = np.isfinite(zz)
    if nodata is not None:
        meas &= zz != float(nodata)
    if not meas.any():
        raise FairsplineError("the height field has no valid samples (all NaN or nodata); check nodata")
    x = o[0] + np.arange(nx) * sp[0]
    y = o[1] + np.arange(ny) * sp[1]
    grid = np.empty((nx, ny, 3))
    grid[..., 0] = x[:, None]
    grid[..., 1] = y[None, :]
    grid[..., 2] = np.where(meas, zz, np.nan).T
    mask = meas.T.copy()
    grid[~mask] = np.nan
    r, cidx = np.divmod(np.arange(nx * ny), nx)
    vc = np.stack([cidx, r], axis=1)
    vc[~meas.ravel()] = -1
    info = {"collisions": 0, "spacing": (float(sp[0]), float(sp[1])), "origin": (float(o[0]), float(o[1]))}
    return _finish(None, grid, mask, vc, "heightfield", info, min_island, crop=False)


def grid_from_scan(scan, *, strategy="auto", width=0, cell_size=0.0, shape=None, axis=None,
                   min_island=200):
    """Grid a scan dict from :func:`fairspline.io.read_scan` (height fields, PTX shape and camera included)."""
    hf = scan.get("heightfield")
    if hf is not None and strategy in ("auto", "heightfield", "order"):
        return grid_from_heightfield(hf["z"], hf.get("spacing", 1.0), hf.get("origin", (0.0, 0.0)),
                                     hf.get("nodata"), min_island=min_island)
    shp = shape if shape is not None else (scan.get("shape") if not width else None)
    if strategy == "auto" and shp is not None:
        strategy = "order"
    return grid_from_points(scan["vertices"], scan.get("faces"), strategy=strategy, width=width,
                            cell_size=cell_size, camera=scan.get("camera"), shape=shp if strategy == "order" else None,
                            axis=axis, zero_is_missing=bool(scan.get("zero_is_missing", False)),
                            min_island=min_island)


def footprint(mask, *, min_island=200, periodic=None):
    """The cells to output for a measured ``mask``: ``(footprint, kept, info)``.

    * ``kept``: the measured cells minus floating islands, i.e. 8-connected pieces smaller than
      ``min_island`` cells (the largest piece is always kept).
    * ``footprint``: ``kept`` plus (1) one-cell cracks: an empty cell whose two opposite neighbours
      (left and right, or above and below) are both kept is filled, even where the crack opens onto
      the exterior (scanner stripes, seams); then (2) interior holes: empty cells not connected to the
      grid border through empty cells (4-connected) are filled.  Exterior empty cells are not output.
    * ``info``: islands_dropped, island_cells, cracks_filled, holes_filled, kept_cells, footprint_cells.

    ``periodic="v"`` treats the columns as wrapping (cylinders) for cracks.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise FairsplineError(f"mask must be 2-D (nu, nv), got shape {m.shape}")
    info = {"islands_dropped": 0, "island_cells": 0, "cracks_filled": 0, "holes_filled": 0}
    if not m.any():
        info.update(kept_cells=0, footprint_cells=0)
        return m.copy(), m.copy(), info
    lab, n = ndimage.label(m, structure=np.ones((3, 3), bool))
    sizes = np.bincount(lab.ravel())[1:]
    keep = sizes >= int(min_island)
    keep[np.argmax(sizes)] = True
    kept = np.r_[False, keep][lab]
    info["islands_dropped"] = int((~keep).sum())
    info["island_cells"] = int(sizes[~keep].sum())
    fp = kept.copy()
    pad = np.pad(kept, 1, mode="wrap" if periodic == "v" else "constant")
    if periodic == "v":
        pad[0], pad[-1] = False, False
    sandwich = (pad[1:-1, :-2] & pad[1:-1, 2:]) | (pad[:-2, 1:-1] & pad[2:, 1:-1])
    cracks = sandwich & ~kept
    fp |= cracks
    info["cracks_filled"] = int(cracks.sum())
    filled = ndimage.binary_fill_holes(fp)
    info["holes_filled"] = int(filled.sum() - fp.sum())
    # cracks a few cells wide that open onto the exterior (scanner stripes): a morphological closing
    # with a radius-2 disc, on a padded copy so the grid border does not erode
    disc = np.add.outer(np.arange(-2, 3) ** 2, np.arange(-2, 3) ** 2) <= 4
    closed = ndimage.binary_fill_holes(ndimage.binary_closing(np.pad(filled, 3), structure=disc)[3:-3, 3:-3]
                                       | filled)
    info["cracks_filled"] += int((closed & ~filled).sum())
    filled = closed
    info.update(kept_cells=int(kept.sum()), footprint_cells=int(filled.sum()))
    return filled, kept, info

# SPDX-License-Identifier: GPL-3.0-or-later
"""grid=camera: range maps whose vertices lie on a camera (pixel) lattice, from the camera or from the
mesh's own edges (see :mod:`fairspline.scan`)."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .shared import _bin, _canonical_axes, _face_normal_sum, _finish, _orient, _pca, _phase, _unique_edges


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
    if not (
        np.all(np.isfinite(pos))
        and np.all(np.isfinite(rot))
        and np.isfinite(focal)
        and focal > 0
        and np.all(px > 0)
        and np.all(np.isfinite(center))
    ):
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


def _integrate_edges(n, edges, steps_int):
    """Integer lattice index of every vertex by summing edge steps along a BFS tree.

    Returns (idx (n,2) int, comp (n,) label).  Each connected piece is relative to its own root."""
    from scipy.sparse import csgraph, csr_matrix

    ncomp, comp = csgraph.connected_components(
        csr_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)), directed=False
    )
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


def _pinhole_lattice(v, idx, seed, tol=0.25, min_fraction=0.99):
    """Re-derive every vertex's lattice index from a pinhole model fitted to the scan itself.

    A range map's vertex ``X`` lies on the ray of pixel ``(i, j)``, so ``(i, j)`` is a projective
    function of ``X``: ``i = a_0 . [x, 1] / (1 + c . x)``, ``j = a_1 . [x, 1] / (1 + c . x)`` with ``x``
    the normalised coordinates (the camera's 3 x 4 projection matrix, up to the lattice's integer
    relabelling).  It is fitted by linear least squares (the algebraic error, as in the direct linear
    transform) on the ``seed`` vertices whose current index it explains, then every vertex is rounded
    onto it; two passes.  An affine (orthographic) lattice is the case ``c = 0``, and the least-norm
    solution copes with a planar scan.

    Whether the starting indices came from the camera or were integrated along the mesh edges, the
    result depends only on the vertices once most seed indices are right, which is what makes the
    lattice (and so the fit) the same whether a door hands over the PLY camera or not.  Returns the
    refined (n, 2) indices and the worst rounding residual of the fitted vertices, or None when the
    model explains fewer than ``min_fraction`` of the vertices to within ``tol`` (a lattice that is not
    a projection, e.g. a line scanner's cylindrical one: the caller keeps its own indices).
    """
    n = len(v)
    c0 = v.mean(axis=0)
    x = (v - c0) / max(float(np.sqrt(((v - c0) ** 2).sum(axis=1).mean())), 1e-300)
    xh = np.c_[x, np.ones(n)]
    cur = idx.astype(np.float64)
    sel = np.asarray(seed, bool).copy()
    for _ in range(3):
        pick = np.flatnonzero(sel)
        pick = pick[np.linspace(0, len(pick) - 1, min(len(pick), 20000)).astype(np.int64)]
        if len(pick) < 12:
            return None
        t0 = cur[pick].mean(axis=0)
        t = cur[pick] - t0
        z = np.zeros((len(pick), 4))
        A = np.block([[xh[pick], z, -t[:, :1] * x[pick]], [z, xh[pick], -t[:, 1:] * x[pick]]])
        sol = np.linalg.lstsq(A.T @ A, A.T @ np.r_[t[:, 0], t[:, 1]], rcond=1e-12)[0]  # 11 unknowns
        den = 1.0 + x @ sol[8:]
        if np.any(den <= 1e-6):  # the fitted centre of projection lies among the points: not a range map
            return None
        frac = np.stack([xh @ sol[:4], xh @ sol[4:8]], axis=1) / den[:, None] + t0
        new = np.round(frac)
        res = np.abs(frac - new).max(axis=1)
        if np.mean(res < tol) < min_fraction:
            return None
        cur = new
        sel = res < tol
    return cur.astype(np.int64), float(np.percentile(res, 99))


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
                "organised point list)"
            )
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
        from scipy.spatial import cKDTree  # here only: scipy.spatial is slow to import

        _, nb = cKDTree(q).query(q, k=5)
        edges = np.stack([np.repeat(np.arange(n), 4), nb[:, 1:].ravel()], axis=1)
        edges = edges[edges[:, 1] < n]
    frame = _lattice_frame(q, edges)
    if frame is None:
        raise FairsplineError("grid=camera: the mesh edges show no lattice directions (too few edges); use grid=plane")
    axes, steps, fit = frame[:3]
    info.update(lattice_step=tuple(float(s) for s in steps), lattice_edge_fraction=fit)
    if fit < 0.75:
        raise FairsplineError(
            f"grid=camera: only {100 * fit:.0f}% of the mesh edges are steps of a pixel lattice, so this is "
            "not a range map; use grid=plane for a single-sheet scan or grid=cylinder for a 360 degree scan"
        )
    frac = np.stack([q @ axes[0] / steps[0], q @ axes[1] / steps[1]], axis=1)
    # Both sources of the lattice end in the same pinhole model (:func:`_pinhole_lattice`) and the same
    # labelling rule (:func:`_canonical_axes`), so the cells do not depend on whether the camera came
    # with the scan (the pymeshlab door has none).  The polynomial maps are the fallback for lattices
    # that are not a projection.
    if proj is not None or faces is None:
        dn = (depth - depth.mean()) / max(depth.std(), 1e-12)
        feats = np.column_stack([np.ones(n), q, dn, q * dn[:, None], q * q, q[:, :1] * q[:, 1:]])
        frac = frac - [_phase(frac[:, 0]), _phase(frac[:, 1])]
        idx = np.round(frac)
        for _ in range(2):  # refine the map from (pixel, depth) to lattice index, then re-round
            good = np.all(np.abs(frac - idx) < 0.3, axis=1)
            coef = _lsq(feats[good], idx[good])
            frac = feats @ coef
            idx = np.round(frac)
        idx = idx.astype(np.int64)
        pin = _pinhole_lattice(v, idx, np.ones(n, bool))
    else:
        k, good = frame[3], frame[4]
        local, comp = _integrate_edges(n, edges[good], k[good].astype(np.int64))
        bad = np.any(local[edges[good, 1]] - local[edges[good, 0]] != k[good], axis=1)
        info["inconsistent_edges"] = int(bad.sum())
        main = np.argmax(np.bincount(comp))
        sel = comp == main
        pin = _pinhole_lattice(v, local, sel)  # the largest piece's indices are integrated, the rest follow
        if pin is None:  # separate pieces placed by a cubic map of (plane position, depth) fitted on it
            feats = _poly3(np.column_stack([q, depth]))
            frac = feats @ _lsq(feats[sel], local[sel].astype(float))
            off = np.stack(
                [_median_by_group(np.round(frac[:, j] - local[:, j]).astype(np.int64), comp) for j in range(2)], axis=1
            )
            off[sel] = 0
            idx = local + off
    if pin is not None:
        idx, p99 = pin
        info["lattice_model"] = "pinhole"
    else:
        info["lattice_model"] = "polynomial"
        p99 = float(np.percentile(np.abs(frac - idx).max(axis=1), 99))
    info["lattice_residual_p99"] = p99
    idx = _canonical_axes(v, idx)
    shape = idx.max(axis=0) + 1
    grid, occ, vc, coll = _bin(v, idx, shape)
    info["collisions"] = coll
    info["spacing"] = (
        float(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2)[occ[:, 1:] & occ[:, :-1]]))
        if (occ[:, 1:] & occ[:, :-1]).any()
        else 0.0
    )
    if faces is not None:
        ref = _face_normal_sum(v, faces[:: max(1, len(faces) // 40000)]).sum(axis=0)
    else:
        ref = np.asarray(camera.get("position", camera.get("view_point")), float).reshape(3) - c
    grid, occ, vc, flipped = _orient(grid, occ, vc, ref)
    info["v_reversed"] = flipped
    return _finish(v, grid, occ, vc, "camera", info, min_island)

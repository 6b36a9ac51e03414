# SPDX-License-Identifier: GPL-3.0-or-later
"""Closing holes with fair B-spline patches while every measured vertex stays where it is.

:func:`run_fill` is the filter ``meshing_close_holes_fair_bspline`` (``fairspline fill``): a triangle
mesh in, the same mesh plus one patch per hole out.  For each hole (boundary loop):

1. the rim and ``rings`` rings of faces around it (:func:`fairspline.core.meshtopo.vertex_rings`);
2. a local plane in which they are a height field, resampled on a square grid, the cells inside the
   rim unknown (:func:`fairspline.scan.hole.hole_grid`); where there is none (a fold, a tight tube), the
   rings mapped onto a disc (:func:`fairspline.scan.hole.disc_grid`) and x, y, z resampled over it;
3. the fair masked interpolation of that grid (:func:`fairspline.core.surfaces.interpolate_surface`):
   the cells in the hole are the additional data points minimising the energy, so the patch meets the
   rings with continuous tangent and curvature;
4. the patch tessellated inside the rim at the rim's edge length — a constrained Delaunay
   triangulation of the projected rim and a lattice of points inside it
   (:mod:`fairspline.core.triangulate`), the points lifted onto the spline — and stitched to the rim
   vertices themselves, each rim edge getting the one face it lacked, turned the other way.

:func:`fill_scan` is the surface filter's ``mode="fill"`` for scans: the scan's own faces and measured
vertices are kept, and the footprint's unmeasured cells (holes, cracks, stripes) are filled from the
fair interpolation of the scan grid, one window around each gap.

Like :mod:`fairspline.app.pipeline`, nothing here reads or writes files.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..core.colour import colorize, saturated_fraction
from ..core.curvature import surface_curvature
from ..core.energies import CURVATURE_VARIATION, check_weights
from ..core.errors import FairsplineError, FairsplineWarning
from ..core.hole_fairing import faired_patch, is_planar
from ..core.intersect import triangles_cross
from ..core.meshtopo import (
    boundary_loops,
    faces_within,
    median,
    mesh_topology,
    simple_loops,
    sorted_setdiff,
    vertex_adjacency,
    vertex_rings,
)
from ..core.tessellate import lattice_fill
from ..core.triangulate import lattice_points, triangulate_polygon
from ..scan.hole import OpenHole, disc_grid, hole_grid
from . import catalogue as filters
from .fields import CURVATURE_FIELDS, curvature_field

__all__ = ["run_fill", "fill_scan", "fill_picture", "CELL", "SCAN_MARGIN"]

#: the local grid's step relative to the median edge length of the rings (0.5 to 1 give the same fills
#: within a few per cent on pymeshlab's bunny; coarser cells lose detail, finer ones cost more)
CELL = 0.75

#: measured cells on each side of a scan gap in the window that fills it
SCAN_MARGIN = 4

_GREY = np.array([200, 200, 200, 255], np.uint8)


def _progress(cb, fraction, text):
    if cb is not None:
        cb(float(fraction), text)


def _mesh(scan):
    v = np.asarray(scan["vertices"], float)
    f = scan.get("faces")
    if f is None or not len(f):
        raise FairsplineError(
            f"the input has {len(v)} vertices and no faces (a point cloud); closing holes needs "
            "a triangle mesh — reconstruct a surface first (e.g. MeshLab's Screened Poisson, "
            "or `fairspline surface` for a scan)"
        )
    f = np.asarray(f, np.int64)
    if not np.all(np.isfinite(v[_used(f, len(v))])):
        raise FairsplineError("faces use vertices with NaN or infinite coordinates; remove those vertices first")
    return v, f


def _used(F, n):
    """The vertices the faces use, in order: np.unique(F) without its hash table (a tenth of the time)."""
    mark = np.zeros(n, bool)
    mark[F.ravel()] = True
    return np.flatnonzero(mark)


def _check_topology(topo):
    if len(topo.nonmanifold_edges):
        a, b = (int(x) for x in topo.nonmanifold_edges[0])
        raise FairsplineError(
            f"the mesh has {len(topo.nonmanifold_edges)} non-manifold edge(s) (shared by more "
            f"than two faces, e.g. vertices {a}-{b}), so its holes are not well defined; repair "
            "them first (pymeshlab: ms.meshing_repair_non_manifold_edges(); MeshLab: Filters > "
            "Cleaning and Repairing > Repair non Manifold Edges)"
        )
    if len(topo.misoriented_edges):
        a, b = (int(x) for x in topo.misoriented_edges[0])
        raise FairsplineError(
            f"the faces are not consistently oriented ({len(topo.misoriented_edges)} edge(s) "
            f"used twice the same way, e.g. {a}-{b}), so a patch cannot be oriented; re-orient "
            "them first (pymeshlab: ms.meshing_re_orient_faces_coherently())"
        )


def _diameter(points, cap=2000):
    """Largest distance between two of the points (on at most ``cap`` of them, evenly spaced)."""
    p = points[np.linspace(0, len(points) - 1, min(len(points), cap)).astype(int)]
    best = 0.0
    for k in range(0, len(p), 256):
        d = np.linalg.norm(p[k : k + 256, None] - p[None], axis=-1)
        best = max(best, float(d.max()))
    return best


def _graph_curvature(fit, u, v, du, dv):
    """Exact curvature of the height field (x, y, h) at parameters (u, v); ``du``, ``dv`` = the change
    of x and y per unit parameter along u and v."""
    S = fit.surface
    d = {k: S.ev(u, v, *k)[:, 0] for k in ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))}
    z = np.zeros_like(u)
    ru = np.stack([np.full_like(u, du), z, d[1, 0]], 1)
    rv = np.stack([z, np.full_like(u, dv), d[0, 1]], 1)
    return surface_curvature(
        ru, rv, np.stack([z, z, d[2, 0]], 1), np.stack([z, z, d[1, 1]], 1), np.stack([z, z, d[0, 2]], 1)
    )


def _cell_params(params, n):
    """(offset, slope): the fit's parameters as an affine map of the cell index (unit knots, no ADP)."""
    t = np.asarray(params, float)
    slope = (t[-1] - t[0]) / max(n - 1, 1)
    if t.size != n or not np.allclose(t, t[0] + slope * np.arange(n), atol=1e-9 * max(1.0, abs(t[-1]))):
        raise RuntimeError("the engine's parameters of a hole grid are not uniform (adp=False)")
    return float(t[0]), float(slope)


def _fit_patch(grid, mask, opts):
    """The fair interpolation of a patch's grid at its known cells (no inserted rows or columns): dense
    numpy for the small grids of hole patches (:func:`fairspline.core.patch_fit.interpolate_patch`), so
    that a fill imports no scipy; the engine's solver where the dense path does not apply."""
    from ..core.patch_fit import interpolate_patch  # here: flat and small holes never need a fit

    return interpolate_patch(grid, mask, **opts)


def _patch(V, F, loop, adjacency, p, n_next):
    """One hole's patch: new vertices, faces (indexing the mesh, new vertices from ``n_next``), info."""
    t0 = time.perf_counter()
    dist = vertex_rings(F, len(V), loop, p["rings"], adjacency)
    ring_index = faces_within(F, dist)
    ring_faces = F[ring_index]
    if not len(ring_faces):
        raise OpenHole("no faces around the hole (it bounds a lone strip of faces)")
    e = V[ring_faces[:, [1, 2, 0]]] - V[ring_faces]
    edge = median(np.linalg.norm(e, axis=2))
    hg = hole_grid(V, loop, ring_faces, np.flatnonzero(dist > 0), CELL * edge)
    t1 = time.perf_counter()
    fit = _fit_patch(hg.heights, hg.mask, filters.fit_options(p))
    t2 = time.perf_counter()
    rim = hg.rim
    spacing = float(np.mean(np.linalg.norm(np.roll(rim, -1, axis=0) - rim, axis=1))) / p["resolution"]
    pts = lattice_points(rim, spacing)
    tri = triangulate_polygon(rim, pts)
    cells = hg.to_cells(pts)
    (u0, su), (v0, sv) = (_cell_params(fit.parameters[k], hg.mask.shape[k]) for k in (0, 1))
    u, v = u0 + su * cells[:, 0], v0 + sv * cells[:, 1]
    h = fit.surface.ev(u, v)[:, 0]
    new = hg.to_world(np.c_[pts, h])
    m = len(loop)
    index = np.r_[np.asarray(loop, np.int64), n_next + np.arange(len(pts))]
    faces = index[tri]
    # the curvature only colours the patch: not computed when no colouring is asked for (the default)
    want = p["curvature"] != "none" and len(pts)
    curv = _graph_curvature(fit, u, v, hg.cell / su, hg.cell / sv) if want else None
    # the patch runs counter-clockwise seen from n, the faces around it too: every rim edge a -> b of
    # the loop appears as b -> a in the patch (checked, since a wrong patch would make the mesh non-orientable)
    he = (
        set(zip(faces[:, 0].tolist(), faces[:, 1].tolist()))
        | set(zip(faces[:, 1].tolist(), faces[:, 2].tolist()))
        | set(zip(faces[:, 2].tolist(), faces[:, 0].tolist()))
    )
    if not all((int(loop[(k + 1) % m]), int(loop[k])) in he for k in range(m)):
        raise RuntimeError("a patch does not run its rim the opposite way to the faces around it")
    local = np.where(faces >= n_next, faces - n_next + len(V), faces)  # into [V, new]
    _check_clear(V, F, ring_index, np.concatenate([V, new])[local])
    info = {
        "rim_edges": m,
        "grid": list(hg.mask.shape),
        "sampled_cells": int(hg.mask.sum()),
        "unknown_cells": int((~hg.mask).sum()),
        "steepest_face_deg": float(np.degrees(np.arccos(hg.min_cos))),
        "patch_vertices": int(len(pts)),
        "patch_faces": int(len(faces)),
        "seconds": {"grid": t1 - t0, "fit": t2 - t1, "tessellate": time.perf_counter() - t2},
    }
    return new, faces, curv, info


def _disc_patch(V, F, loop, adjacency, p, n_next):
    """One hole's patch over its disc domain (:func:`fairspline.scan.hole.disc_grid`): the fair
    interpolation of the ring faces' points x(u, v), y(u, v), z(u, v) as one tensor-product spline, the
    cells inside the rim's image the additional data points; the lattice points inside the rim's image
    mapped through it.  Same returns as :func:`_patch`."""
    t0 = time.perf_counter()
    dist = vertex_rings(F, len(V), loop, p["rings"], adjacency)
    ring_index = faces_within(F, dist)
    if not len(ring_index):
        raise OpenHole("no faces around the hole (it bounds a lone strip of faces)")
    # the hole's stand-in in the map: the faired triangulation (minimum variation of curvature), so that
    # its image has the hole's size and shape (a fan to the rim's centroid squeezes the rings into a thin
    # band, and the thin plate's stand-in gave patches farther from the truth on bunny and bone)
    near = faces_within(F, vertex_rings(F, len(V), loop, 3, adjacency))
    cap = faired_patch(V, loop, F[near], order=3, density=0.5, iterations=2, domain="circle")
    dg = disc_grid(V, loop, F[ring_index], CELL, cap=(cap.points, cap.faces))
    t1 = time.perf_counter()
    # x, y, z over a domain that is no plane of the surface: the third-order energy without stretching
    # (the thin plate, or any stretching, flattened the patches over curved rings: 1.56x CGAL's error on
    # two of the bunny's hole sets against 1.10x)
    opts = dict(filters.fit_options(p), energy=CURVATURE_VARIATION, alpha=0.0, beta=1.0)
    fit = _fit_patch(dg.points, dg.mask, opts)
    t2 = time.perf_counter()
    rim = dg.rim
    spacing = float(np.mean(np.linalg.norm(np.roll(rim, -1, axis=0) - rim, axis=1))) / p["resolution"]
    pts = lattice_points(rim, spacing)
    tri = np.asarray(triangulate_polygon(rim, pts), np.int64)
    cells = dg.to_cells(pts)
    (u0, su), (v0, sv) = (_cell_params(fit.parameters[k], dg.mask.shape[k]) for k in (0, 1))
    u, v = u0 + su * cells[:, 0], v0 + sv * cells[:, 1]
    S = fit.surface
    new = S.ev(u, v) if len(pts) else np.zeros((0, 3))
    m = len(loop)
    index = np.r_[np.asarray(loop, np.int64), n_next + np.arange(len(pts))]
    faces = index[tri]
    local = np.where(faces >= n_next, faces - n_next + len(V), faces)
    T = np.concatenate([V, new])[local]
    # a fold of the spline over its domain: a patch face turned against the spline's normal r_u x r_v
    c = np.concatenate([rim, pts])[tri].mean(1)
    cc = dg.to_cells(c)
    cu, cv = u0 + su * cc[:, 0], v0 + sv * cc[:, 1]
    nrm = np.cross(S.ev(cu, cv, 1, 0), S.ev(cu, cv, 0, 1))
    fn = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    # (the ring faces' images run counter-clockwise, so do those of a patch oriented like them)
    if not ((fn * nrm).sum(1) > 0).all():
        raise OpenHole("the patch over the disc domain folds over itself")
    he = set(zip(faces[:, 0].tolist(), faces[:, 1].tolist())) | set(zip(faces[:, 1].tolist(), faces[:, 2].tolist()))
    he |= set(zip(faces[:, 2].tolist(), faces[:, 0].tolist()))
    if not all((int(loop[(k + 1) % m]), int(loop[k])) in he for k in range(m)):
        raise RuntimeError("a disc patch does not run its rim the opposite way to the faces around it")
    _check_clear(V, F, ring_index, T)
    d = {k: S.ev(u, v, *k) for k in ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))} if len(pts) else None
    curv = surface_curvature(d[1, 0], d[0, 1], d[2, 0], d[1, 1], d[0, 2]) if d else None
    info = {
        "rim_edges": m,
        "grid": list(dg.mask.shape),
        "sampled_cells": int(dg.mask.sum()),
        "unknown_cells": int((~dg.mask).sum()),
        "patch_vertices": int(len(pts)),
        "patch_faces": int(len(faces)),
        "seconds": {"grid": t1 - t0, "fit": t2 - t1, "tessellate": time.perf_counter() - t2},
    }
    return new, faces, curv, info


def _close(V, F, loop, adjacency, p, n_next, diag):
    """One hole closed: flat where the rim and its first ring are planar, else the fair spline patch
    over a local plane, else (where no height-field domain exists) the fair spline over the rings' disc
    domain, else (no annulus of rings, a fold, a cut through the surface) the refined, faired
    triangulation."""
    t0 = time.perf_counter()
    ring1 = sorted_setdiff(np.concatenate([_nbrs(adjacency, v) for v in loop]), loop)
    tol = 1e-10 * diag
    if is_planar(V[loop], tol) and (not len(ring1) or is_planar(np.r_[V[loop], V[ring1]], tol)):
        return _faired(V, F, loop, adjacency, p, n_next, 1, "flat", t0)
    # the spline with the given rings (retrying with fewer, tried on the bench's bone holes, gave
    # patches twice as far from the truth as the faired triangulation)
    try:
        nv, nf, c, info = _patch(V, F, loop, adjacency, p, n_next)
    except OpenHole as e:
        if "bounds the surface" in str(e):  # an open surface's outer border: no hole
            raise
        why = str(e)
    else:
        info.update(method="spline", rings=int(p["rings"]))
        return nv, nf, c, info
    # a hole too small for a vertex inside (a triangle, a narrow quad): the rim's own triangulation is the
    # patch, with no surface to fit and no solver to load
    try:
        small = _faired(V, F, loop, adjacency, p, n_next, 3, "faired", t0, why=why)
    except OpenHole:
        small = None
    if small is not None and small[3]["patch_vertices"] == 0:
        return small
    # no height field: the spline over the disc domain, which exists for any annulus of rings; where the
    # rings are none (another hole or a handle in them), the spline folds or cuts through the surface,
    # the faired triangulation
    try:
        nv, nf, c, info = _disc_patch(V, F, loop, adjacency, p, n_next)
    except FairsplineError as e:  # OpenHole, or a singular system of the stand-in or the fit
        why = f"{why}; disc domain: {e}"
    else:
        info.update(method="disc", rings=int(p["rings"]), spline_refused=why)
        return nv, nf, c, info
    # no height field over a plane (a fold, a tube, a coarse ring), or a spline patch through the
    # surface: triangulate and fair, continuing the curvature (order 3); where that patch would cut
    # through the surface, a stiffer one (the thin plate, then the membrane through the rim) may not
    for order in (3, 2, 1):
        try:
            return _faired(V, F, loop, adjacency, p, n_next, order, "faired", t0, why=why)
        except OpenHole:
            pass
    # every patch would cut through the surface nearby (a coarse mesh, a spike through the hole): the
    # membrane closes it all the same, and the hole's record and the summary say that it crosses
    return _faired(V, F, loop, adjacency, p, n_next, 1, "faired", t0, why=why, check=False)


def _nbrs(adjacency, v):
    return adjacency.indices[adjacency.indptr[v] : adjacency.indptr[v + 1]]


def _faired(V, F, loop, adjacency, p, n_next, order, method, t0, why=None, check=True):
    """The hole closed by :func:`fairspline.core.hole_fairing.faired_patch` (``order`` 1: a membrane
    through the rim, for flat holes; 3: minimum variation of curvature, two rings fixed)."""
    rim = V[loop]
    edge = float(np.mean(np.linalg.norm(np.roll(rim, -1, axis=0) - rim, axis=1)))
    near = faces_within(F, vertex_rings(F, len(V), loop, max(order, 2), adjacency))
    # a flat hole is laid out in its plane; where the spline found no height field, the projection is
    # squashed or folded, and the rim laid on a circle by arc length gave the closer patches (bunny, cow)
    domain = "auto" if method == "flat" else "circle"
    fp = faired_patch(V, loop, F[near], order=order, density=p["resolution"], domain=domain)
    index = np.r_[np.asarray(loop, np.int64), n_next + np.arange(len(fp.points))]
    faces = index[fp.faces]
    local = np.r_[np.asarray(loop, np.int64), len(V) + np.arange(len(fp.points))][fp.faces]
    crossing = _check_clear(V, F, near, np.concatenate([V, fp.points])[local], refuse=check)
    nan = np.full(len(fp.points), np.nan)
    curv = {k: nan for k in ("gaussian", "mean", "k1", "k2")}  # no spline: no curvature to colour
    info = {
        "method": method,
        "fairing_order": order,
        "rim_edges": int(len(loop)),
        "rim_edge_length": edge,
        "domain": fp.domain,
        "patch_vertices": int(len(fp.points)),
        "patch_faces": int(len(faces)),
        "seconds": {"fair": time.perf_counter() - t0},
    }
    if why is not None:
        info["spline_refused"] = why
    if crossing:
        info["crosses_faces"] = crossing
    return fp.points, faces, curv, info


def _check_clear(V, F, ring_index, tris, refuse=True):
    """Refuse a patch that cuts through the mesh beyond its rings (a fold of the surface nearby, an
    ear hanging over the hole): it would make the mesh self-intersect.  With ``refuse=False``, return
    how many patch faces cross."""
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    # the faces whose bounding box meets the patch's: a face is beyond it where all three of its
    # vertices lie beyond one of the box's six sides (one bit per side; no gather of every face's corners)
    side = ((V > hi) * np.array([1, 2, 4], np.uint8) + (V < lo) * np.array([8, 16, 32], np.uint8)).sum(
        1, dtype=np.uint8
    )
    near = (side[F[:, 0]] & side[F[:, 1]] & side[F[:, 2]]) == 0
    near[ring_index] = False
    if not near.any():
        return 0
    hit = triangles_cross(tris, V[F[near]])
    if hit.any() and refuse:
        raise OpenHole(
            f"the patch would cut through the surface beyond the rings ({int(hit.sum())} patch faces "
            "cross other faces of the mesh); give more rings or close it by hand"
        )
    return int(hit.sum())


def run_fill(scan, progress=None, **params):
    """The filter ``meshing_close_holes_fair_bspline``: every hole of a mesh closed by a fair patch.

    Parameters
    ----------
    scan : dict with ``vertices`` (n, 3) and ``faces`` (k, 3) (as :func:`fairspline.io.read_scan` gives).
    progress : optional callback (fraction, text).
    **params : the catalogue's parameters of :data:`fairspline.app.catalogue.FILL`.

    Returns
    -------
    dict with ``layers`` (one: the input's vertices unmoved and in order, then the patch vertices; its
    faces, then the patch faces) and ``measures``: holes_found, holes_closed, holes_left_open,
    left_open (hole, rim_edges, size, reason for each), holes (per hole, with the ``method`` that
    closed it: flat, spline, disc or faired), methods (how many each closed), holes_crossing (holes whose
    patch cuts through the surface nearby: no patch avoided it), patch_vertices, patch_faces, vertices,
    faces, timings, summary, and a note when the mesh has no holes; and ``open_rims`` (the rim points
    of each hole left open, for the picture, :func:`fill_picture`).

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, section "Fair B-spline surfaces": the spline (17) interpolates the sampled cells (18), and
    the cells inside a hole are additional data points chosen, as in (19)-(20), to minimise the energy
    (by default the thin-plate functional, which the engine offers beside the paper's (16)); the patch
    is that spline, sampled.
    """
    p = filters.check_params(filters.FILL, params)
    t0 = time.perf_counter()
    V, F = _mesh(scan)
    topo = mesh_topology(F, len(V))
    _check_topology(topo)
    check_weights(p["alpha"], p["beta"])  # before the holes: one bad weight would fail every one
    used = _used(F, len(V))
    diag = float(np.linalg.norm(V[used].max(0) - V[used].min(0)))
    times = {"topology": time.perf_counter() - t0, "patches": 0.0}
    holes, new_v, new_f, new_id, curv = [], [], [], [], []
    adjacency = vertex_adjacency(F, len(V)) if topo.loops else None
    n_next = len(V)
    # a rim that touches itself at a vertex bounds one hole on each side of the pinch
    rims = [piece for loop in topo.loops for piece in simple_loops(loop)]
    for k, loop in enumerate(rims):
        _progress(progress, 0.05 + 0.9 * k / len(rims), f"hole {k + 1} of {len(rims)}")
        size = _diameter(V[loop])
        rec = {
            "hole": k,
            "rim_edges": int(len(loop)),
            "size": size,
            "size_percent": 100.0 * size / diag if diag > 0 else 0.0,
        }
        reason = None
        if p["max_hole_edges"] and len(loop) > p["max_hole_edges"]:
            reason = f"larger than max_hole_edges ({len(loop)} > {p['max_hole_edges']} edges)"
        elif p["max_hole_size"] and rec["size_percent"] > p["max_hole_size"]:
            reason = (
                f"larger than max_hole_size ({rec['size_percent']:.3g}% > {p['max_hole_size']:g}% of the "
                f"bounding-box diagonal)"
            )
        if reason is None:
            t1 = time.perf_counter()
            try:
                nv, nf, c, info = _close(V, F, loop, adjacency, p, n_next, diag)
            except FairsplineError as e:  # what neither the spline patch nor the faired triangulation could do
                reason = str(e)
            else:
                rec.update(info, status="closed")
                new_v.append(nv)
                new_f.append(nf)
                new_id.append((np.full(len(nv), k + 1), np.full(len(nf), k + 1)))
                curv.append(c)
                n_next += len(nv)
            times["patches"] += time.perf_counter() - t1
        if reason is not None:
            rec.update(status="open", reason=reason)
        holes.append(rec)
    layer = _fill_layer(V, F, new_v, new_f, new_id, curv, p)
    closed = [h for h in holes if h["status"] == "closed"]
    left = [{k: h[k] for k in ("hole", "rim_edges", "size", "reason")} for h in holes if h["status"] == "open"]
    times["total"] = time.perf_counter() - t0
    measures = {
        "holes_found": len(holes),
        "holes_closed": len(closed),
        "holes_left_open": len(left),
        "left_open": left,
        "holes": holes,
        "patch_vertices": int(layer["vertices"].shape[0] - len(V)),
        "filled_samples": int(layer["vertices"].shape[0] - len(V)),
        "patch_faces": int(layer["faces"].shape[0] - len(F)),
        "vertices": int(layer["vertices"].shape[0]),
        "faces": int(layer["faces"].shape[0]),
        "timings": times,
        "curvature": p["curvature"],
        "curvature_range": layer.pop("_range", None),
    }
    if not holes:  # not an error: a batch of meshes may hold closed ones (the doors show it as a notice)
        measures["note"] = "the mesh has no holes (no boundary edges); the new layer is a copy of it"
        warnings.warn(measures["note"], FairsplineWarning, stacklevel=2)
    measures["summary"] = f"closed {len(closed)} of {len(holes)} hole(s) with {measures['patch_faces']} patch faces" + (
        f", {len(left)} left open (hole {left[0]['hole']}: {left[0]['reason']})" if left else ""
    )
    measures["methods"] = {m: sum(h.get("method") == m for h in closed) for m in ("flat", "spline", "disc", "faired")}
    crossing = [h["hole"] for h in closed if h.get("crosses_faces")]
    measures["holes_crossing"] = crossing
    if crossing:
        measures["summary"] += (
            f"; {len(crossing)} patch(es) cut through the surface nearby (hole {crossing[0]}: no patch avoids it)"
        )
    _progress(progress, 1.0, "done")
    return {
        "layers": [layer],
        "measures": measures,
        "open_rims": [V[r] for r, h in zip(rims, holes) if h["status"] == "open"],
    }


#: the fill picture's face colours: the mesh, and the patches by how they were made
PICTURE_COLOURS = {
    "mesh": (205, 205, 205, 255),
    "spline": (245, 150, 60, 255),
    "disc": (200, 90, 200, 255),
    "faired": (60, 160, 230, 255),
    "flat": (90, 200, 120, 255),
}


def fill_picture(result):
    """What the fill filter's PNG shows: the mesh grey, each patch coloured by how it was made (spline
    orange, spline over a disc domain purple, faired triangulation blue, flat green) and the rims of the
    holes left open in red.

    Parameters
    ----------
    result : dict, as :func:`run_fill` returns it.

    Returns
    -------
    dict for :func:`fairspline.io.render.render_meshes`, with ``view`` (its view direction: towards
    the holes, or None) to pass on.
    """
    layer, m = result["layers"][0], result["measures"]
    method = {h["hole"] + 1: h.get("method", "spline") for h in m["holes"] if h["status"] == "closed"}
    hole = np.asarray(layer["face_quality"], np.int64)
    col = np.tile(np.array(PICTURE_COLOURS["mesh"], np.uint8), (len(hole), 1))
    for k, how in method.items():
        col[hole == k] = PICTURE_COLOURS[how]
    names = {"spline": "orange", "disc": "purple", "faired": "blue", "flat": "green"}
    counts = ", ".join(f"{n} {how} ({names[how]})" for how, n in m.get("methods", {}).items() if n)
    title = f"{m['summary']}\npatches: {counts or 'none'}" + (
        f"; red: the {m['holes_left_open']} left open" if m["holes_left_open"] else ""
    )
    # look at the mesh from the side of its holes (closed and open), where there is one
    V = np.asarray(layer["vertices"], float)
    spots = [V[layer["faces"][hole == k]].mean((0, 1)) for k in method]
    spots += [r.mean(0) for r in result.get("open_rims", ())]
    centre = V[np.unique(layer["faces"])].mean(0)
    toward = np.mean(spots, axis=0) - centre if spots else np.zeros(3)
    far = np.linalg.norm(toward) > 1e-9 * np.ptp(V, axis=0).max()
    return dict(
        vertices=layer["vertices"],
        faces=layer["faces"],
        face_colors=col,
        loops=result.get("open_rims", ()),
        title=title,
        view=-toward / np.linalg.norm(toward) if far else None,
    )


def _fill_layer(V, F, new_v, new_f, new_id, curv, p):
    """The input mesh plus the patches, with the patch marks and (optionally) the curvature colours."""
    nv = sum(len(x) for x in new_v)
    verts = np.concatenate([V] + new_v) if nv else V.copy()
    faces = np.concatenate([F] + new_f) if new_f else F.copy()
    vid = np.concatenate([np.zeros(len(V))] + [a for a, _ in new_id]) if new_id else np.zeros(len(V))
    fid = np.concatenate([np.zeros(len(F))] + [b for _, b in new_id]) if new_id else np.zeros(len(F))
    layer = {
        "name": "closed_holes_fair_bspline",
        "vertices": verts,
        "faces": faces,
        "face_quality": fid,
        "attributes": {"fill_patch": vid},
    }
    if p["select_patch"]:
        layer["face_selection"] = fid > 0
    field = p["curvature"]
    if field != "none":
        vals = np.full(len(verts), np.nan)
        if nv:
            c = {k: np.concatenate([x[k] for x in curv if x is not None]) for k in ("gaussian", "mean", "k1", "k2")}
            vals[len(V) :] = curvature_field(c, field)
            for k, a in c.items():
                layer["attributes"][f"curvature_{k}"] = np.r_[np.zeros(len(V)), a]
        rgba, rng = colorize(vals, p["percentile"], signed=CURVATURE_FIELDS[field].signed)
        rgba[: len(V)] = _GREY
        layer["vertex_colors"], layer["vertex_quality"] = rgba, np.nan_to_num(vals)
        layer["_range"] = list(rng)
    return layer


def fill_scan(scan, sg, footprint, p, times, progress=None, cut=None):
    """The surface filter's ``mode="fill"``: the scan kept as it is, its holes and cracks patched.

    Every measured vertex (floating islands aside, which the grid drops) keeps its position and its
    faces.  Each connected gap of the footprint (``footprint & ~sg.mask``: holes, cracks, scanner
    stripes) is filled from the fair interpolation of a window of the grid around it, ``SCAN_MARGIN``
    measured cells wider than the gap: the window's measured cells are interpolated exactly, the gap's
    cells are the additional data points minimising the energy.  Each gap cell becomes a vertex on that
    spline, and the lattice quads of the footprint get the triangles they lack
    (:func:`fairspline.core.tessellate.lattice_fill`).

    Parameters
    ----------
    scan : the scan dict.  sg : its :class:`~fairspline.scan.ScanGrid`.  footprint : (nu, nv) bool.
    p : the surface filter's checked parameters.  times : the timings so far (updated).
    progress : optional callback (fraction, text).  cut : (nu - 1, nv - 1) bool, grid quads across
    occlusion steps (:func:`fairspline.scan.step_cuts`), which get no new triangles.

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points: the gap cells are the additional data points of the interpolation (17)-(20).

    Returns
    -------
    dict with ``layers`` and ``measures``, like :func:`fairspline.app.pipeline.run_surface`, plus
    ``footprint`` (the cells covered, grown where a measured vertex on a one-cell spur needed a quad)
    and ``cells`` (the grid cell of each output vertex).
    """
    from scipy import ndimage

    from ..core.surfaces import interpolate_surface

    if p["control_net_layer"]:
        raise FairsplineError(
            "mode=fill solves one window per gap, so there is no single control net; turn "
            "control_net_layer off or use mode=interpolate"
        )
    collisions = int(sg.info.get("collisions", 0))
    if collisions:
        raise FairsplineError(
            f"mode=fill keeps every measured vertex, so it needs one vertex per grid cell, but "
            f"{collisions} vertices share a cell with another (grid={sg.strategy} bins them); "
            "give a smaller cell_size, a lattice strategy (camera, order), or mode=interpolate"
        )
    t0 = time.perf_counter()
    V = np.asarray(scan["vertices"], float)
    vc = np.asarray(sg.vertex_cell)
    mask, grid = sg.mask, sg.grid
    kept = np.flatnonzero(vc[:, 0] >= 0)
    gaps = footprint & ~mask
    lab, n_gaps = ndimage.label(gaps, structure=np.ones((3, 3), bool))
    values = np.full(mask.shape + (3,), np.nan)
    curv = {k: np.full(mask.shape, np.nan) for k in ("gaussian", "mean", "k1", "k2")}
    kw = filters.fit_options(p)
    largest = (0, 0)
    for k, sl in enumerate(ndimage.find_objects(lab)):
        _progress(progress, 0.1 + 0.6 * k / max(n_gaps, 1), f"gap {k + 1} of {n_gaps}")
        win = tuple(slice(max(s.start - SCAN_MARGIN, 0), min(s.stop + SCAN_MARGIN, n)) for s, n in zip(sl, mask.shape))
        if mask[win].sum() < 4:
            raise FairsplineError(
                f"gap {k + 1} of the footprint has fewer than 4 measured cells around it; "
                f"give a larger min_island or use mode=interpolate"
            )
        fit = interpolate_surface(grid[win], mask=mask[win], **kw)
        u, v = fit.parameters
        inside = lab[win] == k + 1
        values[win][inside] = fit.surface(u, v)[inside]
        c = fit.surface.curvature(u, v)
        for name in curv:
            curv[name][win][inside] = c[name][inside]
        largest = max(largest, tuple(int(x) for x in mask[win].shape), key=lambda s: s[0] * s[1])
    times["fit"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    _progress(progress, 0.75, "stitching the patches to the scan")
    # output: the kept vertices in their order, then one vertex per gap cell
    new_cells = np.argwhere(gaps)
    out_index = np.full(len(V), -1, np.int64)
    out_index[kept] = np.arange(len(kept))
    verts = np.concatenate([V[kept], values[gaps]])
    cells = np.concatenate([vc[kept], new_cells])
    vertex_of_cell = np.full(mask.shape, -1, np.int64)
    vertex_of_cell[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    F = scan.get("faces")
    if F is not None and len(F):
        F = np.asarray(F, np.int64)
        F = out_index[F[(out_index[F] >= 0).all(axis=1)]]
    else:
        F = np.zeros((0, 3), np.int64)
    # measured vertices that no face of the scan uses (spurs one cell wide at its border) get the
    # half-quads of measured and filled cells that reach them, where there are such
    bare = np.ones(len(verts), bool)
    bare[F.ravel()] = False
    bare[len(kept) :] = False
    attach = np.zeros(mask.shape, bool)
    attach[cells[bare, 0], cells[bare, 1]] = True
    extra = lattice_fill(vertex_of_cell, cells, F, footprint & (vertex_of_cell >= 0), verts, attach=attach)
    if cut is not None and len(extra):  # each new triangle lies in the quad of its lowest corner cell
        lo = cells[extra].min(axis=1)
        extra = extra[~cut[np.minimum(lo[:, 0], cut.shape[0] - 1), np.minimum(lo[:, 1], cut.shape[1] - 1)]]
    faces = np.concatenate([F, extra])
    bare[faces.ravel()] = False
    # a boundary piece none of whose cells touches the outside of the footprint is a hole left open
    outside = ndimage.binary_dilation(~np.pad(footprint, 1), structure=np.ones((3, 3), bool))[1:-1, 1:-1]
    pieces = boundary_loops(faces, len(verts))
    inner = [c for c in pieces if not outside[cells[c, 0], cells[c, 1]].any()]
    times["tessellate"] = time.perf_counter() - t1
    n_new = len(new_cells)
    is_new = np.r_[np.zeros(len(kept)), np.ones(n_new)]
    layer = {
        "name": "fair_bspline_surface",
        "vertices": verts,
        "faces": faces,
        "face_quality": np.r_[np.zeros(len(F)), np.ones(len(extra))],
        "attributes": {"fill_patch": is_new},
    }
    fields = {k: np.r_[np.full(len(kept), np.nan), a[gaps]] for k, a in curv.items()}
    field = p["curvature"]
    if field == "none":
        colour = {"curvature": "none", "curvature_range": None, "curvature_saturated": None}
    else:
        vals = curvature_field(fields, field)
        rgba, rng = colorize(vals, p["percentile"], signed=CURVATURE_FIELDS[field].signed)
        rgba[: len(kept)] = _GREY
        layer["vertex_colors"], layer["vertex_quality"] = rgba, np.nan_to_num(vals)
        colour = {
            "curvature": field,
            "curvature_range": list(rng),
            "curvature_saturated": saturated_fraction(vals[len(kept) :], rng) if n_new else 0.0,
        }
        layer["attributes"].update({f"curvature_{k}": np.nan_to_num(a) for k, a in fields.items()})
    layers = [layer]
    if p["inserted_layer"]:
        layers.append({"name": "inserted_points", "vertices": values[gaps], "faces": None})
    times["total"] = times.get("grid", 0.0) + time.perf_counter() - t0
    measures = {
        "rms_error": 0.0,
        "tolerance": None,
        "segments": None,
        "mode": "fill",
        "energy_name": p["energy"],
        "energy": None,
        "inserted_rows": 0,
        "inserted_cols": 0,
        "filled_samples": int(n_new),
        "unknown_cells": int(n_new),
        "gaps": int(n_gaps),
        "largest_window": list(largest),
        "grid_shape": list(mask.shape),
        "grid_strategy": sg.strategy,
        "measured_cells": int(mask.sum()),
        "footprint_cells": int(footprint.sum()),
        "islands_dropped": int(sg.info.get("islands_dropped", 0)),
        "vertices_kept": int(len(kept)),
        "vertices_dropped": int(len(V) - len(kept)),
        "vertices_without_faces": int(bare.sum()),
        "patch_faces": int(len(extra)),
        "vertices": int(len(verts)),
        "faces": int(len(faces)),
        "boundary_loops": len(pieces),
        "holes_left_open": len(inner),
        "timings": times,
        **colour,
        "summary": (
            f"kept {len(kept):,} measured vertices and filled {n_gaps} gaps ({n_new:,} cells, {len(extra):,} "
            f"faces); {len(pieces)} boundary loop(s), {len(inner)} hole(s) left inside the footprint"
        ),
    }
    _progress(progress, 1.0, "done")
    return {
        "layers": layers,
        "measures": measures,
        "fit": None,
        "scan_grid": sg,
        "footprint": footprint,
        "cells": cells,
    }

"""The filters run on plain arrays: scan dict in, layers and measurements out.

Data flows one way: scan -> grid + mask -> fit -> tessellation + curvature -> colour -> layers.  Each
``run_*`` takes the dict of :func:`fairspline.io.read_scan` (``vertices``, ``faces``, ``edges``,
``camera``, ``shape``, ``heightfield``) and the filter's parameters (see :mod:`fairspline.app.catalogue`),
and returns ``{"layers": [...], "measures": {...}}``; a layer is a dict with ``name``, ``vertices``,
``faces`` or ``edges``, ``vertex_colors`` (n, 4) uint8, ``vertex_quality`` (n,), ``normals`` and
``attributes`` (name -> (n,) float).  Nothing here reads or writes files; the doors do.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.colour import colorize, saturated_fraction
from ..core.curves import approximate_curve, interpolate_curve
from ..core.errors import FairsplineError
from ..core.meshtopo import boundary_loops
from ..core.parameterize import grid_adp_counts
from ..core.step_fit import STEP_BAND, step_correction
from ..core.stripes import directional_beta
from ..core.surfaces import approximate_surface, interpolate_surface
from ..core.tessellate import grid_faces, tessellate
from ..scan import footprint as _footprint
from ..scan import grid_from_scan, step_cuts
from . import catalogue as filters
from .fields import CURVATURE_FIELDS, curvature_field
from .holes import _progress, fill_scan
from .memory import _check_memory, _memory_error, _search_cap, check_tessellation, estimate_memory

__all__ = ["run_surface", "run_curve", "run_grid", "curvature_field", "polyline"]


def _curvature(surface, u, v, progress, block=2**16):
    """``surface.curvature(u, v)`` in blocks of rows (the same numbers: a tensor-product grid's rows are
    independent), calling ``progress(fraction)`` after each."""
    rows = max(1, block // max(1, len(v)))
    parts = []
    for i in range(0, len(u), rows):
        parts.append(surface.curvature(u[i : i + rows], v))
        progress(min(1.0, (i + rows) / len(u)))
    return {k: np.concatenate([c[k] for c in parts]) for k in parts[0]}


def _check_segments(grid, mask, segments, p):
    """Refuse more segments than the grid (with its inserted rows and columns) determines, before the
    memory estimate: a huge request would otherwise read as a memory problem."""
    n = [
        int(grid_adp_counts(grid, mask, p["parameterization"], ax).sum()) + 1 if p["adp"] else grid.shape[ax]
        for ax in (0, 1)
    ]
    hi = [k - p["degree"] for k in n]
    if min(hi) >= 1 and (segments[0] > hi[0] or segments[1] > hi[1]):
        raise FairsplineError(
            f"segments {segments[0]} x {segments[1]} (segments_u={p['segments_u']}, "
            f"segments_v={p['segments_v']}): the {grid.shape[0]} x {grid.shape[1]} grid "
            f"({n[0]} x {n[1]} with inserted rows and columns) determines at most {hi[0]} x "
            f"{hi[1]} segments of degree {p['degree']}; give fewer (0 = the least meeting "
            f"the tolerance)"
        )


def _steps(sg, fp, p, mask=None):
    """The footprint minus the cells inside occlusion steps, the grid quads cut at them (None with
    ``steps="bridge"``, and for height fields: a DEM samples its cliffs, it has no occlusion) and the
    counts for the report (:func:`fairspline.scan.step_cuts`), and the lattice edges on the steps
    (:func:`fairspline.scan.step_edges`, from the same test: :func:`_each_side` reads them)."""
    if p["steps"] != "trim" or sg.strategy == "heightfield" or min(sg.mask.shape) < 2:
        return fp, None, {"steps": 0, "step_quads": 0, "step_gap_cells": 0}, None
    cut, gap, info, edges = step_cuts(sg.grid, sg.mask if mask is None else mask, edges=True)
    return fp & ~gap, cut, info, edges


def _each_side(fit, sg, fp, tess, p, mask, edges):
    """The tessellation's vertices near occlusion steps moved by :func:`fairspline.core.step_fit.step_correction`
    (each side of a step fitted by its own data; the normals there from the corrected faces), and the count
    of cells it may move.  Only for a smoothed approximation with the thin-plate energy, whose functional the
    correction repeats on the cell lattice; otherwise nothing moves."""
    from scipy import ndimage

    if p["mode"] != "approximate" or not fit.smoothing or fit.energy_name != "thin-plate":
        return 0
    on_u, on_v = edges  # the steps of the cells in ``mask``
    ends = np.zeros(fp.shape, bool)
    ends[:-1] |= on_u
    ends[1:] |= on_u
    ends[:, :-1] |= on_v
    ends[:, 1:] |= on_v
    if not ends.any():
        return 0
    band = ndimage.binary_dilation(ends, iterations=STEP_BAND) & fp
    u, v = fit.parameters
    S = np.zeros(sg.grid.shape)
    rows = np.flatnonzero(ndimage.binary_dilation(band, iterations=2).any(axis=1))  # the band and its stencils
    S[rows] = fit.surface(u[rows], v)
    weight = mask.astype(float)
    spacing = ((u[-1] - u[0]) / (len(u) - 1), (v[-1] - v[0]) / (len(v) - 1))
    ab = [(float(x), float(x)) if np.ndim(x) == 0 else tuple(map(float, x)) for x in (p["alpha"], p["beta"])]
    if fit.anisotropy is not None:  # the bending weights the fit applied (anisotropy)
        ab[1] = directional_beta(ab[1], fit.anisotropy)
    C = step_correction(sg.grid, S, weight, on_u, on_v, band, fp, fit.smoothing, spacing, *ab)
    su, sv = tess["lattice"]
    flat = np.flatnonzero(tess["keep"].ravel())
    i, j = np.divmod(flat, len(sv))
    at = (su[i], sv[j])
    shift = np.stack([ndimage.map_coordinates(C[..., d], at, order=1) for d in range(C.shape[2])], axis=1)
    moved = np.any(shift != 0, axis=1)
    tess["vertices"] = tess["vertices"] + shift
    N = _vertex_normals(tess["vertices"], tess["faces"])
    same = np.sign(np.sum(N[~moved] * tess["normals"][~moved]))  # the spline's orientation
    tess["normals"] = np.where(moved[:, None], (same or 1.0) * N, tess["normals"])
    return int(band.sum())


def _vertex_normals(v, f):
    """Area-weighted vertex normals of a triangle mesh (unit; 0 at a vertex no face uses)."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    idx = f.ravel()
    out = np.stack([np.bincount(idx, np.repeat(n[:, d], 3), minlength=len(v)) for d in range(3)], axis=1)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)


def _colour_layer(layer, field, values, percentile):
    rgba, rng = colorize(values, percentile, CURVATURE_FIELDS[field].signed)
    layer["vertex_colors"] = rgba
    layer["vertex_quality"] = np.asarray(values, float)
    return {"curvature": field, "curvature_range": list(rng), "curvature_saturated": saturated_fraction(values, rng)}


def run_surface(scan, progress=None, **params):
    """The surface filter: a fair B-spline surface over the scan's footprint, coloured by curvature.

    The scan becomes a grid and a mask (:func:`fairspline.scan.grid_from_scan`); missing cells are
    unknowns of the fit (:func:`fairspline.approximate_surface` with the least segments meeting the
    tolerance, or :func:`fairspline.interpolate_surface`); the surface is tessellated over the
    footprint (holes and cracks filled, floating islands dropped) and coloured by its exact curvature.

    Parameters
    ----------
    scan : dict
        As read by :func:`fairspline.io.read_scan` (``vertices``, ``faces``, ``camera``, ``shape``,
        ``heightfield``).
    progress : callable, optional
        ``progress(fraction, text)``, called as the stages start.
    **params
        The surface filter's catalogue parameters (:data:`fairspline.app.catalogue.SURFACE`); the
        others take their defaults.

    Returns
    -------
    dict
        ``layers`` (the surface, then the inserted points and the control net if asked for),
        ``measures`` (rms_error, segments, grid and fill counts, curvature range, timings), ``fit``
        (the :class:`SurfaceFit`) and ``scan_grid`` (the :class:`fairspline.scan.ScanGrid`).

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, section "Fair B-spline surfaces": the energy (16), the fit (17)-(20) and (24), the choice
    of additional data points along u and v, and the tolerance control of the segments L_u, L_v.
    """
    p = filters.check_params(filters.SURFACE, params)
    times = {}
    t0 = time.perf_counter()
    _progress(progress, 0.02, "resampling the scan into a parameter grid")
    sg = grid_from_scan(
        scan, strategy=p["grid"], width=p["width"], cell_size=p["cell_size"], min_island=p["min_island"]
    )
    grid, mask = sg.grid, sg.mask
    fp = sg.footprint if sg.footprint is not None else _footprint(mask, min_island=p["min_island"])[0]
    if int(mask.sum()) < 16:
        raise FairsplineError(
            f"the scan gives only {int(mask.sum())} measured grid cells; a surface needs "
            f"at least 16 — check the grid strategy (grid=plane with a smaller cell_size?)"
        )
    times["grid"] = time.perf_counter() - t0
    fp_all = fp
    fp, cut, step_info, edges = _steps(sg, fp, p)
    if p["mode"] == "fill":  # the scan's own vertices and faces kept, only the footprint's gaps patched
        return fill_scan(scan, sg, fp, p, times, progress, cut=cut)
    kw = dict(filters.fit_options(p), mask=mask)
    segments = None
    tolerance = p["tolerance"] or "auto"  # 0: the scan's noise (core.noise)
    if p["mode"] == "approximate" and (p["segments_u"] or p["segments_v"]):
        nu, nv = grid.shape[:2]
        segments = (
            p["segments_u"] or max(1, p["segments_v"] * nu // nv),
            p["segments_v"] or max(1, p["segments_u"] * nv // nu),
        )
    if segments is not None:
        _check_segments(grid, mask, segments, p)
    what = f"an {p['mode']} fit of a {grid.shape[0]} x {grid.shape[1]} grid"
    cap = None
    if p["mode"] == "approximate" and segments is None and not mask.all():
        cap = _search_cap(grid.shape[:2], p["max_memory"])
        if cap == ():  # not even 4 segments a side fit
            raise _memory_error(estimate_memory(grid.shape[:2], (4, 4), True, "approximate"), p["max_memory"], what)
    else:
        _check_memory(
            estimate_memory(grid.shape[:2], segments or grid.shape[:2], not mask.all(), p["mode"]),
            p["max_memory"],
            what,
            p["mode"],
        )
    check_tessellation(grid.shape[:2], p["resolution"], p["max_memory"])  # before the fit, not after it
    _progress(progress, 0.1, f"fitting a fair surface to a {grid.shape[0]} x {grid.shape[1]} grid")
    t1 = time.perf_counter()
    if p["mode"] == "interpolate":
        fit = interpolate_surface(grid, **kw)
    else:
        kw.update(smoothing=p["smoothing"], robust=p["robust"], anisotropy=p["anisotropy"] or "auto")
        if segments is not None:
            fit = approximate_surface(grid, segments=segments, **kw)
        else:
            fit = approximate_surface(grid, tolerance=tolerance, max_segments=cap, **kw)
    times["fit"] = time.perf_counter() - t1
    kept = sg.mask
    if cut is not None and getattr(fit, "rejected", None) is not None and len(fit.rejected):
        # the outliers the fit rejected (spikes: a jump to both neighbours) are no occlusion steps; the
        # steps again without them, else a hole opens around every spike
        kept = sg.mask.copy()
        kept[fit.rejected[:, 0], fit.rejected[:, 1]] = False
        fp, cut, step_info, edges = _steps(sg, fp_all, p, mask=kept)
    # the tessellation evaluates 3 derivative grids and the curvature 5 more: the bar moves in
    # proportion, block by block, so a fine resolution (seconds) does not look frozen
    _progress(progress, 0.75, "tessellating")
    t2 = time.perf_counter()
    tess = tessellate(
        fit.surface,
        fit.parameters,
        fp,
        p["resolution"],
        progress=lambda f: _progress(progress, 0.75 + 0.08 * f, "tessellating"),
        cut=cut,
    )
    if tess["faces"].shape[0] == 0:
        raise FairsplineError(
            "the footprint gives no faces at this resolution; give a larger resolution or a smaller min_island"
        )
    step_info["step_band_cells"] = _each_side(fit, sg, fp, tess, p, kept, edges) if cut is not None else 0
    u, v = tess["lattice_params"]
    curv = _curvature(fit.surface, u, v, lambda f: _progress(progress, 0.83 + 0.13 * f, "computing the curvature"))
    _progress(progress, 0.96, "colouring")
    keep = tess["keep"].ravel()
    fields = {k: curv[k].ravel()[keep] for k in ("gaussian", "mean", "k1", "k2")}
    times["tessellate"] = time.perf_counter() - t2
    layer = {
        "name": "fair_bspline_surface",
        "vertices": tess["vertices"],
        "faces": tess["faces"],
        "normals": tess["normals"],
        "attributes": {f"curvature_{k}": a for k, a in fields.items()},
    }
    field = p["curvature"]
    if field == "none":
        layer["vertex_quality"] = fields["mean"]
        colour = {"curvature": "none", "curvature_range": None, "curvature_saturated": None}
    else:
        colour = _colour_layer(layer, field, curvature_field(fields, field), p["percentile"])
    layers = [layer]
    if p["inserted_layer"]:
        layers.append(_inserted_layer(fit, mask, fp))
    rejected = np.zeros((0, 2), np.int64) if getattr(fit, "rejected", None) is None else fit.rejected
    if p["rejected_layer"]:
        layers.append({"name": "rejected_samples", "vertices": grid[rejected[:, 0], rejected[:, 1]], "faces": None})
    if p["control_net_layer"]:
        C = fit.surface.coefficients
        layers.append(
            {"name": "control_net", "vertices": C.reshape(-1, 3), "faces": grid_faces(np.ones(C.shape[:2], bool))}
        )
    times["total"] = time.perf_counter() - t0
    _progress(progress, 1.0, "done")
    measures = {
        "rms_error": fit.rms_error,
        "tolerance": fit.tolerance,
        "noise": fit.noise,
        "smoothing": fit.smoothing,
        "anisotropy": fit.anisotropy,
        "segments": list(fit.segments),
        "mode": p["mode"],
        "energy_name": fit.energy_name,
        "energy": fit.energy,
        "inserted_rows": int(len(fit.inserted[0])),
        "inserted_cols": int(len(fit.inserted[1])),
        "filled_samples": int((fp & ~mask).sum()),
        "unknown_cells": fit.filled,
        "rejected_samples": int(rejected.shape[0]),
        "grid_shape": list(grid.shape[:2]),
        "grid_strategy": sg.strategy,
        "measured_cells": int(mask.sum()),
        "footprint_cells": int(fp.sum()),
        "islands_dropped": int(sg.info.get("islands_dropped", 0)),
        **step_info,
        "vertices": int(tess["vertices"].shape[0]),
        "faces": int(tess["faces"].shape[0]),
        "timings": times,
        **colour,
    }
    return {"layers": layers, "measures": measures, "fit": fit, "scan_grid": sg, "footprint": fp}


def _inserted_layer(fit, mask, fp):
    """The inserted data points (the paper's squares): filled cells and inserted rows/columns on the surface."""
    (u, v), (iu, iv) = fit.parameters, fit.inserted
    pts = [
        fit.surface.ev(
            np.repeat(u, mask.shape[1])[(fp & ~mask).ravel()], np.tile(v, mask.shape[0])[(fp & ~mask).ravel()]
        )
    ]
    for a, b in ((iu, v), (u, iv)):
        if len(a) and len(b):
            pts.append(fit.surface(a, b).reshape(-1, 3))
    return {"name": "inserted_points", "vertices": np.concatenate(pts) if pts else np.zeros((0, 3)), "faces": None}


def polyline(scan, source="auto"):
    """The ordered points of the polyline the curve filter fits, and whether it is a closed loop.

    Parameters
    ----------
    scan : dict
        ``vertices`` (n, 3) and optional ``edges`` (e, 2), ``faces`` (k, 3), as read by
        :func:`fairspline.io.read_scan`.
    source : {"auto", "edges", "boundary", "vertex_order"}
        ``edges``: the longest chain of the edge layer; ``boundary``: the longest boundary loop of the
        mesh (by length), walked through its faces so that loops touching at a vertex stay apart;
        ``vertex_order``: the vertices in file order.  ``auto``: edges, else the boundary, else the
        vertex order of a point layer whose points are in polyline order (:func:`_in_polyline_order`);
        a closed mesh or a point cloud is a clear error rather than a fit of vertex order.

    Returns
    -------
    points : (m, dim) ndarray
        The polyline; a closed one ends with its first point again.
    source : str
        The source used.
    closed : bool
        True for a loop (a boundary, or an edge layer that is a cycle).
    """
    v = np.asarray(scan["vertices"], float)
    edges, faces = scan.get("edges"), scan.get("faces")
    has_edges = edges is not None and len(edges) > 0
    has_faces = faces is not None and len(faces) > 0
    if source in ("auto", "edges") and has_edges:
        chain, closed = _chain(np.asarray(edges), len(v))
        return v[np.r_[chain, chain[:1]] if closed else chain], "edges", closed
    if source == "edges":
        raise FairsplineError(
            "the mesh has no edges; use source=boundary (a mesh's boundary loop) or "
            "source=vertex_order (points in file order)"
        )
    if source in ("auto", "boundary") and has_faces:
        loops = boundary_loops(np.asarray(faces), len(v))
        if loops:
            loop = max(loops, key=lambda lp: float(np.linalg.norm(np.diff(v[np.r_[lp, lp[:1]]], axis=0), axis=1).sum()))
            return v[np.r_[loop, loop[:1]]], "boundary", True
        raise FairsplineError(
            "the mesh is closed (it has no boundary loop) and has no edges, so it holds no "
            "polyline to fit; give an edge layer (e.g. a planar section) or an open mesh, or "
            "source=vertex_order to fit the vertices in file order"
        )
    if source == "boundary":
        raise FairsplineError(
            "the layer has no faces, so it has no boundary loop; use source=edges or source=vertex_order"
        )
    if source == "auto":
        share = _in_polyline_order(v)
        if share < _ORDERED_SHARE:
            raise FairsplineError(
                f"the {len(v)} points have no edges or faces and are not in polyline order (only "
                f"{100 * share:.0f}% lie next to their nearest neighbour in the file, as a point cloud's do); give "
                "an edge layer or a mesh with a boundary, or source=vertex_order to fit them in file order anyway"
            )
    return v, "vertex_order", False


#: share of points whose nearest neighbour is the point before or after them, at least, for ``auto`` to
#: read a point layer in vertex order: about 1 on a sampled curve, noise and gaps included, and about
#: 1/2 or less on a scan's point cloud (row order) and far less in any other order
_ORDERED_SHARE = 0.8


def _in_polyline_order(v):
    """Share of the points whose nearest other point is their neighbour in file order (1 for fewer
    than 8 points, too few to tell a hand-made polyline from a cloud)."""
    from scipy.spatial import cKDTree

    p = v[np.all(np.isfinite(v), axis=1)]
    if len(p):
        p = p[np.r_[True, np.any(p[1:] != p[:-1], axis=1)]]  # repeated points: the engine drops them
    if len(p) < 8:
        return 1.0
    d, j = cKDTree(p).query(p, k=3)
    nn = np.where(d[:, 1] > 0, j[:, 1], j[:, 2])  # an exact duplicate elsewhere (a loop's end) is no neighbour
    i = np.arange(len(p))
    return float(np.mean((np.abs(nn - i) == 1) | (np.abs(nn - i) == len(p) - 1)))


def _walk(adj, start, prev=-1):
    out = [start]
    cur = start
    seen = {start}
    while True:
        nxt = [w for w in adj[cur] if w != prev and w not in seen]
        if not nxt:
            return out
        prev, cur = cur, nxt[0]
        seen.add(cur)
        out.append(cur)


def _chain(edges, n):
    """Vertex order of the longest chain in an edge set (from a degree-1 vertex if any), and whether
    it is a cycle (every vertex of degree 2 and the walk back at its start)."""
    adj = [[] for _ in range(n)]
    for a, b in edges:
        if a != b:
            adj[int(a)].append(int(b))
            adj[int(b)].append(int(a))
    deg = np.array([len(x) for x in adj])
    starts = np.flatnonzero(deg == 1)
    best = []
    for s in starts if starts.size else np.flatnonzero(deg > 0)[:1]:
        path = _walk(adj, int(s))
        if len(path) > len(best):
            best = path
    if len(best) < 2:
        raise FairsplineError("the edges do not form a polyline of two or more points")
    closed = not starts.size and len(best) > 2 and bool(np.all(deg[best] == 2)) and best[0] in adj[best[-1]]
    return np.array(best), closed


def run_curve(scan, progress=None, **params):
    """The curve filter: a fair B-spline curve through or near an ordered polyline, as an edge layer.

    The polyline is the scan's edge chain, its longest boundary loop or its vertex order
    (:func:`polyline`); the curve interpolates it with additional data points where it is sparse, or
    approximates it with the least segments meeting the tolerance.

    Parameters
    ----------
    scan : dict
        ``vertices`` and optional ``edges`` and ``faces``, as read by :func:`fairspline.io.read_scan`.
    progress : callable, optional
        ``progress(fraction, text)``.
    **params
        The curve filter's catalogue parameters (:data:`fairspline.app.catalogue.CURVE`).

    Returns
    -------
    dict
        ``layers`` (one edge layer: the sampled curve, curvature in quality and colour, curvature and
        torsion as attributes), ``measures`` (rms_error, segments, points, inserted, source, closed),
        ``fit`` (the :class:`CurveFit`) and ``points`` (the polyline).

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, section "Fair B-spline curves": the energy (1)-(5), interpolation (6)-(11), approximation
    (13)-(15) with its tolerance search, and the insertion of additional data points (Fig. 2).
    """
    p = filters.check_params(filters.CURVE, params)
    t0 = time.perf_counter()
    pts, source, closed = polyline(scan, p["source"])
    kw = filters.fit_options(p)
    kw["closed"] = closed  # a loop (given with its first point repeated, which the engine drops) has no seam
    _progress(progress, 0.1, f"fitting a fair curve to {len(pts)} points")
    if p["mode"] == "interpolate":
        fit = interpolate_curve(pts, dof=p["dof"], **kw)
    elif p["dof"] != "adp":
        raise FairsplineError(f"dof={p['dof']!r} is for mode=interpolate; give mode=interpolate or dof=adp")
    elif p["segments"]:
        fit = approximate_curve(pts, segments=p["segments"], smoothing=p["smoothing"], robust=p["robust"], **kw)
    else:  # tolerance 0: the points' noise (core.noise)
        fit = approximate_curve(
            pts, tolerance=p["tolerance"] or "auto", smoothing=p["smoothing"], robust=p["robust"], **kw
        )
    n = fit.segments * p["samples"]
    t = np.linspace(0.0, fit.segments, n, endpoint=False) if closed else np.linspace(0.0, fit.segments, n + 1)
    xyz = fit.curve(t)
    curv = fit.curve.curvature(t)
    k = np.arange(len(t))
    layer = {
        "name": "fair_bspline_curve",
        "vertices": xyz,
        "faces": None,
        "edges": np.stack([k, (k + 1) % len(t)], 1) if closed else np.stack([k[:-1], k[1:]], 1),
        "attributes": {f"curve_{k}": a for k, a in curv.items()},
        "parameters": t,
    }
    field = "curvature" if xyz.shape[1] == 2 else "curvature_abs"
    vals = curv["curvature"]
    rgba, rng = colorize(vals, p["percentile"], signed=xyz.shape[1] == 2)
    layer["vertex_colors"], layer["vertex_quality"] = rgba, vals
    measures = {
        "rms_error": fit.rms_error,
        "segments": fit.segments,
        "mode": p["mode"],
        "energy": fit.energy,
        "tolerance": fit.tolerance,
        "noise": fit.noise,
        "smoothing": fit.smoothing,
        "points": int(len(pts) - closed),
        "inserted": int(len(fit.inserted)),
        "rejected": 0 if getattr(fit, "rejected", None) is None else int(len(fit.rejected)),
        "source": source,
        "closed": closed,
        "curvature": field,
        "curvature_range": list(rng),
        "timings": {"total": time.perf_counter() - t0},
    }
    _progress(progress, 1.0, "done")
    return {"layers": [layer], "measures": measures, "fit": fit, "points": pts}


def run_grid(scan, progress=None, **params):
    """The grid filter: the scan's parameter grid as a mesh, to see how the surface filter reads a scan.

    One vertex per footprint cell: measured cells at their position with quality 1, the cells the
    surface filter fills at the nearest measured cell's position with quality 0.

    Parameters
    ----------
    scan : dict
        As read by :func:`fairspline.io.read_scan`.
    progress : callable, optional
        Accepted for the doors' sake; the grid is quick.
    **params
        The grid filter's catalogue parameters (:data:`fairspline.app.catalogue.GRID`).

    Returns
    -------
    dict
        ``layers`` (the grid mesh), ``measures`` (grid shape, strategy, measured, footprint and filled
        cells, islands dropped) and ``scan_grid``.
    """
    from scipy import ndimage

    p = filters.check_params(filters.GRID, params)
    t0 = time.perf_counter()
    sg = grid_from_scan(
        scan, strategy=p["grid"], width=p["width"], cell_size=p["cell_size"], min_island=p["min_island"]
    )
    fp = sg.footprint if sg.footprint is not None else _footprint(sg.mask, min_island=p["min_island"])[0]
    fp, cut, step_info, _ = _steps(sg, fp, p)
    # unmeasured footprint cells get the position of the nearest measured cell, flagged by quality 0
    _, (ii, jj) = ndimage.distance_transform_edt(~sg.mask, return_indices=True)
    pos = sg.grid[ii, jj]
    keep = fp | sg.mask
    faces = grid_faces(keep, cut=cut)
    new = np.full(keep.size, -1, np.int64)
    flat = np.flatnonzero(keep.ravel())
    new[flat] = np.arange(flat.size)
    quality = sg.mask.ravel()[flat].astype(float)
    rgba, _ = colorize(quality, 0.0, signed=False, value_range=(0.0, 1.0))
    layer = {
        "name": "scan_parameter_grid",
        "vertices": pos.reshape(-1, 3)[flat],
        "faces": new[faces],
        "vertex_quality": quality,
        "vertex_colors": rgba,
    }
    measures = {
        "grid_shape": list(sg.shape),
        "grid_strategy": sg.strategy,
        "measured_cells": int(sg.mask.sum()),
        "footprint_cells": int(fp.sum()),
        "filled_samples": int((fp & ~sg.mask).sum()),
        "islands_dropped": int(sg.info.get("islands_dropped", 0)),
        **step_info,
        "timings": {"total": time.perf_counter() - t0},
    }
    return {"layers": [layer], "measures": measures, "scan_grid": sg}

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

from ..core.colour import SIGNED_FIELDS, colorize, saturated_fraction
from ..core.curves import approximate_curve, interpolate_curve
from ..core.errors import FairsplineError
from ..core.parameterize import grid_adp_counts
from ..core.surfaces import approximate_surface, interpolate_surface
from ..core.tessellate import grid_faces, tessellate
from ..scan import footprint as _footprint
from ..scan import grid_from_scan
from . import catalogue as filters
from .memory import _check_memory, _memory_error, _search_cap, estimate_memory

__all__ = ["run_surface", "run_curve", "run_grid", "curvature_field"]


AUTO_TOLERANCE = 1e-3  # of the bounding-box diagonal


def _progress(cb, fraction, text):
    if cb is not None:
        cb(float(fraction), text)


def _check_segments(grid, mask, segments, p):
    """Refuse more segments than the grid (with its inserted rows and columns) determines, before the
    memory estimate: a huge request would otherwise read as a memory problem."""
    n = [int(grid_adp_counts(grid, mask, p["parameterization"], ax).sum()) + 1 if p["adp"] else grid.shape[ax]
         for ax in (0, 1)]
    hi = [k - p["degree"] for k in n]
    if min(hi) >= 1 and (segments[0] > hi[0] or segments[1] > hi[1]):
        raise FairsplineError(f"segments {segments[0]} x {segments[1]} (segments_u={p['segments_u']}, "
                              f"segments_v={p['segments_v']}): the {grid.shape[0]} x {grid.shape[1]} grid "
                              f"({n[0]} x {n[1]} with inserted rows and columns) determines at most {hi[0]} x "
                              f"{hi[1]} segments of degree {p['degree']}; give fewer (0 = the least meeting "
                              f"the tolerance)")


def curvature_field(curv, name):
    """The scalar field ``name`` from a curvature dict (mean, gaussian, k1, k2, rms, abs)."""
    if name == "rms":
        return np.sqrt(0.5 * (curv["k1"] ** 2 + curv["k2"] ** 2))
    if name == "abs":
        return np.abs(curv["k1"]) + np.abs(curv["k2"])
    return curv[name]


def _colour_layer(layer, field, values, percentile):
    signed = field in SIGNED_FIELDS
    rgba, rng = colorize(values, percentile, signed)
    layer["vertex_colors"] = rgba
    layer["vertex_quality"] = np.asarray(values, float)
    return {"curvature": field, "curvature_range": list(rng),
            "curvature_saturated": saturated_fraction(values, rng)}


def run_surface(scan, progress=None, **params):
    """The surface filter: fair B-spline surface over the scan's footprint, coloured by curvature."""
    p = filters.check_params(filters.SURFACE, params)
    times = {}
    t0 = time.perf_counter()
    _progress(progress, 0.02, "resampling the scan into a parameter grid")
    sg = grid_from_scan(scan, strategy=p["grid"], width=p["width"], cell_size=p["cell_size"],
                        min_island=p["min_island"])
    grid, mask = sg.grid, sg.mask
    fp = sg.footprint if sg.footprint is not None else _footprint(mask, min_island=p["min_island"])[0]
    if int(mask.sum()) < 16:
        raise FairsplineError(f"the scan gives only {int(mask.sum())} measured grid cells; a surface needs "
                              f"at least 16 — check the grid strategy (grid=plane with a smaller cell_size?)")
    times["grid"] = time.perf_counter() - t0
    pts = grid[mask]
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    kw = dict(mask=mask, alpha=p["alpha"], beta=p["beta"], parameterization=p["parameterization"],
              adp=p["adp"], energy=p["energy"], degree=p["degree"])
    segments = None
    tolerance = p["tolerance"] or AUTO_TOLERANCE * diag
    if p["mode"] == "approximate" and (p["segments_u"] or p["segments_v"]):
        nu, nv = grid.shape[:2]
        segments = (p["segments_u"] or max(1, p["segments_v"] * nu // nv),
                    p["segments_v"] or max(1, p["segments_u"] * nv // nu))
    if segments is not None:
        _check_segments(grid, mask, segments, p)
    what = f"an {p['mode']} fit of a {grid.shape[0]} x {grid.shape[1]} grid"
    cap = None
    if p["mode"] == "approximate" and segments is None and not mask.all():
        cap = _search_cap(grid.shape[:2], p["max_memory"])
        if cap == ():  # not even 4 segments a side fit
            raise _memory_error(estimate_memory(grid.shape[:2], (4, 4), True, "approximate"), p["max_memory"], what)
    else:
        _check_memory(estimate_memory(grid.shape[:2], segments or grid.shape[:2], not mask.all(), p["mode"]),
                      p["max_memory"], what)
    _progress(progress, 0.1, f"fitting a fair surface to a {grid.shape[0]} x {grid.shape[1]} grid")
    t1 = time.perf_counter()
    if p["mode"] == "interpolate":
        fit = interpolate_surface(grid, **kw)
    elif segments is not None:
        fit = approximate_surface(grid, segments=segments, **kw)
    else:
        fit = approximate_surface(grid, tolerance=tolerance, max_segments=cap, **kw)
    times["fit"] = time.perf_counter() - t1
    _progress(progress, 0.75, "tessellating and colouring")
    t2 = time.perf_counter()
    tess = tessellate(fit.surface, fit.parameters, fp, p["resolution"])
    if tess["faces"].shape[0] == 0:
        raise FairsplineError("the footprint gives no faces at this resolution; give a larger resolution "
                              "or a smaller min_island")
    u, v = tess["lattice_params"]
    curv = fit.surface.curvature(u, v)
    keep = tess["keep"].ravel()
    fields = {k: curv[k].ravel()[keep] for k in ("gaussian", "mean", "k1", "k2")}
    times["tessellate"] = time.perf_counter() - t2
    layer = {"name": "fair_bspline_surface", "vertices": tess["vertices"], "faces": tess["faces"],
             "normals": tess["normals"], "attributes": {f"curvature_{k}": a for k, a in fields.items()}}
    field = p["curvature"]
    if field == "none":
        layer["vertex_quality"] = fields["mean"]
        colour = {"curvature": "none", "curvature_range": None, "curvature_saturated": None}
    else:
        colour = _colour_layer(layer, field, curvature_field(fields, field), p["percentile"])
    layers = [layer]
    if p["inserted_layer"]:
        layers.append(_inserted_layer(fit, mask, fp))
    if p["control_net_layer"]:
        C = fit.surface.coefficients
        layers.append({"name": "control_net", "vertices": C.reshape(-1, 3),
                       "faces": grid_faces(np.ones(C.shape[:2], bool))})
    times["total"] = time.perf_counter() - t0
    _progress(progress, 1.0, "done")
    measures = {
        "rms_error": fit.rms_error, "tolerance": None if p["mode"] == "interpolate" or segments else tolerance,
        "segments": list(fit.segments), "mode": p["mode"], "energy_name": fit.energy_name, "energy": fit.energy,
        "inserted_rows": int(len(fit.inserted[0])), "inserted_cols": int(len(fit.inserted[1])),
        "filled_samples": int((fp & ~mask).sum()), "unknown_cells": fit.filled,
        "grid_shape": list(grid.shape[:2]), "grid_strategy": sg.strategy, "measured_cells": int(mask.sum()),
        "footprint_cells": int(fp.sum()), "islands_dropped": int(sg.info.get("islands_dropped", 0)),
        "vertices": int(tess["vertices"].shape[0]), "faces": int(tess["faces"].shape[0]),
        "timings": times, **colour,
    }
    return {"layers": layers, "measures": measures, "fit": fit, "scan_grid": sg, "footprint": fp}


def _inserted_layer(fit, mask, fp):
    """The inserted data points (the paper's squares): filled cells and inserted rows/columns on the surface."""
    (u, v), (iu, iv) = fit.parameters, fit.inserted
    pts = [fit.surface.ev(np.repeat(u, mask.shape[1])[(fp & ~mask).ravel()],
                          np.tile(v, mask.shape[0])[(fp & ~mask).ravel()])]
    for a, b in ((iu, v), (u, iv)):
        if len(a) and len(b):
            pts.append(fit.surface(a, b).reshape(-1, 3))
    return {"name": "inserted_points", "vertices": np.concatenate(pts) if pts else np.zeros((0, 3)), "faces": None}


def polyline(scan, source="auto"):
    """The ordered points of a polyline in a scan: an edge chain, the longest boundary loop, or vertex order."""
    v = np.asarray(scan["vertices"], float)
    edges, faces = scan.get("edges"), scan.get("faces")
    if source in ("auto", "edges") and edges is not None and len(edges):
        return v[_chain(np.asarray(edges), len(v))], "edges"
    if source == "edges":
        raise FairsplineError("the mesh has no edges; use source=boundary or source=vertex_order")
    if source in ("auto", "boundary") and faces is not None and len(faces):
        loop = _longest_boundary(np.asarray(faces), len(v))
        if loop is not None:
            return v[np.r_[loop, loop[:1]]], "boundary"
        if source == "boundary":
            raise FairsplineError("the mesh has no boundary loop (it is closed); use source=vertex_order")
    return v, "vertex_order"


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
    """Vertex order of the longest chain in an edge set (starting from a degree-1 vertex if any)."""
    adj = [[] for _ in range(n)]
    for a, b in edges:
        if a != b:
            adj[int(a)].append(int(b))
            adj[int(b)].append(int(a))
    deg = np.array([len(x) for x in adj])
    starts = np.flatnonzero(deg == 1)
    best = []
    for s in (starts if starts.size else np.flatnonzero(deg > 0)[:1]):
        path = _walk(adj, int(s))
        if len(path) > len(best):
            best = path
    if len(best) < 2:
        raise FairsplineError("the edges do not form a polyline of two or more points")
    return np.array(best)


def _longest_boundary(faces, n):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    border = uniq[count == 1]
    if not len(border):
        return None
    adj = {}
    for a, b in border:
        adj.setdefault(int(a), []).append(int(b))
        adj.setdefault(int(b), []).append(int(a))
    seen, best = set(), None
    for s in adj:
        if s in seen:
            continue
        loop = _walk(adj, s)
        seen.update(loop)
        if best is None or len(loop) > len(best):
            best = loop
    return np.array(best)


def run_curve(scan, progress=None, **params):
    """The curve filter: a fair B-spline curve through or near an ordered polyline, as an edge layer."""
    p = filters.check_params(filters.CURVE, params)
    t0 = time.perf_counter()
    pts, source = polyline(scan, p["source"])
    kw = dict(alpha=p["alpha"], beta=p["beta"], parameterization=p["parameterization"], adp=p["adp"],
              degree=p["degree"])
    _progress(progress, 0.1, f"fitting a fair curve to {len(pts)} points")
    tolerance = None
    if p["mode"] == "interpolate":
        fit = interpolate_curve(pts, **kw)
    elif p["segments"]:
        fit = approximate_curve(pts, segments=p["segments"], **kw)
    else:
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
        tolerance = p["tolerance"] or AUTO_TOLERANCE * diag
        fit = approximate_curve(pts, tolerance=tolerance, **kw)
    t = np.linspace(0.0, fit.segments, fit.segments * p["samples"] + 1)
    xyz = fit.curve(t)
    curv = fit.curve.curvature(t)
    layer = {"name": "fair_bspline_curve", "vertices": xyz, "faces": None,
             "edges": np.stack([np.arange(len(t) - 1), np.arange(1, len(t))], 1),
             "attributes": {f"curve_{k}": a for k, a in curv.items()}, "parameters": t}
    field = "curvature" if xyz.shape[1] == 2 else "curvature_abs"
    vals = curv["curvature"]
    rgba, rng = colorize(vals, p["percentile"], signed=xyz.shape[1] == 2)
    layer["vertex_colors"], layer["vertex_quality"] = rgba, vals
    measures = {"rms_error": fit.rms_error, "tolerance": tolerance, "segments": fit.segments, "mode": p["mode"],
                "energy": fit.energy,
                "points": int(len(pts)), "inserted": int(len(fit.inserted)), "source": source,
                "curvature": field, "curvature_range": list(rng),
                "timings": {"total": time.perf_counter() - t0}}
    _progress(progress, 1.0, "done")
    return {"layers": [layer], "measures": measures, "fit": fit, "points": pts}


def run_grid(scan, progress=None, **params):
    """The grid filter: the scan's parameter grid as a mesh, measured cells with quality 1, filled ones 0."""
    from scipy import ndimage
    p = filters.check_params(filters.GRID, params)
    t0 = time.perf_counter()
    sg = grid_from_scan(scan, strategy=p["grid"], width=p["width"], cell_size=p["cell_size"],
                        min_island=p["min_island"])
    fp = sg.footprint if sg.footprint is not None else _footprint(sg.mask, min_island=p["min_island"])[0]
    # unmeasured footprint cells get the position of the nearest measured cell, flagged by quality 0
    _, (ii, jj) = ndimage.distance_transform_edt(~sg.mask, return_indices=True)
    pos = sg.grid[ii, jj]
    keep = fp | sg.mask
    faces = grid_faces(keep)
    new = np.full(keep.size, -1, np.int64)
    flat = np.flatnonzero(keep.ravel())
    new[flat] = np.arange(flat.size)
    quality = sg.mask.ravel()[flat].astype(float)
    rgba, _ = colorize(quality, 0.0, signed=False, value_range=(0.0, 1.0))
    layer = {"name": "scan_parameter_grid", "vertices": pos.reshape(-1, 3)[flat], "faces": new[faces],
             "vertex_quality": quality, "vertex_colors": rgba}
    measures = {"grid_shape": list(sg.shape), "grid_strategy": sg.strategy, "measured_cells": int(sg.mask.sum()),
                "footprint_cells": int(fp.sum()), "filled_samples": int((fp & ~sg.mask).sum()),
                "islands_dropped": int(sg.info.get("islands_dropped", 0)),
                "timings": {"total": time.perf_counter() - t0}}
    return {"layers": [layer], "measures": measures, "scan_grid": sg}

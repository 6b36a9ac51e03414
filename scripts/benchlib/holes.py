# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 3. holes."""

from __future__ import annotations

import time
import warnings

import numpy as np

import fairspline as fs

from .common import fmt_mb, fmt_t, quiet, rms, table
from .face import scan_to_surface
from .tolerance import height_truth


# ------------------------------------------------------------------------------------------------
# 3. holes
# ------------------------------------------------------------------------------------------------
def hole_mask(shape, fraction, kind, seed, margin=0.08):
    """True = measured. Interior holes (a margin free of holes) reaching ``fraction`` of the cells."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    nu, nv = shape
    I, J = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    inner = (I >= margin * nu) & (I < (1 - margin) * nu) & (J >= margin * nv) & (J < (1 - margin) * nv)
    miss = np.zeros(shape, bool)
    target = fraction * nu * nv
    if kind == "discs":
        r0 = 0.04 * min(nu, nv)
        while miss.sum() < target:
            c = rng.uniform([margin * nu + r0, margin * nv + r0], [(1 - margin) * nu - r0, (1 - margin) * nv - r0])
            r = r0 * rng.uniform(0.6, 1.4)
            miss |= (I - c[0]) ** 2 + (J - c[1]) ** 2 <= r * r
    else:  # blobs: thresholded smooth random field, the threshold set to give the fraction
        f = ndimage.gaussian_filter(rng.standard_normal(shape), 0.03 * min(nu, nv))
        f[~inner] = -np.inf
        thr = np.quantile(f[inner], 1 - fraction / inner.mean())
        miss = f > thr
    miss &= inner
    return ~miss


def sheet(n):
    x = np.linspace(0, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    return np.dstack([X, Y, 0.3 * np.sin(3 * X + 0.5) * np.cos(2 * Y) + 0.2 * np.cos(4 * X * Y + 1)])


def dem(quick):
    """The Jacksboro fault DEM that matplotlib ships (USGS, 3 arc-second cells), x, y, z in metres."""
    import matplotlib.cbook as cbook

    d = cbook.get_sample_data("jacksboro_fault_dem.npz")
    z = np.asarray(d["elevation"], float)
    step = 4 if not quick else 10
    z = z[::step, ::step]
    cell = 92.6 * step  # ~3 arc-seconds in metres (latitude direction; the same for both, as a grid)
    I, J = np.meshgrid(np.arange(z.shape[0]) * cell, np.arange(z.shape[1]) * cell, indexing="ij")
    return np.dstack([I, J, z]), (
        f"matplotlib's `jacksboro_fault_dem.npz` (USGS DEM, 344 x 403), every {step}th "
        f"sample: {z.shape[0]} x {z.shape[1]}, x, y in m (92.6 m per original cell), "
        "z elevation in m"
    )


def grid_mesh(mask):
    """Triangles of the grid cells whose three corners are measured (two per quad)."""
    nu, nv = mask.shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    k = mask.ravel()
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return tri[k[tri].all(axis=1)]


def meshlab_fill(G, mask, T):
    """MeshLab: grid mesh of the known samples, close holes, Taubin smoothing; error = distance from the
    truth points in the holes to the closed mesh (pymeshlab's Hausdorff filter, sampling those points)."""
    import pymeshlab

    faces = grid_mesh(mask)
    V = G.reshape(-1, 3)
    used = np.unique(faces)
    remap = np.full(V.shape[0], -1)
    remap[used] = np.arange(used.size)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V[used], remap[faces]))
    perim = 2 * (mask.shape[0] + mask.shape[1])
    t0 = time.perf_counter()
    ms.meshing_close_holes(maxholesize=int(perim - 8), newfaceselected=False)
    ms.apply_coord_taubin_smoothing()
    t = time.perf_counter() - t0
    closed = ms.current_mesh()
    loops = len(fs.core.meshtopo.boundary_loops(closed.face_matrix()))
    d = scan_to_surface(T[~mask], closed.vertex_matrix(), closed.face_matrix())
    return rms(d), t, loops


def bench_holes(ctx):
    from scipy.interpolate import griddata

    import fairspline.core.meshtopo  # noqa: F401
    from fairspline.app import catalogue as filters

    a_def = float(filters.SURFACE.defaults()["alpha"])
    datasets = [
        (
            "smooth sheet",
            sheet(80 if not ctx.quick else 40),
            f"`0.3 sin(3x+0.5) cos(2y) + 0.2 cos(4xy+1)` on [0,1]², {80 if not ctx.quick else 40}² samples",
        )
    ]
    D, ddesc = dem(ctx.quick)
    datasets.append(("real DEM", D, ddesc))
    fracs = (0.05, 0.10, 0.30) if not ctx.quick else (0.10,)
    methods = [
        (f"fairspline paper α={a_def:g}", dict(energy="paper", alpha=a_def)),
        ("fairspline paper α=1", dict(energy="paper", alpha=1.0)),
        (f"fairspline thin-plate α={a_def:g}", dict(energy="thin-plate", alpha=a_def)),
        ("fairspline thin-plate α=1", dict(energy="thin-plate", alpha=1.0)),
    ]
    rows = []
    ctx.hole_times = []
    for dname, T, _ in datasets:
        scale = float(np.ptp(T[..., 2]))
        for kind in ("discs", "blobs"):
            for frac in fracs:
                mask = hole_mask(T.shape[:2], frac, kind, seed=int(frac * 100))
                G = T.copy()
                G[~mask] = np.nan
                errs, times = {}, {}
                for name, kw in methods:
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        fit = fs.interpolate_surface(G, mask=mask, adp=False, **kw)
                    times[name] = time.perf_counter() - t0
                    W = fit.surface(*fit.parameters)
                    errs[name] = rms(W[~mask][:, 2] - T[~mask][:, 2])
                for meth in ("cubic", "linear"):
                    t0 = time.perf_counter()
                    z = griddata(T[mask][:, :2], T[mask][:, 2], T[~mask][:, :2], method=meth)
                    times[f"griddata {meth}"] = time.perf_counter() - t0
                    errs[f"griddata {meth}"] = rms(np.nan_to_num(z - T[~mask][:, 2]))
                try:
                    e, t, loops = meshlab_fill(T, mask, T)
                    errs["MeshLab close holes + Taubin"], times["MeshLab close holes + Taubin"] = e, t
                    ml_note = f"{loops - 1} hole(s) left open"
                except Exception as exc:  # noqa: BLE001
                    errs["MeshLab close holes + Taubin"] = float("nan")
                    ml_note = f"failed: {exc}"
                best = min(errs, key=lambda k: errs[k] if np.isfinite(errs[k]) else np.inf)
                rows.append(
                    [dname, kind, f"{100 * frac:.0f}% ({int((~mask).sum()):,})"]
                    + [
                        f"{errs[k] / scale * 100:.3g}"
                        for k in list(dict(methods))
                        + ["griddata cubic", "griddata linear", "MeshLab close holes + Taubin"]
                    ]
                    + [best.replace("fairspline ", ""), ml_note]
                )
                ctx.hole_times.append((dname, kind, frac, times))
    names = [k for k, _ in methods] + ["griddata cubic", "griddata linear", "MeshLab close holes + Taubin"]
    # the 1000^2 with 10 % in blobs, approximation at (100, 100)
    n = 1000 if not ctx.quick else 120
    s = (100, 100) if not ctx.quick else (20, 20)
    x = np.linspace(0, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    Tb = height_truth(X, Y)
    Gb = np.dstack([X, Y, Tb + 0.01 * np.random.default_rng(9).standard_normal(Tb.shape)])
    mb_ = hole_mask((n, n), 0.10, "blobs", seed=10)
    Gb[~mb_] = np.nan
    t, k, mem, fb = ctx.measure(quiet(lambda: fs.approximate_surface(Gb, mask=mb_, segments=s, adp=False)))
    Wb = fb.surface(*fb.parameters)
    fill = rms(Wb[~mb_][:, 2] - Tb[~mb_])
    ctx.target(
        f"10% holes (blobs) on {n}² <= 2 s (approximate_surface, {s[0]} x {s[1]} segments, adp=False, the defaults)",
        t <= 2.0,
        f"{fmt_t(t)} (median of {k}), peak {fmt_mb(mem)}, fill RMS vs truth {fill:.4f} (noise σ 0.01)",
    )
    # a 90² sheet with one hole, interpolated (the library's defaults) against griddata cubic, side by side
    S = sheet(90 if not ctx.quick else 40)
    I, J = np.meshgrid(np.linspace(0, 1, S.shape[0]), np.linspace(0, 1, S.shape[1]), indexing="ij")
    one = (I - 0.5) ** 2 + (J - 0.45) ** 2 > 0.15**2
    Sh = S.copy()
    Sh[~one] = np.nan
    t_fs, k1, _, f1 = ctx.measure(lambda: fs.interpolate_surface(Sh, mask=one))
    t_gd, k2, _, _ = ctx.measure(lambda: griddata(S[one][:, :2], S[one][:, 2], S[~one][:, :2], method="cubic"))
    e1 = rms(f1.surface(*f1.parameters)[~one][:, 2] - S[~one][:, 2]) / float(np.ptp(S[..., 2])) * 100
    ctx.target(
        f"{S.shape[0]}² sheet with one hole ({int((~one).sum())} cells), interpolated, <= griddata cubic's time",
        t_fs <= t_gd,
        f"{fmt_t(t_fs)} vs {fmt_t(t_gd)}: {t_fs / t_gd:.2f}x (fill RMS {e1:.2g} % of the height range)",
    )
    ctx.section(
        "3. Holes: discs and blobs of missing samples",
        [
            "Data: " + "; ".join(f"**{d}**: {desc}" for d, _, desc in datasets) + ". A real DEM is reachable: "
            "matplotlib (PyPI) ships one in its sample data, so the 'real terrain' is that, not face000.",
            "Holes are interior (an 8 % border margin is kept): `discs` are random discs of radius 2.4–5.6 % "
            "of the grid until the share is reached; `blobs` are a thresholded smooth random field. "
            "fairspline: `interpolate_surface(grid, mask=, adp=False, energy=, alpha=)` (β = 1), error = "
            "height of the surface at the hole cells' parameters against the truth. griddata: Delaunay "
            "of the known (x, y). MeshLab: the known samples as a grid triangulation, "
            "`meshing_close_holes(maxholesize=perimeter−8)` then `apply_coord_taubin_smoothing()` (defaults), "
            "error = distance from the true hole points to the closed mesh (`get_hausdorff_distance`, "
            "sampling those points); Taubin also moves the known vertices. The surface filter's default α is "
            f"{a_def:g} (`filters.SURFACE.defaults()`). Figures: RMS fill error in % of the data's height range.",
            table(["data", "holes", "missing"] + names + ["best", "MeshLab"], rows),
            "Seconds per fill (the same fills):",
            table(
                ["data", "holes", "missing"] + names,
                [
                    [d, k, f"{100 * f:.0f}%"] + [f"{tt.get(nm, float('nan')):.2f}" for nm in names]
                    for d, k, f, tt in ctx.hole_times
                ],
            ),
        ],
    )

# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 8. against the tools users pick instead: DEMs and curves."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
import warnings

import numpy as np

import fairspline as fs

from .common import fmt_t, rms, table


# ------------------------------------------------------------------------------------------------
# 8. against the tools users pick instead: DEMs and curves
# ------------------------------------------------------------------------------------------------
def dem_sample(name):
    """A DEM matplotlib ships: elevation (m) and the cell size (m) along rows and columns, from its
    geographic spacing (111.2 km per degree of latitude, times cos(latitude) along a parallel)."""
    import matplotlib.cbook as cbook

    d = cbook.get_sample_data(name)
    if "topo" in d:
        z, lat, lon = np.asarray(d["topo"], float), np.asarray(d["latitude"]), np.asarray(d["longitude"])
        dlat, dlon, mid = abs(float(lat[1] - lat[0])), abs(float(lon[1] - lon[0])), float(lat.mean())
    else:
        z = np.asarray(d["elevation"], float)
        dlat, dlon, mid = float(d["dy"]), float(d["dx"]), 0.5 * float(d["ymin"] + d["ymax"])
    deg = 111_195.0
    return z, (dlat * deg, dlon * deg * np.cos(np.radians(mid)))


def disc_holes(shape, seed, n=5, radius=(4, 8)):
    """True = measured: ``n`` disjoint interior discs of radius uniform in ``radius`` cells."""
    rng = np.random.default_rng(seed)
    nu, nv = shape
    I, J = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    miss = np.zeros(shape, bool)
    k = 0
    while k < n:
        r = rng.uniform(*radius)
        c = rng.uniform([r + 3, r + 3], [nu - r - 4, nv - r - 4])
        d2 = (I - c[0]) ** 2 + (J - c[1]) ** 2
        if (miss & (d2 <= (r + 3) ** 2)).any():
            continue
        miss |= d2 <= r * r
        k += 1
    return ~miss


def _best_of(fn, reps):
    best, out = np.inf, None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def gmt_surface_fill(z, mask, tension, reps, tmp):
    """`gmt surface -T<tension>` on the measured cells (binary xyz, the lattice as x = column, y = row, -I1),
    timed as a whole process; the grid read back with grd2xyz (not timed)."""
    nu, nv = z.shape
    I, J = np.nonzero(mask)
    src, out = os.path.join(tmp, "in.b"), os.path.join(tmp, "out.nc")
    np.column_stack([J, I, z[mask]]).astype("<f8").tofile(src)
    cmd = ["gmt", "surface", src, "-bi3d", f"-R0/{nv - 1}/0/{nu - 1}", "-I1", f"-T{tension}", "-G" + out]
    t, _ = _best_of(lambda: subprocess.run(cmd, check=True, capture_output=True, cwd=tmp), reps)
    raw = subprocess.run(["gmt", "grd2xyz", out, "-ZBLd"], check=True, capture_output=True).stdout
    return t, np.frombuffer(raw, "<f8").reshape(nu, nv)


def gdal_fill(z, mask, reps, tmp):
    """`gdal_fillnodata.py -md 100` (inverse-distance weighting, then smoothing) on a GeoTIFF of the
    measured cells, timed as a whole process."""
    nu, nv = z.shape
    asc, tif, out, raw = (os.path.join(tmp, f) for f in ("in.asc", "in.tif", "out.tif", "o.raw"))
    with open(asc, "w") as fh:
        fh.write(f"ncols {nv}\nnrows {nu}\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -99999\n")
        np.savetxt(fh, np.where(mask, z, -99999.0)[::-1], fmt="%.6f")
    subprocess.run(["gdal_translate", "-q", "-ot", "Float64", asc, tif], check=True)

    def run():
        if os.path.exists(out):
            os.remove(out)
        subprocess.run(["gdal_fillnodata.py", "-q", "-md", "100", tif, out], check=True, capture_output=True)

    t, _ = _best_of(run, reps)
    subprocess.run(["gdal_translate", "-q", "-of", "ENVI", out, raw], check=True)
    return t, np.fromfile(raw, "<f8").reshape(nu, nv)[::-1]


def rbf_ring_fill(z, mask, ring=4):
    """A thin-plate RBF (scipy RBFInterpolator) on the ``ring`` measured cells around each hole."""
    from scipy import ndimage
    from scipy.interpolate import RBFInterpolator

    lab, n = ndimage.label(~mask)
    Z = z.copy()
    for k in range(1, n + 1):
        h = lab == k
        rim = ndimage.binary_dilation(h, iterations=ring) & mask
        Z[h] = RBFInterpolator(np.argwhere(rim).astype(float), z[rim], kernel="thin_plate_spline")(
            np.argwhere(h).astype(float)
        )
    return Z


def bench_dems(ctx):
    from scipy import ndimage
    from scipy.interpolate import griddata
    from threadpoolctl import threadpool_limits

    reps = max(ctx.reps, 3)
    seeds = (1, 2, 3, 4, 5) if not ctx.quick else (1,)
    have_gmt, have_gdal = shutil.which("gmt") is not None, shutil.which("gdal_fillnodata.py") is not None
    notes = []
    if not have_gmt:
        notes.append("GMT is not installed (`apt-get install gmt`): its columns are skipped.")
    if not have_gdal:
        notes.append("GDAL is not installed (`apt-get install gdal-bin python3-gdal`): its column is skipped.")
    tmp = tempfile.mkdtemp(prefix="fairspline-dems-")
    sections, targets = [], {}
    for name in ("topobathy.npz", "jacksboro_fault_dem.npz"):
        z, (cu, cv) = dem_sample(name)
        I, J = np.meshgrid(np.arange(z.shape[0]) * cu, np.arange(z.shape[1]) * cv, indexing="ij")
        rows = []
        wins = 0
        for seed in seeds:
            mask = disc_holes(z.shape, seed)
            G = np.dstack([I, J, np.where(mask, z, np.nan)])
            h = ~mask
            err = lambda Z: rms(Z[h] - z[h])  # noqa: B023
            cells = {}

            def ours(**kw):
                with threadpool_limits(limits=1, user_api="blas"), warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fit = fs.interpolate_surface(G, mask=mask, **kw)  # noqa: B023
                return fit

            for label, kw in (
                ("fairspline alpha='auto'", dict(alpha="auto")),
                ("fairspline defaults", {}),
                ("fairspline, one global solve", dict(local=False)),
            ):
                t, fit = _best_of(lambda: ours(**kw), reps)  # noqa: B023
                cells[label] = (t, err(fit.surface(*fit.parameters)[..., 2]), fit.alpha)
            if have_gmt:
                t, Z = gmt_surface_fill(z, mask, 0.25, reps, tmp)
                cells["GMT surface -T0.25"] = (t, err(Z), None)
            near = mask & (ndimage.distance_transform_cdt(mask, metric="chessboard") <= 16)
            for meth in ("linear", "cubic"):
                t, v = _best_of(
                    lambda: griddata(np.argwhere(near), z[near], np.argwhere(h), method=meth),  # noqa: B023
                    reps,
                )
                Z = z.copy()
                Z[h] = np.nan_to_num(v)
                cells[f"griddata {meth}"] = (t, err(Z), None)
            t, Z = _best_of(lambda: rbf_ring_fill(z, mask), reps)  # noqa: B023
            cells["RBF on a 4-cell ring"] = (t, err(Z), None)
            if have_gdal:
                t, Z = gdal_fill(z, mask, reps, tmp)
                cells["GDAL FillNodata"] = (t, err(Z), None)
            ours_t, ours_e, a = cells["fairspline alpha='auto'"]
            if have_gmt:
                gt, ge, _ = cells["GMT surface -T0.25"]
                wins += ours_t <= gt and ours_e <= ge
            rows.append(
                [f"{seed} ({int(h.sum())} cells)"]
                + [f"{fmt_t(t)} / {e:.1f}" for t, e, _ in cells.values()]
                + [f"{a[0]:g}" if a else "—"]
            )
        head = ["hole set (seed)"] + list(cells) + ["alpha chosen"]
        sections.append(
            f"**{name}** ({z.shape[0]} x {z.shape[1]} cells of {cu:.0f} x {cv:.0f} m, elevation {z.min():.0f} "
            f"to {z.max():.0f} m): time / "
            "fill RMS on the hole cells (m)\n\n" + table(head, rows)
        )
        targets[name] = (wins, len(seeds))
    shutil.rmtree(tmp, ignore_errors=True)
    curve_rows, curve_ratio = bench_noisy_curve(ctx)
    for name, (w, n) in targets.items():
        if have_gmt:
            ctx.target(
                f"{name} with 5 disc holes: fill time <= GMT surface's whole process and fill RMS <= GMT's (-T0.25)",
                w >= 3,
                f"{w} of {n} hole sets (fairspline alpha='auto', in-process, one BLAS thread)",
            )
    ctx.target(
        "400-point noisy curve at tolerance='auto' <= 3x splprep's time at the matched s",
        curve_ratio <= 3,
        f"{curve_ratio:.1f}x",
    )
    ctx.section(
        "9. Against the tools users pick instead: DEMs and curves",
        [
            "DEMs: matplotlib's sample data (`topobathy.npz`: 2 arc-minute cells, topography and bathymetry; "
            "`jacksboro_fault_dem.npz`: USGS, 3 arc-second cells), at full resolution, rows and columns as the "
            "grid (x, y in metres from the geographic spacing, z = elevation; the energy is on the cells' "
            "lattice). Holes: 5 disjoint interior discs of radius "
            "4-8 cells per hole set (`disc_holes` in scripts/bench). Fill RMS: the filled heights against the "
            "true ones at the hole cells. Time: best of "
            f"{reps}. fairspline: `interpolate_surface(grid, mask=)` in-process, BLAS on one thread (as the job "
            "runner runs every filter); `alpha='auto'` chooses the thin-plate tension from the holes' rims "
            "(`fairspline.core.hole_windows.choose_alpha`), the defaults are alpha = 0.01, and `local=False` "
            "is the one global solve the library used before each hole got its own window. "
            "GMT (Debian's gmt 6.4): `gmt surface -T0.25 -I1` on the measured cells as binary xyz, a whole "
            "process. GDAL (Debian's 3.6): `gdal_fillnodata.py -md 100` on a GeoTIFF, a whole process. "
            "griddata: SciPy on the (row, column) of the measured cells within 16 cells of a hole (Delaunay "
            "interpolation is local; on all of jacksboro's 138,000 cells one call takes a minute). "
            "RBF: SciPy's thin-plate RBFInterpolator "
            "fitted on the 4 measured cells around each hole.",
            *notes,
            *sections,
            *curve_rows,
        ],
    )


def bench_noisy_curve(ctx):
    """A 400-point noisy arc (3 inflections, noise the point spacing) at tolerance='auto', beside splprep at
    the s that meets the same tolerance (s = m tol^2)."""
    from scipy.interpolate import splev, splprep

    m = 400
    s = np.linspace(0, 1, m)
    P0 = np.c_[s, 0.1 * np.sin(4 * np.pi * s)]
    h = float(np.median(np.linalg.norm(np.diff(P0, axis=0), axis=1)))
    rows = []
    ratios = []
    reps = max(ctx.reps, 5)
    for seed in (0, 1, 2):
        P = P0 + np.random.default_rng(seed).normal(scale=h, size=P0.shape)
        t_ours, fit = _best_of(lambda: fs.approximate_curve(P, tolerance="auto"), reps)  # noqa: B023
        tol = fit.tolerance
        t_sp, (tck, u) = _best_of(lambda: splprep(P.T, s=m * tol**2, k=3), reps)  # noqa: B023
        ours = rms(np.linalg.norm(fit.curve(fit.parameters) - P0, axis=1))
        theirs = rms(np.linalg.norm(np.array(splev(u, tck)).T - P0, axis=1))
        ratios.append(t_ours / t_sp)
        rows.append(
            [
                str(seed),
                fmt_t(t_ours),
                fmt_t(t_sp),
                f"{t_ours / t_sp:.1f}x",
                f"{ours:.5f}",
                f"{theirs:.5f}",
                f"{tol:.4g}",
            ]
        )
    return [
        "Curves: a 400-point arc `(s, 0.1 sin 4πs)` with Gaussian noise of the point spacing on both coordinates; "
        "fairspline `approximate_curve(P, tolerance='auto')` (the noise estimated from the points) against "
        "`splprep(P.T, s=m tol², k=3)` at the tolerance fairspline met. RMS truth: the fitted points against the "
        "noise-free ones.",
        table(["seed", "fairspline", "splprep", "ratio", "RMS truth, ours", "RMS truth, splprep", "tolerance"], rows),
    ], float(np.median(ratios))

# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 12. One grid on a cluster.

A synthetic terrain of ``n x n`` cells (default 10,000^2 = 10^8) with 10 % of its cells in planted
holes (discs of radius 3 to 30 cells, so many cross the tiles' seams) is written as a ``.npy`` (NaN holes)
and as a GeoTIFF (nodata -9999).  ``fairspline surface BIG.npy -o FAIR.npy --tile 2048 --mode interpolate
--scheduler ...`` fits it on a ``dask.distributed`` cluster of local workers of at most 2 GB each, and
the filled cells are compared with the terrain's known heights; so are GDAL's ``gdal_fillnodata.py`` and
GMT's ``gmt surface`` (Debian's gdal-bin and gmt; a missing one is skipped with a note) on the same raster.

The terrain is analytic (a sum of plane waves with wavelengths from 60 to 4,000 cells and amplitudes
growing with the wavelength, plus two ridges), so the truth at every hole is known exactly.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from .common import ROOT, table

PLUGIN = os.path.join(ROOT, "plugin")
NODATA = -9999.0


# ------------------------------------------------------------------------------------------------ the terrain
def _waves(seed=12, k=40):
    rng = np.random.default_rng(seed)
    lam = np.exp(rng.uniform(np.log(60.0), np.log(4000.0), k))
    theta = rng.uniform(0, np.pi, k)
    phase = rng.uniform(0, 2 * np.pi, k)
    amp = 0.02 * lam * rng.uniform(0.5, 1.0, k)  # metres: longer waves are higher, as in real relief
    return np.cos(theta) * 2 * np.pi / lam, np.sin(theta) * 2 * np.pi / lam, phase, amp


def terrain(rows, cols, waves):
    """Heights at cells (rows[i], cols[i]) (any matching shapes)."""
    kx, ky, ph, amp = waves
    r = np.asarray(rows, float)
    c = np.asarray(cols, float)
    z = np.zeros(np.broadcast(r, c).shape)
    for a, b, p, h in zip(kx, ky, ph, amp):
        z += h * np.sin(a * c + b * r + p)
    z += 25.0 * np.exp(-((((c - 0.3 * r) / 900.0) % 7.0 - 3.5) ** 2))  # ridges across the grid
    return z


def planted_holes(n, share, seed=5):
    """(n, n) bool, True in discs of radius 3..30 cells covering ``share`` of the grid."""
    rng = np.random.default_rng(seed)
    holes = np.zeros((n, n), bool)
    target = share * n * n
    covered = 0
    while covered < target:
        batch = max(16, int((target - covered) / 1000))
        for cy, cx, r in zip(rng.integers(0, n, batch), rng.integers(0, n, batch), rng.uniform(3, 30, batch)):
            ri = int(np.ceil(r))
            y0, y1, x0, x1 = max(0, cy - ri), min(n, cy + ri + 1), max(0, cx - ri), min(n, cx + ri + 1)
            yy, xx = np.ogrid[y0:y1, x0:x1]
            holes[y0:y1, x0:x1] |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
        covered = int(holes.sum())
    return holes


def make_raster(folder, n, share=0.10, seed=12, reuse=False):
    """Write ``big.npy`` (float32, NaN holes) and ``big.tif`` (nodata -9999) of n x n cells; returns
    the paths, the hole mask and the waves (the truth)."""
    waves = _waves(seed)
    holes = planted_holes(n, share)
    npy = os.path.join(folder, "big.npy")
    tif = os.path.join(folder, "big.tif")
    if reuse and os.path.exists(npy) and os.path.exists(tif) and np.load(npy, mmap_mode="r").shape == (n, n):
        return npy, tif, holes, waves  # written by an earlier run into this folder (the same seeds)
    z = np.lib.format.open_memmap(npy, mode="w+", dtype=np.float32, shape=(n, n))
    step = max(1, (1 << 22) // n)
    cols = np.arange(n)
    for r0 in range(0, n, step):
        rows = np.arange(r0, min(n, r0 + step))
        block = terrain(rows[:, None], cols[None, :], waves).astype(np.float32)
        block[holes[rows]] = np.nan
        z[rows[0] : rows[-1] + 1] = block
    z.flush()
    tif = None
    try:
        import tifffile

        tif = os.path.join(folder, "big.tif")
        out = tifffile.memmap(
            tif,
            shape=(n, n),
            dtype=np.float32,
            photometric="minisblack",
            extratags=[
                (33550, "d", 3, (1.0, 1.0, 0.0)),
                (33922, "d", 6, (0.0, 0.0, 0.0, 0.0, float(n), 0.0)),
                (42113, "s", 0, str(int(NODATA)), True),
            ],
        )
        for r0 in range(0, n, step):
            blk = np.array(z[r0 : r0 + step])
            blk[np.isnan(blk)] = NODATA
            out[r0 : r0 + step] = blk
        out.flush()
        del out
    except ImportError:
        pass
    del z
    return npy, tif, holes, waves


def fill_error(filled, holes, waves, block=1 << 22):
    """(RMS, max) of |filled - truth| over the hole cells; ``filled`` (n, n) array_like, read by rows."""
    n = holes.shape[0]
    step = max(1, block // n)
    ss, cnt, mx = 0.0, 0, 0.0
    for r0 in range(0, n, step):
        h = holes[r0 : r0 + step]
        if not h.any():
            continue
        rr, cc = np.nonzero(h)
        got = np.asarray(filled[r0 : r0 + step], np.float64)[rr, cc]
        d = got - terrain(rr + r0, cc, waves)
        bad = ~np.isfinite(d)
        if bad.any():
            return float("inf"), float("inf")
        ss += float(d @ d)
        cnt += d.size
        mx = max(mx, float(np.abs(d).max()))
    return (ss / max(cnt, 1)) ** 0.5, mx


# ------------------------------------------------------------------------------------------------ running
def _hwm(pid):
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def run_measured(cmd, env=None, timeout=None):
    """Run ``cmd``; (seconds, peak resident MB, returncode, stderr's tail).

    The peak is the process's own VmHWM, polled every 0.2 s until it exits (its high-water mark, so only
    growth in its last 0.2 s could be missed); not its rusage, which Linux starts at the parent's resident
    set when it forks (this bench's), whatever the child then does.  ``timeout`` seconds: killed, rc -9.
    """
    with tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True, env=env)
        peak = 0.0
        while p.poll() is None:
            peak = max(peak, _hwm(p.pid))
            if timeout is not None and time.perf_counter() - t0 > timeout:
                p.kill()
                p.wait()
                return time.perf_counter() - t0, peak, -9, "timed out"
            time.sleep(0.2)
        dt = time.perf_counter() - t0
        err.seek(0)
        tail = err.read()[-2000:]
    return dt, peak, p.returncode, tail


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in [PLUGIN, env.get("PYTHONPATH", "")] if p)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def local_cluster(workers, memory="2GB"):
    """``workers`` worker processes of one thread and ``memory`` each on 127.0.0.1.  The memory limit is the
    one Dask enforces by restarting a worker at 95 % of it; the pause at 80 % is off, and glibc returns freed
    memory to the system at once (MALLOC_TRIM_THRESHOLD_), because a worker whose heap keeps freed pages stays
    above the pause line with no task running and the run stalls (seen with tiles of 2048 at 1.5 GB)."""
    import dask
    import distributed

    os.environ["MALLOC_TRIM_THRESHOLD_"] = "65536"  # the nannies' workers inherit it
    dask.config.set({"distributed.worker.memory.pause": False})
    return distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        memory_limit=memory,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
    )


def fairspline_tiled(src, out, tile, scheduler, folder):
    report = os.path.join(folder, "report-" + os.path.basename(out) + ".json")
    for p in (out, report):
        if os.path.isdir(p):
            shutil.rmtree(p)
        elif os.path.exists(p):
            os.unlink(p)
    cmd = [sys.executable, "-m", "fairspline.doors.cli", "-q", "surface", src, "-o", out, "--tile", str(tile)]
    cmd += ["--mode", "interpolate", "--report", report]
    if scheduler:
        cmd += ["--scheduler", scheduler]
    dt, peak, rc, err = run_measured(cmd, env=_env())
    if rc != 0:
        raise RuntimeError(f"fairspline surface --tile failed ({rc}): {err}")
    with open(report) as fh:
        rep = json.load(fh)
    return dt, peak, rep


def gdal_fill(tif, folder, max_distance=64):
    exe = shutil.which("gdal_fillnodata.py") or shutil.which("gdal_fillnodata")
    if exe is None or tif is None:
        return None, "gdal_fillnodata.py not found (apt-get install gdal-bin)" if exe is None else "no tifffile"
    out = os.path.join(folder, "gdal.tif")
    if os.path.exists(out):
        os.unlink(out)
    dt, peak, rc, err = run_measured([exe, "-q", "-md", str(max_distance), tif, out])
    if rc != 0:
        return None, f"gdal_fillnodata.py failed ({rc}): {err.strip()[-200:]}"
    return (dt, peak, out), ""


def gmt_surface(npy, holes, folder, tension="0", timeout=None):
    """GMT's ``surface`` (continuous-curvature splines in tension; -T0 is the minimum-curvature, thin-plate
    fit) on the measured cells of the raster, as binary xyz, onto the same 1-cell lattice."""
    exe = shutil.which("gmt")
    if exe is None:
        return None, "gmt not found (apt-get install gmt)"
    n = holes.shape[0]
    xyz = os.path.join(folder, "measured.xyz.bin")
    z = np.load(npy, mmap_mode="r")
    step = max(1, (1 << 22) // n)
    with open(xyz, "wb") as fh:
        cols = np.arange(n, dtype=np.float32)
        for r0 in range(0, n, step):
            blk = np.asarray(z[r0 : r0 + step])
            rr, cc = np.nonzero(np.isfinite(blk))
            np.stack([cols[cc], (rr + r0).astype(np.float32), blk[rr, cc]], 1).astype(np.float32).tofile(fh)
    out = os.path.join(folder, "gmt.tif")
    if os.path.exists(out):
        os.unlink(out)
    cmd = [exe, "surface", xyz, "-bi3f", f"-R0/{n - 1}/0/{n - 1}", "-I1", f"-T{tension}", f"-G{out}=gd:GTiff"]
    dt, peak, rc, err = run_measured(cmd, timeout=timeout)
    os.unlink(xyz)
    if rc == -9:
        return None, f"gmt surface did not finish within {timeout:.0f} s on the whole raster (killed)"
    if rc != 0:
        return None, f"gmt surface failed ({rc}): {err.strip()[-300:]}"
    return (dt, peak, out), ""


def _read_tif(path):
    import tifffile

    try:
        return tifffile.memmap(path, mode="r")
    except ValueError:
        return tifffile.imread(path)


def subwindow_exactness(npy, size, tile, client):
    """Max |tiled - single-domain| control points / relief on the window z[:size, :size], both fitted here:
    once whole, once in tiles of ``tile`` on ``client``'s workers (the same segments and energy)."""
    import fairspline as fs
    from fairspline.app.catalogue import SURFACE

    z = np.array(np.load(npy, mmap_mode="r")[:size, :size], np.float64)
    mask = np.isfinite(z).T
    kw = dict(parameterization="uniform", adp=False, alpha=SURFACE.param("alpha").default)  # as the CLI fits
    t0 = time.perf_counter()
    whole = fs.interpolate_surface(np.nan_to_num(z).T[..., None], mask=mask, **kw)
    t_whole = time.perf_counter() - t0
    t0 = time.perf_counter()
    tiled = fs.interpolate_surface(z.T[..., None], tile=tile, client=client, **kw)
    t_tiled = time.perf_counter() - t0
    relief = float(np.nanmax(z) - np.nanmin(z))
    diff = float(np.abs(tiled.surface.coefficients - whole.surface.coefficients).max())
    return {
        "window": [size, size],
        "holes": float(np.isnan(z).mean()),
        "max_diff": diff,
        "relief": relief,
        "relative": diff / relief,
        "seconds_whole": t_whole,
        "seconds_tiled": t_tiled,
        "tiling": getattr(tiled, "tiling", None),
    }


# ------------------------------------------------------------------------------------------------ the workload
def cluster_benchmark(
    n=10_000, tile=1024, scaling_n=2500, window=3000, workers=2, gmt_timeout=300.0, folder=None, log=None
):
    """Everything section 12 reports, as a dict (see the module docstring).  The stages run in the order
    raster, fairspline on ``workers`` workers, GDAL, the sub-window's exactness, the scaling from 1 to
    ``workers`` workers on an ``scaling_n``^2 slab, GMT (killed after ``gmt_timeout`` s); with ``log``, the
    results so far are written there (JSON) after each stage."""
    own = folder is None
    folder = folder or tempfile.mkdtemp(prefix="fairspline-cluster-")
    res = {"n": n, "tile": tile, "load_start": os.getloadavg(), "started": time.strftime("%Y-%m-%d %H:%M:%S %Z")}

    def stage(name, value):
        res[name] = value
        res["load_" + name] = os.getloadavg()
        if log:
            with open(log + ".tmp", "w") as fh:
                json.dump(res, fh, indent=1, default=str)
            os.replace(log + ".tmp", log)

    try:
        t0 = time.perf_counter()
        npy, tif, holes, waves = make_raster(folder, n, reuse=not own)
        stage("raster", {"seconds": time.perf_counter() - t0, "hole_share": float(holes.mean())})
        res["hole_share"] = float(holes.mean())
        cluster = local_cluster(workers)
        try:
            addr = cluster.scheduler_address
            out = os.path.join(folder, "fair.npy")
            dt, peak, rep = fairspline_tiled(npy, out, tile, addr, folder)
            tiling = rep["measures"].get("tiling") or {}
            stage(
                "fairspline",
                {
                    "seconds": dt,
                    "driver_peak_mb": peak,
                    "worker_peak_mb": {k: v / 2**20 for k, v in (tiling.get("peak_rss_bytes") or {}).items()},
                    "tiles_per_worker": tiling.get("workers"),
                    "overlap": tiling.get("overlap"),
                    "bound": tiling.get("bound"),
                    "memory_bound_mb": (tiling.get("memory_bound_bytes") or 0) / 2**20,
                    "fill": fill_error(np.load(out, mmap_mode="r"), holes, waves),
                    "segments": rep["measures"].get("segments"),
                    "fit_seconds": rep["measures"].get("timings", {}).get("fit"),
                },
            )
            os.unlink(out)
            g, why = gdal_fill(tif, folder)
            if g is None:
                stage("gdal", {"skipped": why})
            else:
                stage("gdal", {"seconds": g[0], "peak_mb": g[1], "fill": fill_error(_read_tif(g[2]), holes, waves)})
                os.unlink(g[2])
            from distributed import Client

            with Client(addr, set_as_default=False) as client:
                stage("exactness", subwindow_exactness(npy, min(window, n), min(tile, window // 2), client))
        finally:
            cluster.close()
        # the throughput's scaling: the same slab with 1 and 2 workers
        m = min(scaling_n, n)
        slab = os.path.join(folder, "slab.npy")
        np.save(slab, np.load(npy, mmap_mode="r")[:m, :m])
        sc = {"cells": m * m}
        for w in (1, workers):
            c = local_cluster(w)
            try:
                out = os.path.join(folder, f"slab{w}.npy")
                dt, _, rep = fairspline_tiled(slab, out, tile, c.scheduler_address, folder)
                os.unlink(out)
            finally:
                c.close()
            sc[w] = {"seconds": dt, "cells_per_s": m * m / dt}
        stage("scaling", sc)
        gm, why = gmt_surface(npy, holes, folder, timeout=gmt_timeout)
        if gm is None:
            stage("gmt", {"skipped": why})
        else:
            grid = _read_tif(gm[2])[::-1]  # GMT writes north up: row 0 is the largest y
            stage("gmt", {"seconds": gm[0], "peak_mb": gm[1], "fill": fill_error(grid, holes, waves)})
        res["load_end"] = os.getloadavg()
        return res
    finally:
        if own:
            shutil.rmtree(folder, ignore_errors=True)


def _fill(f):
    return f"{f[0]:.3g} / {f[1]:.3g}"


def render(r):
    """Section 12's paragraphs from :func:`cluster_benchmark`'s results (a stage missing from a run that
    was stopped says so)."""
    n = r["n"]
    missing = "not reached in this run"
    rows = []
    fsr = r.get("fairspline")
    if fsr:
        rows.append(
            (
                f"fairspline surface --tile {r['tile']} --mode interpolate (2 workers, 2 GB each)",
                f"{fsr['seconds']:.0f} s",
                ", ".join(f"{v:.0f}" for v in fsr["worker_peak_mb"].values())
                + f" MB per worker (driver {fsr['driver_peak_mb']:.0f} MB)",
                _fill(fsr["fill"]),
            )
        )
    for name, key in (("GDAL gdal_fillnodata.py -md 64", "gdal"), ("GMT gmt surface -T0, whole raster", "gmt")):
        p = r.get(key)
        if p is None:
            rows.append((name, missing, "", ""))
        elif "skipped" in p:
            rows.append((name, "skipped: " + p["skipped"], "", ""))
        else:
            rows.append((name, f"{p['seconds']:.0f} s", f"{p['peak_mb']:.0f} MB", _fill(p["fill"])))
    parts = [
        "`cluster_benchmark()` in scripts/benchlib/cluster.py, started "
        f"{r.get('started', '?')}: a synthetic terrain of {n:,} x {n:,} = {n * n:.3g} cells (float32; analytic, "
        f"so the truth is known at every hole) with {100 * r.get('hole_share', r['raster']['hole_share']):.2f} % of "
        "its cells in planted holes (discs of radius 3 to 30 cells, many across the tiles' seams), as .npy "
        "(NaN) and GeoTIFF (nodata -9999); 2 local Dask workers (`LocalCluster`, one thread and a 2 GB "
        "memory limit each) on 127.0.0.1.  Load average (1/5/15 min) at the start "
        + "/".join(f"{x:.1f}" for x in r["load_start"])
        + ", other sessions sharing the 2 cores: times are upper bounds.",
        table(("fit", "time", "peak memory", "fill error on the planted holes: RMS / max [m]"), rows),
    ]
    if fsr:
        parts.append(
            f"Tiling: {fsr['segments']} segments, overlap {fsr['overlap']} knot spans (seam error bound "
            f"{fsr['bound'][0]:.2g} of the relief), tiles per worker {fsr['tiles_per_worker']}; the per-worker "
            f"memory bound of the formula {fsr['memory_bound_mb']:.0f} MB.  The worker peaks are each worker "
            "process's peak resident set (VmHWM, start-up included); the driver's is the CLI process's (the "
            "mask, the hole plan and the control net)."
        )
    ex = r.get("exactness")
    parts.append(
        f"Exactness: {missing}."
        if ex is None
        else f"Exactness: the window {ex['window'][0]} x {ex['window'][1]} of the raster ({100 * ex['holes']:.1f} % "
        "holes), fitted whole (single domain) and in tiles of "
        f"{(ex.get('tiling') or {}).get('tile', ['?'])[0]} on the same 2 workers with the same energy: max "
        f"control-point difference {ex['max_diff']:.3g} m = {ex['relative']:.2g} of the relief "
        f"({ex['relief']:.3g} m); whole {ex['seconds_whole']:.0f} s, tiled {ex['seconds_tiled']:.0f} s."
    )
    sc = r.get("scaling")
    if sc is None:
        parts.append(f"Scaling from 1 to 2 workers: {missing}.")
    else:
        one, two = sc.get(1) or sc.get("1"), sc.get(2) or sc.get("2")
        parts.append(
            f"Scaling on a {sc['cells']:.3g}-cell slab of the raster (the same command): 1 worker "
            f"{one['cells_per_s']:.3g} cells/s ({one['seconds']:.0f} s), 2 workers {two['cells_per_s']:.3g} "
            f"cells/s ({two['seconds']:.0f} s): {two['cells_per_s'] / one['cells_per_s']:.2f}x."
        )
    parts.append(moonshot(r))
    parts.append("```\n" + json.dumps(r, indent=1, default=str) + "\n```")
    return parts


def moonshot(r, n=31_623, workers=16):
    """The plan on paper for 10^9 cells (``n``^2) on ``workers`` workers, from the formulas and this run."""
    fsr, ex = r.get("fairspline") or {}, r.get("exactness") or {}
    tile = r["tile"]
    k = -(-n // tile)
    peaks = list((fsr.get("worker_peak_mb") or {}).values())
    measured = f"{max(peaks):.0f} MB measured at 10^8" if peaks else "not measured in this run"
    rate = None
    if fsr.get("seconds") and fsr.get("tiles_per_worker"):
        rate = r["n"] ** 2 / fsr["seconds"] / max(1, len(fsr["tiles_per_worker"]))  # cells/s per worker, all in
    hours = f"about {n * n / (rate * workers) / 3600:.1f} h" if rate else "not estimated"
    bound = fsr.get("bound") or ["?"]
    rel = ex.get("relative")
    return (
        f"**Moonshot, 10^9 cells ({n:,}^2) on {workers} workers (a plan on paper).**  Tiles of {tile}: {k} x {k} = "
        f"{k * k} tiles, {k * k / workers:.0f} per worker.  *Memory per worker* does not grow with the grid: a "
        f"window is the tile plus the overlap ({fsr.get('overlap', '?')} spans a side), so the formula's bound is "
        f"the one of this run, {fsr.get('memory_bound_mb', float('nan')):.0f} MB ({measured}); 2 GB workers "
        "hold it with two windows queued.  *The driver* holds the mask (1 byte a cell: 1 GB) and, while the holes "
        "are planned, scipy.ndimage's labels (4 bytes a cell: 4 GB); the control net (31,625^2 x 8 bytes = 8 GB) is "
        "assembled in a memory map on disk (`surface --tile` does so above 1 GB) and the height field (float32: "
        "4 GB) is written block by block; the driver's other needs grow with the cells (this run's driver peak "
        f"{fsr.get('driver_peak_mb', float('nan')):.0f} MB at 10^8, the net included below 1 GB: ten times that, "
        "less the net, at 10^9).  The driver reads the windows "
        "and sends them (10^9 cells x 8 bytes x (1 + overlap) = about 8.5 GB over the network).  *Time*: at this "
        "run's "
        f"throughput per worker ({rate or float('nan'):.3g} cells/s, start-up, holes and I/O included, on shared "
        f"cores) {workers} workers would take {hours} if the tiles scaled linearly (see the 1-to-2-worker "
        "measurement above); "
        "the driver's serial part (reading the mask, planning the holes) grows with the cells and is the first "
        "to limit the scaling.  *Seam error*: the overlap is chosen from the influence's decay per knot span, "
        "which depends on the degree, alpha, beta and lambda but not on the grid's size, so the bound rho^M = "
        f"{bound[0] if not isinstance(bound[0], float) else format(bound[0], '.2g')} of the relief holds at 10^9 as "
        "at 10^8; measured here: "
        + (f"{rel:.2g} of the relief on the sub-window." if rel is not None else "not reached in this run.")
    )


def bench_cluster(ctx):
    if ctx.quick:
        r = cluster_benchmark(n=600, tile=256, scaling_n=600, window=400)
    else:
        r = cluster_benchmark(
            log=os.environ.get("FAIRSPLINE_CLUSTER_LOG"), folder=os.environ.get("FAIRSPLINE_CLUSTER_FOLDER")
        )
    ctx.section("12. One grid on a cluster", render(r))

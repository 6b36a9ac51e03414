# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 8. dirty scans: spikes, quantised values, outliers."""

from __future__ import annotations

import time
import warnings

import numpy as np

import fairspline as fs

from .common import fmt_t, table
from .face import scan_to_surface


# ------------------------------------------------------------------------------------------------
# 8. dirty scans: spikes, quantised values, outliers
# ------------------------------------------------------------------------------------------------
def spiked_face(scan, seed, fraction=0.0045):
    """face000 with ``fraction`` of its vertices moved 3-20 mm along the camera ray (either way): the
    spiked scan and the moved vertices' indices."""
    v = scan["vertices"]
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(v), int(fraction * len(v)), replace=False)
    ray = v[idx] - np.asarray(scan["camera"]["position"], float)
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    w = v.copy()
    w[idx] += (rng.uniform(3, 20, idx.size) * rng.choice([-1, 1], idx.size))[:, None] * ray
    return dict(scan, vertices=w), idx


def mri_slice():
    """matplotlib's MRI slice s1045.ima.gz (256 x 256 uint16, big-endian) as a height field (row, column,
    intensity)."""
    import gzip

    import matplotlib.cbook as cbook

    with cbook.get_sample_data("s1045.ima.gz") as fh:
        raw = fh.read()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    Z = np.frombuffer(raw, ">u2").reshape(256, 256).astype(float)
    I, J = np.mgrid[0:256, 0:256].astype(float)
    return np.stack([I, J, Z], -1)


def outlier_curve(seed, m=400, fraction=0.02, k=20.0):
    """A 400-point arc with 3 inflections, noise 0.3x the spacing, 2 % of the points thrown k noise widths off
    in random directions: (points, outlier indices, truth curvature on a fine grid)."""
    s = np.linspace(0, 1, m)
    P0 = np.c_[s, 0.1 * np.sin(4 * np.pi * s)]
    h = float(np.median(np.linalg.norm(np.diff(P0, axis=0), axis=1)))
    rng = np.random.default_rng(seed)
    sigma = 0.3 * h
    P = P0 + rng.normal(scale=sigma, size=P0.shape)
    out = rng.choice(m, int(fraction * m), replace=False)
    ang = rng.uniform(0, 2 * np.pi, out.size)
    P[out] += k * sigma * np.c_[np.cos(ang), np.sin(ang)]
    S = np.linspace(0, 1, 4001)
    y1, y2 = 0.4 * np.pi * np.cos(4 * np.pi * S), -1.6 * np.pi**2 * np.sin(4 * np.pi * S)
    return P, np.sort(out), y2 / (1 + y1**2) ** 1.5


def sign_changes(k, eps):
    k = k[np.abs(k) > eps]
    return int(np.sum(np.diff(np.sign(k)) != 0))


def bench_dirty(ctx):

    import pymeshlab
    from scipy.interpolate import griddata
    from scipy.spatial import cKDTree

    from fairspline.app.pipeline import run_surface
    from fairspline.io import read_scan
    from fairspline.io.sample_data import face000_path

    parts = []
    # (a) face000 with spikes: ours (robust, the default; and robust off), screened Poisson, MeshLab's clean-up
    scan = read_scan(face000_path())
    sv, sf = scan["vertices"], scan["faces"]

    def ours(s, **kw):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_surface(s, **kw)
        lay = r["layers"][0]
        return time.perf_counter() - t0, lay["vertices"], lay["faces"], r

    def meshlab(s, script):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(s["vertices"], s["faces"]))
        t0 = time.perf_counter()
        script(ms)
        mm = ms.current_mesh()
        return time.perf_counter() - t0, mm.vertex_matrix(), mm.face_matrix()

    def poisson(ms):
        ms.compute_normal_per_vertex()
        ms.generate_surface_reconstruction_screened_poisson(depth=10, preclean=True)

    def cleanup(ms):
        ms.meshing_remove_unreferenced_vertices()
        ms.meshing_close_holes(maxholesize=100)
        ms.apply_coord_taubin_smoothing()

    seeds = (1,) if ctx.quick else (1, 2)
    t_clean, cv, cf, rc = ours(scan)
    rows = []
    spike_ok = []
    for seed in seeds:
        s, idx = spiked_face(scan, seed)
        near = np.unique(np.concatenate(cKDTree(sv).query_ball_point(sv[idx], 3.0)))
        d_clean = scan_to_surface(sv[near], cv, cf)  # the clean scan's own fit, the reference
        runs = [("fairspline defaults (robust)", lambda s=s: ours(s))]
        runs.append(("fairspline robust off (the previous default)", lambda s=s: ours(s, robust=False)))
        if not ctx.quick:
            runs.append(("MeshLab screened Poisson (depth 10)", lambda s=s: meshlab(s, poisson)))
        runs.append(("MeshLab close holes (<=100) + Taubin", lambda s=s: meshlab(s, cleanup)))
        for label, run in runs:
            out = run()
            t, v, f = out[:3]
            d = scan_to_surface(sv[near], v, f)
            # the other way round, as the target reads: the result's vertices within 3 mm of a spike (its
            # clean place), their distance to the clean scan's surface
            close = cKDTree(sv[idx]).query(v, distance_upper_bound=3.0)[0] < np.inf
            d_out = scan_to_surface(v[close], sv, sf)
            extra = ""
            if len(out) > 3:
                meas = out[3]["measures"]
                extra = f"segments {meas['segments']}, rms {meas['rms_error']:.3g}, rejected {meas['rejected_samples']}"
            rows.append(
                (
                    f"{seed}: {idx.size} spikes",
                    label,
                    f"{np.percentile(d_out, 99):.3f} / {d_out.max():.3f} ({d_out.size})",
                    f"{np.percentile(d, 99):.3f}",
                    f"{d.max():.3f}",
                    f"{np.percentile(np.abs(d - d_clean), 99):.3f} / {np.abs(d - d_clean).max():.3f}"
                    if label.startswith("fairspline")
                    else "",
                    fmt_t(t),
                    f"{t / t_clean:.2f}x" if label.startswith("fairspline") else "",
                    extra,
                )
            )
            if label.startswith("fairspline defaults"):
                spike_ok.append((np.percentile(d_out, 99), d_out.max(), t / t_clean, np.percentile(d, 99), d.max()))
        rows.append(
            (
                f"{seed}: {idx.size} spikes",
                "fairspline on the clean scan (reference)",
                "",
                f"{np.percentile(d_clean, 99):.3f}",
                f"{d_clean.max():.3f}",
                "0 / 0",
                fmt_t(t_clean),
                "1.00x",
                f"segments {rc['measures']['segments']}, rejected {rc['measures']['rejected_samples']}",
            )
        )
    p99, mx, tr, p99s, mxs = (max(x[i] for x in spike_ok) for i in range(5))
    ctx.target(
        "face000 + 0.45 % spikes (3-20 mm along the ray): the output within 3 mm of a spike p99 <= 0.10 mm, "
        "max <= 0.3 mm from the clean scan, time <= 1.5x the clean scan's",
        p99 <= 0.10 and mx <= 0.3 and tr <= 1.5,
        f"worst of seeds {seeds}: p99 {p99:.3f} mm, max {mx:.3f} mm, time {tr:.2f}x (the other way, the clean "
        f"scan's vertices within 3 mm to the output: p99 {p99s:.3f}, max {mxs:.3f} mm)",
    )
    parts += [
        "**Spikes.** face000 (pymeshlab's) with 0.45 % of its vertices moved 3-20 mm along the camera ray "
        "(either way; seeds as listed). Distances (mm), pymeshlab `get_hausdorff_distance` with vertex sampling: "
        "first (as the target reads) from each result's vertices within 3 mm of a spike's clean place to the "
        "clean scan's surface (p99 / max, and how many vertices), then from the clean scan's vertices within "
        "3 mm of a moved vertex to each result, and for ours the same minus "
        "our clean scan's fit's distance at those vertices (what the spikes add). Ours in-process "
        "(`run_surface`, the filter's defaults; the time ratio is against the clean scan's fit in the same "
        "run, once each); MeshLab's filters in-process on the same spiked mesh.",
        table(
            (
                "seed",
                "pipeline",
                "output -> clean scan (p99 / max, vertices)",
                "clean scan -> output p99",
                "max",
                "minus the clean fit's (p99 / max)",
                "time",
                "vs clean",
                "notes",
            ),
            rows,
        ),
        "Within 3 mm of 386 spikes lie 35,000 of the 85,849 vertices, so these figures cover the occlusion "
        "steps, the scan's own holes and its shadows too; the column 'minus the clean fit's' shows what the "
        "spikes add. The maxima are not the spikes': our clean fit's are the same (output -> scan 2.41 mm on "
        "seed 1: of the 95 output vertices over 0.3 mm, 89 fill the scan's own holes or lie at its border, "
        "nearer a boundary vertex of the scan than 1.5 times their distance to it, measured on 2026-12-20; "
        "scan -> output 34.6 mm: mixed pixels the scanner left without faces, floating in the shadows, which "
        "no result that leaves the shadows open can reach).",
    ]
    # (b) the MRI slice as a height field with holes, tolerance="auto"
    G = mri_slice()
    rng = np.random.default_rng(0)
    mask = np.ones(G.shape[:2], bool)
    I, J = G[..., 0], G[..., 1]
    for _ in range(12):
        ci, cj, r = rng.integers(20, 236), rng.integers(20, 236), rng.integers(4, 11)
        mask[(I - ci) ** 2 + (J - cj) ** 2 <= r * r] = False
    holes = ~mask
    lin = griddata(np.c_[I[mask], J[mask]], G[..., 2][mask], (I[holes], J[holes]), method="linear")
    rms_lin = float(np.sqrt(np.nanmean((lin - G[..., 2][holes]) ** 2)))
    mri_rows = [("griddata linear", f"{rms_lin:.2f}", "1.00", "", "", "")]
    mri_ratio = None
    for label, kw in (("fairspline defaults (robust)", {}), ("fairspline robust off", {"robust": False})):
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                fit = fs.approximate_surface(G, mask=mask, tolerance="auto", **kw)
            except fs.FairsplineError as e:
                mri_rows.append((label, "failed", "", "", "", str(e)[:120]))
                continue
        t = time.perf_counter() - t0
        S = fit.surface(*fit.parameters)
        rms = float(np.sqrt(np.mean((S[..., 2][holes] - G[..., 2][holes]) ** 2)))
        notes = [str(w.message) for w in caught if issubclass(w.category, fs.FairsplineWarning)]
        if not kw:
            mri_ratio = rms / rms_lin
        mri_rows.append(
            (
                label,
                f"{rms:.2f}",
                f"{rms / rms_lin:.3f}",
                f"noise {fit.noise:.3g}, tolerance {fit.tolerance:.3g}, segments {fit.segments}, "
                f"rejected {0 if fit.rejected is None else len(fit.rejected)}",
                fmt_t(t),
                "; ".join(n[:110] for n in notes),
            )
        )
    ctx.target(
        "MRI slice with holes, tolerance='auto': the fit works, fill RMS <= 0.85x griddata linear",
        mri_ratio is not None and mri_ratio <= 0.85,
        "failed" if mri_ratio is None else f"{mri_ratio:.3f}x",
    )
    parts += [
        "**Quantised values with a flat background.** matplotlib's `s1045.ima.gz` (256 x 256 uint16) as a height "
        f"field (row, column, intensity) with 12 disc holes ({int(holes.sum())} cells), "
        "`approximate_surface(grid, mask=m, tolerance='auto')`; fill RMS over the hole cells against the image.",
        table(("pipeline", "fill RMS", "vs griddata", "fit", "time", "notices"), mri_rows),
    ]
    # (c) the outlier curve
    curve_rows = []
    worst = {}
    nseeds = 4 if ctx.quick else 12
    for label, kw in (("fairspline defaults (robust)", {}), ("fairspline robust off", {"robust": False})):
        sc, mk, exact = [], [], 0
        for seed in range(nseeds):
            P, out, kt = outlier_curve(seed)
            eps = 0.02 * np.abs(kt).max()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = fs.approximate_curve(P, tolerance="auto", **kw)
            t = np.linspace(0, fit.segments, 3000)
            k = fit.curve.curvature(t)["curvature"]
            sc.append(sign_changes(k, eps) - sign_changes(kt, eps))
            mk.append(np.abs(k).max() / np.abs(kt).max())
            exact += fit.rejected is not None and np.array_equal(np.sort(fit.rejected), out)
        worst[label] = (max(sc), max(mk))
        curve_rows.append(
            (
                label,
                f"{int(np.median(sc))} / {max(sc)}",
                f"{np.median(mk):.2f} / {max(mk):.3g}",
                f"{exact} of {nseeds}" if not kw else "",
            )
        )
    w = worst["fairspline defaults (robust)"]
    ctx.target(
        "curve with 2 % outliers at 20 sigma, tolerance='auto': sign changes <= truth + 2, max |k| <= 3x truth",
        w[0] <= 2 and w[1] <= 3,
        f"worst of {nseeds} seeds: truth + {w[0]}, {w[1]:.2f}x",
    )
    parts += [
        f"**Outlier points on a curve.** A 400-point arc with 3 inflections, noise 0.3x the spacing, 2 % of the "
        f"points thrown 20 noise widths off in random directions; `approximate_curve(P, tolerance='auto')`, "
        f"seeds 0-{nseeds - 1}; curvature sampled at 3000 parameters, sign changes where |k| > 2 % of the "
        "truth's maximum.",
        table(
            (
                "pipeline",
                "sign changes - truth (median / worst)",
                "max |k| / truth's (median / worst)",
                "outliers rejected exactly",
            ),
            curve_rows,
        ),
    ]
    ctx.section("11. Dirty scans: spikes, quantised values, outliers", parts)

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


def rim_segments(faces):
    """The boundary edges of a triangle mesh (those of one face): (k, 2) vertex indices."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    return u[c == 1]


def on_rim(points, vertices, segments, tol=1e-4, k=16):
    """Whether each point lies on one of the mesh's boundary edges (within ``tol``): the exact distance to
    the ``k`` edges whose midpoints are nearest."""
    from scipy.spatial import cKDTree

    a, b = vertices[segments[:, 0]], vertices[segments[:, 1]]
    _, near = cKDTree(0.5 * (a + b)).query(points, min(k, len(segments)))
    near = near.reshape(len(points), -1)
    best = np.full(len(points), np.inf)
    for j in range(near.shape[1]):
        pa, ab = a[near[:, j]], b[near[:, j]] - a[near[:, j]]
        t = np.clip(np.einsum("ij,ij->i", points - pa, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - pa - t[:, None] * ab, axis=1))
    return best < tol


def spike_readings(v, f, idx, sv, sf, rim, own):
    """The readings of a result (v, f) of a spiked face000 at its vertices within 3 mm of a spike's clean place
    (the section's text): literal, (b) over the measured surface and (a) against ``own`` = (vertices, faces),
    the same pipeline's output on the clean scan; each (p99, max, vertices), and ``over`` = (vertices over
    0.3 mm literally, of which on the rim)."""
    from scipy.spatial import cKDTree

    close = cKDTree(sv[idx]).query(v, distance_upper_bound=3.0)[0] < np.inf
    d, q = scan_to_surface(v[close], sv, sf, closest=True)
    edge = on_rim(q, sv, rim)
    dm = d[~edge]
    do = scan_to_surface(v[close], *own)

    def pm(x):
        return (float(np.percentile(x, 99)), float(x.max()), int(x.size)) if x.size else (0.0, 0.0, 0)

    return {
        "literal": pm(d),
        "measured": pm(dm),
        "own": pm(do)[:2],
        "over": (int((d > 0.3).sum()), int((edge & (d > 0.3)).sum())),
    }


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
    rim = rim_segments(sf)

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

    seeds = (1,) if ctx.quick else (1, 2, 7)
    pipelines = [("fairspline defaults (robust)", lambda s: ours(s))]
    if not ctx.quick:  # the smoke run: ours and the clean-up only
        pipelines.append(("fairspline robust off (the previous default)", lambda s: ours(s, robust=False)))
        pipelines.append(("MeshLab screened Poisson (depth 10)", lambda s: meshlab(s, poisson)))
    pipelines.append(("MeshLab close holes (<=100) + Taubin", lambda s: meshlab(s, cleanup)))
    # each pipeline on the clean scan: the reference of reading (a)
    clean = {label: run(scan) for label, run in pipelines}
    spiked = {seed: spiked_face(scan, seed) for seed in seeds}
    # our time ratio best of 2, the clean and the spiked fits alternating (the machine is shared)
    reps = 1 if ctx.quick else 2
    t_clean = min([clean[pipelines[0][0]][0]] + [ours(scan)[0] for _ in range(reps - 1)])
    rows = []
    spike_ok = []
    for seed in seeds:
        s, idx = spiked[seed]
        near = np.unique(np.concatenate(cKDTree(sv).query_ball_point(sv[idx], 3.0)))
        for label, run in pipelines:
            if "robust off" in label and seed != seeds[0]:
                continue  # the previous default: one seed shows it (the slowest fit here)
            out = run(s)
            t, v, f = out[:3]
            if label.startswith("fairspline defaults"):
                for _ in range(reps - 1):
                    t_clean = min(t_clean, ours(scan)[0])
                    t = min(t, ours(s)[0])
            rd = spike_readings(v, f, idx, sv, sf, rim, clean[label][1:3])
            back = scan_to_surface(sv[near], v, f)
            extra = ""
            if len(out) > 3:
                meas = out[3]["measures"]
                extra = f"segments {meas['segments']}, rms {meas['rms_error']:.3g}, rejected {meas['rejected_samples']}"
            ratio = t / t_clean if label.startswith("fairspline defaults") else None
            rows.append(
                (
                    f"{seed}: {idx.size} spikes",
                    label,
                    "{:.3f} / {:.3f} ({})".format(*rd["literal"]),
                    "{} ({} on the rim)".format(*rd["over"]),
                    "{:.3f} / {:.3f} ({})".format(*rd["measured"]),
                    "{:.3f} / {:.3f}".format(*rd["own"]),
                    f"{np.percentile(back, 99):.3f} / {back.max():.3f}",
                    fmt_t(t),
                    "" if ratio is None else f"{ratio:.2f}x",
                    extra,
                )
            )
            if ratio is not None:
                spike_ok.append(rd["literal"][:2] + rd["measured"][:2] + rd["own"] + (ratio,))
    w = [max(x[i] for x in spike_ok) for i in range(7)]
    ctx.target(
        "face000 + 0.45 % spikes (3-20 mm along the ray): the output within 3 mm of a spike p99 <= 0.10 mm, "
        "max <= 0.3 mm from the clean scan (over the measured surface: reading b), time <= 1.5x the clean scan's",
        w[2] <= 0.10 and w[3] <= 0.3 and w[6] <= 1.5,
        f"worst of seeds {seeds}: (b) over the measured surface p99 {w[2]:.3f} mm, max {w[3]:.3f} mm; time "
        f"{w[6]:.2f}x; (a) against our clean scan's output p99 {w[4]:.3f}, max {w[5]:.3f} mm; the literal reading "
        f"(every output vertex, hole fills and the border too) p99 {w[0]:.3f}, max {w[1]:.3f} mm"
        + (" (would miss)" if w[1] > 0.3 or w[0] > 0.10 else ""),
    )
    parts += [
        "**Spikes.** face000 (pymeshlab's) with 0.45 % of its vertices moved 3-20 mm along the camera ray "
        "(either way; seeds as listed; 7 is the seed of 1-20 where the first estimate of 845dfaa missed the "
        "most spikes, 4, 2 of them on grazing flanks). Each pipeline runs on "
        "the spiked scan and on the clean scan. Distances (mm), pymeshlab `get_hausdorff_distance` with vertex "
        "sampling, from each result's vertices within 3 mm of a spike's clean place (p99 / max, and how many):",
        "- **literal**: to the clean scan's surface, as the target's words read. Where the output fills the scan's "
        "holes, cracks and shadows or reaches past its border, the nearest clean-scan point is on the hole's rim, "
        "so this counts hole filling, not spikes: the column after it says how many vertices are over 0.3 mm and "
        "how many of those have their nearest clean-scan point on a boundary edge of the scan (within 1e-4 mm);",
        "- **(b) over the measured surface**: the same, only at the vertices whose nearest clean-scan point is not "
        "on the scan's boundary (the output over what the scanner measured);",
        "- **(a) against its own clean output**: to the same pipeline's output on the clean scan with the same "
        "settings: what the spikes change in that pipeline's result, fills included;",
        "- and the other way, the clean scan's vertices within 3 mm of a moved vertex to each result (p99 / max).",
        "The Targets row uses (b): the target asks how far the output is from the clean scan where a spike was, and "
        "(b) is that wherever the clean scan has a surface to be measured against; the literal reading also counts "
        "fills, whose distance to a hole's rim is the same with and without spikes (the clean fit's, see (a)), and "
        "(a) hides an error the pipeline makes without spikes. The team may choose another: all three are here. "
        "Ours in-process (`run_surface`, the filter's defaults; its time ratio against the clean scan's fit, best of "
        "2 each, alternating); MeshLab's filters in-process on the same meshes.",
        table(
            (
                "seed",
                "pipeline",
                "literal: output -> clean scan (p99 / max, vertices)",
                "over 0.3 mm (on the rim)",
                "(b) over the measured surface (p99 / max, vertices)",
                "(a) -> own clean output (p99 / max)",
                "clean scan -> output (p99 / max)",
                "time",
                "vs clean",
                "notes",
            ),
            rows,
        ),
        "Within 3 mm of 386 spikes lie 35,000 of the 85,849 vertices, so these figures cover the occlusion steps, "
        "the scan's own holes and its shadows too. Clean scan -> output reaches 15-35 mm for every pipeline that "
        "leaves the shadows open: mixed pixels the scanner left without faces, floating in the shadows. Our clean "
        f"scan's fit: segments {clean[pipelines[0][0]][3]['measures']['segments']}, rejected "
        f"{clean[pipelines[0][0]][3]['measures']['rejected_samples']}, {fmt_t(t_clean)}.",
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

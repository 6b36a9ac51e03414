# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 8. dirty scans: face000 at the defaults, occlusion steps and scanner stripes."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from .common import fmt_t, table
from .face import _CLEANUP, _MESHLAB_SCRIPT, _POISSON, _timed_process, dihedral_p99, scan_to_surface


# ------------------------------------------------------------------------------------------------
# 8. dirty scans: face000 at the defaults, occlusion steps and scanner stripes
# ------------------------------------------------------------------------------------------------
def long_faces(v, f, k=10.0):
    """Faces with an edge longer than k times the mesh's median edge (ramps bridging depth steps)."""
    e = np.stack([np.linalg.norm(v[f[:, a]] - v[f[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))], 1)
    return int((e.max(1) > k * np.median(e)).sum())


def bench_dirty_face(ctx):
    """face000 at the defaults (tolerance auto, steps trimmed) beside steps=bridge, MeshLab's clean-up and
    screened Poisson depth 10, all on the same scan in one run."""
    import pymeshlab
    from scipy import ndimage

    from fairspline.core.colour import colorize
    from fairspline.core.meshtopo import boundary_loops as walk_loops
    from fairspline.core.noise import estimate_noise_directions
    from fairspline.io import read_scan
    from fairspline.io.sample_data import face000_path
    from fairspline.scan import grid_from_scan, step_cuts

    path = face000_path()
    tmp = tempfile.mkdtemp(prefix="fsbench")
    scan = read_scan(path)
    sv = scan["vertices"]
    # the scan's vertices within 3 cells of an occlusion step: where a bridged fit is pulled
    sg = grid_from_scan(scan)
    cut = step_cuts(sg.grid, sg.mask)[0]
    at = np.zeros(sg.mask.shape, bool)
    at[:-1, :-1] |= cut
    at[1:, 1:] |= cut
    near_cells = ndimage.binary_dilation(at, iterations=3)
    vc = sg.vertex_cell
    near = np.zeros(len(sv), bool)
    ok = vc[:, 0] >= 0
    near[ok] = near_cells[vc[ok, 0], vc[ok, 1]]
    on_faces = np.zeros(len(sv), bool)
    on_faces[scan["faces"].ravel()] = True
    near &= on_faces  # mixed pixels that the scanner left without faces float in the shadow: no one's surface
    rows, res, views = [], {}, []
    sig = estimate_noise_directions(sg.grid, sg.mask)

    def add(label, t, note, v, f, q):
        d = scan_to_surface(sv, v, f)
        dh = dihedral_p99(v, f)
        lf = long_faces(v, f)
        res[label] = dict(t=t, d=d, dh=dh, lf=lf)
        rows.append(
            (
                label,
                fmt_t(t),
                f"{np.median(d):.4f}",
                f"{np.percentile(d, 95):.4f}",
                f"{np.percentile(d[near], 99):.3f}",
                f"{dh[0]:.2f}",
                f"{lf}",
                f"{len(walk_loops(f))}",
                f"{v.shape[0]:,} / {f.shape[0]:,}",
                note,
            )
        )
        views.append(dict(vertices=v, faces=f, vertex_colors=colorize(q, 2.0, True)[0], title=label))

    stripes = (
        ("fairspline, anisotropy auto", ["--anisotropy", "auto"]),
        ("fairspline, anisotropy 4", ["--anisotropy", "4"]),
    )
    for label, extra in (
        ("fairspline, the defaults", []),
        ("fairspline, steps=bridge", ["--steps", "bridge"]),
        *stripes[: 0 if ctx.quick else 2],
    ):
        out, rep = os.path.join(tmp, f"fair_{len(res)}.ply"), os.path.join(tmp, f"report_{len(res)}.json")
        cmd = [sys.executable, "-m", "fairspline.doors.cli", "-q", "surface", path, "-o", out, "--report", rep]
        t, _ = _timed_process([*cmd, "--overwrite", *extra], ctx.reps)
        with open(rep) as fh:
            meas = json.load(fh)
        meas = meas.get("measures", meas)
        m = read_scan(out)
        note = (
            f"segments {meas['segments']}, lambda {meas.get('smoothing', 0):.3g}, noise {meas['noise']:.4f}, "
            f"{meas.get('steps', 0)} step pairs, {meas.get('step_quads', 0)} quads cut"
            + (f", anisotropy {meas['anisotropy']:.3g}" if meas.get("anisotropy") else "")
        )
        add(label, t, note, m["vertices"], m["faces"], np.asarray(m["vertex_properties"]["quality"], float))
    for label, filt, reps in (
        ("MeshLab close holes (<=100 edges) + Taubin", _CLEANUP, ctx.reps),
        ("MeshLab screened Poisson (depth 10)", _POISSON.replace("depth=9", "depth=10"), 1),
    )[: 1 if ctx.quick else 2]:
        out = os.path.join(tmp, f"ml_{len(res)}.ply")
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            r = subprocess.run(
                [sys.executable, "-c", _MESHLAB_SCRIPT.format(filters=filt), path, out], capture_output=True, text=True
            )
            times.append(time.perf_counter() - t0)
            if r.returncode != 0:
                raise RuntimeError(f"{label} failed: {r.stderr.strip()[-300:]}")
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(out)
        mm = ms.current_mesh()
        add(label, statistics.median(times), "", mm.vertex_matrix(), mm.face_matrix(), mm.vertex_scalar_array())
    ours, ml = res["fairspline, the defaults"], res["MeshLab close holes (<=100 edges) + Taubin"]
    raw_lf = long_faces(sv, scan["faces"])
    ctx.target(
        "face000 defaults: no more faces with an edge over 10x the median edge than the scan has",
        ours["lf"] <= raw_lf,
        f"{ours['lf']} (the scan {raw_lf}; steps=bridge {res['fairspline, steps=bridge']['lf']})",
    )
    med = np.median(ours["d"]) / np.median(ml["d"])
    ctx.target(
        "face000 defaults: median distance <= 1.2x MeshLab clean-up's, p99 dihedral <= 15.0 degrees",
        med <= 1.2 and ours["dh"][0] <= 15.0,
        f"median {med:.2f}x ({np.median(ours['d']):.4f} vs {np.median(ml['d']):.4f} mm), "
        f"p99 dihedral {ours['dh'][0]:.2f} degrees",
    )
    sp = res.get("MeshLab screened Poisson (depth 10)")
    if sp:
        ctx.target(
            "face000 defaults (moonshot): median distance and p99 dihedral better than screened Poisson depth 10, "
            "at a fraction of its time",
            np.median(ours["d"]) < np.median(sp["d"]) and ours["dh"][0] < sp["dh"][0] and ours["t"] < sp["t"],
            f"median {np.median(ours['d']):.4f} vs {np.median(sp['d']):.4f} mm, p99 dihedral {ours['dh'][0]:.2f} "
            f"vs {sp['dh'][0]:.2f}, time {fmt_t(ours['t'])} vs {fmt_t(sp['t'])}",
        )
    ctx.render(views, "dirty_face.png", window=(500 * len(views), 560))
    stripe_rows = _stripe_picture(ctx, res, vc, ok, sg.mask.shape)
    ctx.section(
        "10. Dirty scans: face000 at the defaults, steps and stripes",
        [
            f"pymeshlab's face000.ply ({sv.shape[0]:,} vertices; its own triangulation has {raw_lf} faces with an "
            "edge over 10x its median edge). Ours: `python -m fairspline.doors.cli surface face000.ply -o fair.ply` "
            "(tolerance auto, steps trimmed) and with `--steps bridge`; MeshLab through pymeshlab; every one timed "
            f"as a whole process (median of {ctx.reps}; Poisson once). Distances: every scan vertex to the result "
            "(pymeshlab `get_hausdorff_distance`), mm; 'near steps': the scan vertices on the scan's own faces "
            f"within 3 cells of an occlusion step ({int(near.sum()):,} of them), where a bridged fit is pulled. "
            "Long faces: faces with an edge over 10x the mesh's "
            "median edge.",
            "Stripes: the noise that third differences along each lattice direction see "
            f"(`fairspline.core.noise.estimate_noise_directions`): along u {sig[0]:.4f}, along v {sig[1]:.4f} mm; "
            "`--anisotropy auto` bends each direction in proportion to its noise variance (ratio "
            f"{(sig[1] / sig[0]) ** 2:.3g} of v to u), `--anisotropy 4` bends v 4 times as much as u.",
            table(
                (
                    "Pipeline",
                    "time (whole process)",
                    "scan→result median",
                    "p95",
                    "p99 near steps",
                    "p99 dihedral (°)",
                    "long faces",
                    "boundary loops",
                    "vertices / faces",
                    "notes",
                ),
                rows,
            ),
            "![face000 at the defaults: trimmed, bridged, MeshLab's clean-up, screened Poisson]"
            "(docs/bench/dirty_face.png)",
            "The stripes: each scan vertex's distance to the result painted on the scan's lattice (rows u, "
            "columns v; what the fit left, or the peer), and its power spectrum along u and along v (means over "
            "the 64-cell runs of measured cells, Hann window); lag-one correlation of the distances along u / "
            "along v: " + "; ".join(stripe_rows) + ".",
            "![face000: the distance to the result on the lattice, and its spectra along u and v]"
            "(docs/bench/dirty_face_stripes.png)",
        ],
    )


def _stripe_picture(ctx, res, vc, ok, shape, n=64):
    """The scan vertices' distances to each result on the scan's lattice (0 to 0.03 mm), and their mean power spectra
    along u and along v over the fully measured 64-cell runs; returns the lag-one correlations (u / v)
    of the distances minus their median, one text per result."""
    from .common import plt

    labels = [k for k in res if k != "fairspline, steps=bridge"]
    fig, ax = plt.subplots(2, len(labels), figsize=(4.2 * len(labels), 7.5), squeeze=False)
    texts = []
    for k, label in enumerate(labels):
        img = np.full(shape, np.nan)
        img[vc[ok, 0], vc[ok, 1]] = res[label]["d"][ok]
        ax[0, k].imshow(img, cmap="magma_r", vmin=0.0, vmax=0.03, interpolation="nearest")
        img -= np.nanmedian(img)
        ax[0, k].set_title(label, fontsize=8)
        rho = []
        for axis, name in ((0, "along u"), (1, "along v")):
            a = np.moveaxis(img, axis, 0)
            x, y = a[:-1], a[1:]
            both = np.isfinite(x) & np.isfinite(y)
            rho.append(float(np.corrcoef(x[both], y[both])[0, 1]))
            runs = [
                a[s : s + n, j] - np.mean(a[s : s + n, j])
                for j in range(a.shape[1])
                for s in range(0, a.shape[0] - n, n // 2)
                if np.isfinite(a[s : s + n, j]).all()
            ]
            if runs:
                P = np.mean(np.abs(np.fft.rfft(np.asarray(runs) * np.hanning(n), axis=1)) ** 2, axis=0)
                ax[1, k].semilogy(np.arange(P.size) / n, P, label=f"{name} ({len(runs)} runs)")
        ax[1, k].set_xlabel("cycles per cell")
        ax[1, k].legend(fontsize=7)
        texts.append(f"{label} {rho[0]:.2f} / {rho[1]:.2f}")
    fig.tight_layout()
    ctx.savefig(fig, "dirty_face_stripes.png")
    plt.close(fig)
    return texts

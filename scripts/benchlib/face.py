# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 4. the real face scan."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from .common import fmt_mb, fmt_t, table


# ------------------------------------------------------------------------------------------------
# 4. the real face scan
# ------------------------------------------------------------------------------------------------
def scan_to_surface(scan_v, faces_v, faces, closest=False):
    """Distance of every scan vertex to the mesh (pymeshlab's Hausdorff filter, closest points saved); with
    ``closest``, also the closest points on the mesh."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(faces_v, faces))
    ms.add_mesh(pymeshlab.Mesh(scan_v))
    ms.get_hausdorff_distance(
        sampledmesh=1,
        targetmesh=0,
        samplevert=True,
        sampleedge=False,
        samplefauxedge=False,
        sampleface=False,
        samplenum=len(scan_v),
        maxdist=pymeshlab.PercentageValue(50),
        savesample=True,
    )
    # the filter adds the closest points, then the samples
    a, b = ms.mesh(ms.mesh_number() - 2).vertex_matrix(), ms.mesh(ms.mesh_number() - 1).vertex_matrix()
    d = np.linalg.norm(a - b, axis=1)
    return (d, a) if closest else d


def dihedral_p99(v, f):
    """99th percentile and median of the angle (degrees) between the normals of faces sharing an edge."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    fid = np.tile(np.arange(len(f)), 3)
    key = e[:, 0] * (len(v) + 1) + e[:, 1]
    o = np.argsort(key, kind="stable")
    same = np.flatnonzero(key[o][1:] == key[o][:-1])
    a, b = fid[o][same], fid[o][same + 1]
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[a], n[b]), -1, 1)))
    return float(np.percentile(ang, 99)), float(np.median(ang))


def _timed_process(cmd, reps):
    """Median wall time of ``reps`` runs of a command and the peak resident memory of one (GNU time)."""
    times, peak = [], None
    gnu = shutil.which("time") or ("/usr/bin/time" if os.path.exists("/usr/bin/time") else None)
    for k in range(reps):
        run = [gnu, "-f", "%M", *cmd] if gnu and k == 0 else cmd
        t0 = time.perf_counter()
        r = subprocess.run(run, capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
        if r.returncode != 0:
            raise RuntimeError(f"{cmd[:4]} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
        if gnu and k == 0:
            try:
                peak = int(r.stderr.strip().splitlines()[-1]) / 1024
            except (ValueError, IndexError):
                peak = None
    return statistics.median(times), peak


_MESHLAB_SCRIPT = """
import sys, time, pymeshlab
ms = pymeshlab.MeshSet()
ms.load_new_mesh(sys.argv[1])
t0 = time.perf_counter()
{filters}
ms.save_current_mesh(sys.argv[2])
print(time.perf_counter() - t0)
"""
_CLEANUP = (
    "ms.meshing_remove_unreferenced_vertices()\nms.meshing_close_holes(maxholesize=100)\n"
    "ms.apply_coord_taubin_smoothing()\n"
    "ms.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype='Mean Curvature')\n"
    "ms.compute_color_from_scalar_per_vertex()"
)
_POISSON = (
    "ms.compute_normal_per_vertex()\nms.generate_surface_reconstruction_screened_poisson(depth=9, preclean=True)\n"
    "ms.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype='Mean Curvature')"
)


def bench_face(ctx):
    import pymeshlab

    from fairspline.core.colour import colorize
    from fairspline.core.meshtopo import boundary_loops as walk

    def boundary_loops(f):
        return len(walk(f))

    from fairspline.io import read_scan
    from fairspline.io.sample_data import face000_path

    path = face000_path()
    tmp = tempfile.mkdtemp(prefix="fsbench")
    scan = read_scan(path)
    sv = scan["vertices"]
    runs = [
        ("auto (default)", []),
        ("0.1", ["--tolerance", "0.1"]),
        ("0.5 (the demo)", ["--tolerance", "0.5"]),
        ("interpolate", ["--mode", "interpolate"]),
    ]
    if ctx.quick:  # the smoke test: two fits and MeshLab's clean-up (no screened Poisson: a minute alone)
        runs = [runs[0], runs[2]]
    rows, ours = [], {}
    for label, extra in runs:
        out, rep = os.path.join(tmp, f"fair_{len(ours)}.ply"), os.path.join(tmp, f"report_{len(ours)}.json")
        cmd = [
            sys.executable,
            "-m",
            "fairspline.doors.cli",
            "-q",
            "surface",
            path,
            "-o",
            out,
            "--report",
            rep,
            "--overwrite",
            *extra,
        ]
        t, peak = _timed_process(cmd, 1 if label == "interpolate" else ctx.reps)
        with open(rep) as fh:
            meas = json.load(fh)
        meas = meas.get("measures", meas)
        m = read_scan(out)
        d = scan_to_surface(sv, m["vertices"], m["faces"])
        dh = dihedral_p99(m["vertices"], m["faces"])
        ours[label] = dict(t=t, peak=peak, d=d, dh=dh, meas=meas, mesh=m)
        rows.append(
            (
                f"fairspline CLI, tolerance {label}",
                fmt_t(t),
                fmt_mb(peak) if peak else "—",
                f"{np.median(d):.4f}",
                f"{np.percentile(d, 95):.4f}",
                f"{dh[0]:.2f}",
                f"{boundary_loops(m['faces'])}",
                f"{m['vertices'].shape[0]:,} / {m['faces'].shape[0]:,}",
                f"segments {meas['segments']}, rms {meas['rms_error']:.3g}"
                + (f", lambda {meas.get('smoothing', 0):.3g}" if meas.get("smoothing") else "")
                + (f", noise {meas['noise']:.4f}" if meas.get("noise") else ""),
            )
        )
    # MeshLab on the same scan: its clean-up, and screened Poisson; in-process (filters only) and as a
    # whole process (start-up, load, filters, save), as our CLI is timed
    mls = {}
    for label, filt in (
        ("close holes (<=100 edges) + Taubin + mean curvature", _CLEANUP),
        ("screened Poisson (depth 9) + mean curvature", _POISSON),
    )[: 1 if ctx.quick else 2]:
        out = os.path.join(tmp, f"ml_{len(mls)}.ply")
        script = _MESHLAB_SCRIPT.format(filters=filt)
        times, inproc = [], []
        for _ in range(1 if "Poisson" in label else ctx.reps):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", script, path, out], capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
            if r.returncode != 0:
                raise RuntimeError(f"MeshLab {label} failed: {r.stderr.strip()[-300:]}")
            inproc.append(float(r.stdout.strip().splitlines()[-1]))
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(out)
        mm = ms.current_mesh()
        mv, mf = mm.vertex_matrix(), mm.face_matrix()
        d = scan_to_surface(sv, mv, mf)
        dh = dihedral_p99(mv, mf)
        mls[label] = dict(
            t=statistics.median(times),
            t_in=statistics.median(inproc),
            d=d,
            dh=dh,
            v=mv,
            f=mf,
            q=mm.vertex_scalar_array(),
        )
        rows.append(
            (
                f"MeshLab {label}",
                f"{fmt_t(statistics.median(times))} ({fmt_t(statistics.median(inproc))} filters only)",
                "—",
                f"{np.median(d):.4f}",
                f"{np.percentile(d, 95):.4f}",
                f"{dh[0]:.2f}",
                f"{boundary_loops(mf)}",
                f"{mv.shape[0]:,} / {mf.shape[0]:,}",
                "",
            )
        )
    raw_dh = dihedral_p99(sv, scan["faces"])
    ml = mls["close holes (<=100 edges) + Taubin + mean curvature"]
    a = ours["auto (default)"]
    if "0.1" in ours:
        t01 = ours["0.1"]
        ratio = t01["t"] / ml["t"]
        ctx.target(
            "face000 at tolerance 0.1, whole CLI <= 3x MeshLab close holes + Taubin + curvature (whole process)",
            ratio <= 3,
            f"{fmt_t(t01['t'])} vs {fmt_t(ml['t'])}: {ratio:.2f}x (MeshLab's "
            f"filters alone {fmt_t(ml['t_in'])}: {t01['t'] / ml['t_in']:.1f}x)",
        )
    if "interpolate" in ours:
        ti = ours["interpolate"]
        ri = ti["t"] / ml["t"]
        ctx.target(
            "face000 interpolated: whole CLI <= 5x MeshLab's clean-up, <= 1 GB",
            ri <= 5 and (ti["peak"] or 0) <= 1024,
            f"{fmt_t(ti['t'])} ({ri:.2f}x), peak {fmt_mb(ti['peak']) if ti['peak'] else 'not measured'}",
        )
    med, dh = np.median(a["d"]) / np.median(ml["d"]), a["dh"][0] / ml["dh"][0]
    ctx.target(
        "face000 at the auto tolerance: median distance <= 1.5x MeshLab clean-up's, p99 dihedral <= 0.9x",
        med <= 1.5 and dh <= 0.9,
        f"median {med:.2f}x, p99 dihedral {dh:.2f}x "
        f"({a['dh'][0]:.2f} vs {ml['dh'][0]:.2f} degrees; the raw scan {raw_dh[0]:.2f})",
    )
    lay = a["mesh"]
    colour = lambda q: colorize(q, 2.0, True)[0]
    ours_q = np.asarray(lay["vertex_properties"]["quality"], float)  # mean curvature, the filter's default
    views = [
        dict(
            vertices=lay["vertices"],
            faces=lay["faces"],
            vertex_colors=colour(ours_q),
            title="fairspline (auto tolerance): exact mean curvature",
        ),
        dict(
            vertices=ml["v"],
            faces=ml["f"],
            vertex_colors=colour(ml["q"]),
            title="MeshLab: close holes + Taubin, discrete mean curvature\n(same 2-98 % range)",
        ),
    ]
    sp = mls.get("screened Poisson (depth 9) + mean curvature")
    if sp:
        views.append(
            dict(
                vertices=sp["v"],
                faces=sp["f"],
                vertex_colors=colour(sp["q"]),
                title="MeshLab: screened Poisson, discrete mean curvature",
            )
        )
    ctx.render(views, "face000.png")
    ctx.section(
        "4. The real face scan (pymeshlab's face000.ply)",
        [
            f"Scan: {sv.shape[0]:,} vertices, {scan['faces'].shape[0]:,} faces, {boundary_loops(scan['faces'])} "
            f"boundary loops, p99 dihedral {raw_dh[0]:.2f} degrees. Ours: `python -m fairspline.doors.cli surface "
            "face000.ply -o fair.ply [--tolerance T | --mode interpolate]`, timed as a whole process (start-up, "
            f"reading, fitting, writing; median of {ctx.reps}, interpolation once), peak memory by GNU time. "
            "MeshLab: the same filters through pymeshlab, as a whole process too (start-up, load, filters, save), "
            "and in-process around the filters alone. Scan→result: distance of every scan vertex to the result mesh "
            "(pymeshlab `get_hausdorff_distance`, vertex sampling), in mm; the scan's dropped floating islands "
            "count against ours. p99 dihedral: the 99th percentile of the angle between the normals of faces "
            "sharing an edge (the result's own mesh), a measure of fairness at the mesh's resolution.",
            table(
                (
                    "Pipeline",
                    "time (whole process)",
                    "peak mem",
                    "scan→result median",
                    "p95",
                    "p99 dihedral (°)",
                    "boundary loops",
                    "vertices / faces",
                    "notes",
                ),
                rows,
            ),
            "The auto tolerance: the fit whose median distance to the measured cells is 2.5 times the noise's "
            "(the noise from lattice differences, `fairspline.core.noise`); an RMS bound at the noise itself "
            "follows the scanner's correlated stripes (`core/surfaces.py`, AUTO_MEDIAN).",
            "![face000: ours and MeshLab's](docs/bench/face000.png)",
        ],
    )

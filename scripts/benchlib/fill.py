# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 7. closing holes in a mesh (issue 14)."""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from .common import ROOT, fmt_t, plt, rms, table
from .face import scan_to_surface


# ------------------------------------------------------------------------------------------------
# 7. closing holes in a mesh (issue 14)
# ------------------------------------------------------------------------------------------------
def make_samples_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_samples", os.path.join(ROOT, "sample_scans", "make_samples.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def truth_to(tv, tf, v, f, samples=20000):
    """(RMS, max) distance from ``samples`` points on the truth (tv, tf) to the mesh (v, f): pymeshlab."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(v, float), np.asarray(f, np.int32)))
    ms.add_mesh(pymeshlab.Mesh(np.asarray(tv, float), np.asarray(tf, np.int32)))
    d = ms.get_hausdorff_distance(
        sampledmesh=1,
        targetmesh=0,
        samplevert=False,
        sampleedge=False,
        samplefauxedge=False,
        sampleface=True,
        samplenum=samples,
        maxdist=pymeshlab.PercentageValue(50),
    )
    return d["RMS"], d["max"]


def vertices_to(pts, v, f):
    """RMS distance from points to the mesh (v, f): how far a method moved the measured vertices."""
    return rms(scan_to_surface(np.asarray(pts, float), np.asarray(v, float), np.asarray(f, np.int32)))


def noise_floor(h, radius):
    """An oracle that sees the truth: per hole, the least-squares bivariate quartic height field through
    the removed faces' vertices and those within 1.4 radii, in the frame of the hole; the RMS of the
    truth vertices about it is detail no smooth fill can know from the rim."""
    from fairspline.scan.hole import hole_frame

    V, removed = h["original_vertices"], h["removed"]
    cen = V[removed].mean(1)
    lab = np.argmin(np.linalg.norm(cen[:, None] - h["centres"][None], axis=2), axis=1)
    res = []
    for k, c in enumerate(h["centres"]):
        tf = removed[lab == k]
        tv = np.unique(tf)
        ball = np.flatnonzero(np.linalg.norm(V - c, axis=1) < 1.4 * radius)
        _, axes, _ = hole_frame(V, tv[:3], tf)
        x, y, z = ((V[ball] - c) @ axes.T / radius).T
        A = np.stack([x**i * y**j for i in range(5) for j in range(5 - i)], 1)
        coef = np.linalg.lstsq(A, z, rcond=None)[0]
        r = (A @ coef - z) * radius
        res.append(r[np.isin(ball, tv)])
    return rms(np.concatenate(res))


# fill against peers: random disc holes in several meshes, every method as a whole process
# ------------------------------------------------------------------------------------------------
_PEER_CODE = {
    "cgal": """
import sys
from CGAL.CGAL_Polyhedron_3 import Polyhedron_3
from CGAL import CGAL_Polygon_mesh_processing as PMP
P = Polyhedron_3(sys.argv[1])
for _ in range(10000):
    h = next((h for h in P.halfedges() if h.is_border()), None)
    if h is None:
        break
    PMP.triangulate_refine_and_fair_hole(P, h, [], [], 2 ** 0.5, 2)
P.write_to_file(sys.argv[2])
""",
    "meshlib": """
import sys
import meshlib.mrmeshpy as mr
mesh = mr.loadMesh(sys.argv[1])
s = mr.FillHoleNicelySettings()
s.smoothCurvature = True
for e in mesh.topology.findHoleRepresentiveEdges():
    mr.fillHoleNicely(mesh, e, s)
mr.saveMesh(mesh, sys.argv[2])
""",
    "meshlab": """
import sys
import pymeshlab
ms = pymeshlab.MeshSet()
ms.load_new_mesh(sys.argv[1])
ms.meshing_close_holes(maxholesize=100000)
ms.save_current_mesh(sys.argv[2])
""",
}
PEER_NAMES = {
    "fairspline": "fairspline `fill --max-hole-size 0` (else defaults)",
    "cgal": "CGAL `triangulate_refine_and_fair_hole` (√2, C2)",
    "meshlib": "MeshLib `fillHoleNicely` (smoothCurvature)",
    "meshlab": "MeshLab close holes",
}


def _peer_available(name):
    mod = {"cgal": "CGAL", "meshlib": "meshlib", "meshlab": "pymeshlab"}.get(name)
    if mod is None:
        return True
    import importlib.util

    return importlib.util.find_spec(mod) is not None


def write_off(path, V, F):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.17g")
        np.savetxt(fh, np.c_[np.full(len(F), 3), F], fmt="%d")


def _compact(V, F):
    used = np.unique(F)
    new = np.full(len(V), -1, np.int64)
    new[used] = np.arange(len(used))
    return V[used], new[F]


def random_disc_holes(V, F, radii, seed, flat=False, separation=3.0, tries=3000):
    """Disc holes at random spots: the faces whose centroid lies within radius r of a random face's
    centroid (r a share of the diagonal), kept only where they form one piece of faces whose removal
    adds one simple boundary loop (no pinch), and apart from the other holes; ``flat``: only where
    the cut faces and the faces touching them lie in one plane.  Returns the holed mesh (unused vertices dropped), the
    removed triangles (coordinates) of each hole and the hole radii used."""
    from scipy.sparse.csgraph import connected_components

    from fairspline.core.meshtopo import _adjacency, boundary_loops

    rng = np.random.default_rng(seed)
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    cen = V[F].mean(1)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.maximum(2 * area, 1e-300)[:, None]
    keep = np.ones(len(F), bool)
    holes, centres = [], []
    n0 = len(boundary_loops(F, len(V)))
    for r_share in radii:
        r = r_share * diag
        for _ in range(tries):
            c = cen[rng.choice(len(F), p=area / area.sum())]
            if any(np.linalg.norm(c - q) < separation * max(r, rq) for q, rq in centres):
                continue
            gone = keep & (np.linalg.norm(cen - c, axis=1) < r)
            if gone.sum() < 2:
                continue
            if flat:  # the cut faces and every face touching them in one plane
                near = keep & np.isin(F, F[gone]).any(axis=1)
                d = (V[F[near]] - V[F[gone][0, 0]]) @ nrm[gone][0]
                if np.abs(d).max() > 1e-9 * diag:
                    continue
            sub = F[gone]
            A = _adjacency(sub, len(V))
            used = np.unique(sub)
            if connected_components(A[used][:, used], directed=False)[0] != 1:
                continue
            trial = keep & ~gone
            try:
                loops = boundary_loops(F[trial], len(V))
            except Exception:  # noqa: BLE001 -- a non-manifold cut: try another spot
                continue
            if len(loops) != n0 + len(holes) + 1 or any(len(set(lp.tolist())) != len(lp) for lp in loops):
                continue
            keep = trial
            holes.append(V[sub])
            centres.append((c, r))
            break
    Vh, Fh = _compact(V, F[keep])
    return Vh, Fh, holes


def sample_triangles(T, n, rng):
    """``n`` area-weighted random points on the triangles T (k, 3, 3)."""
    a = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    k = rng.choice(len(T), size=n, p=a / a.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = T[k]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def _boundary_edges(F):
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    return int((count == 1).sum())


def run_peer(name, src, tmp, stem):
    """Fill every hole of ``src`` with one method as a whole process; (seconds, vertices, faces)."""
    from fairspline.io import read_scan

    env = None
    if name == "fairspline":
        out = os.path.join(tmp, f"{stem}.fairspline.ply")
        cmd = [sys.executable, "-m", "fairspline.doors.cli", "-q", "fill", src, "-o", out, "--overwrite"]
        cmd += ["--max-hole-size", "0"]  # bone's 15 % hole (a rim 30 % of the diagonal across) is over the default 25
        # an installed package has its bytecode (the peers' Python parts too, in site-packages); this
        # checkout's would be compiled anew in every run under PYTHONDONTWRITEBYTECODE: cache it in tmp
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = os.path.join(tmp, "pycache")
        if not os.path.isdir(env["PYTHONPYCACHEPREFIX"]):  # one untimed run writes the cache
            subprocess.run(cmd, capture_output=True, env=env, timeout=900)
    else:
        out = os.path.join(tmp, f"{stem}.{name}.off")
        cmd = [sys.executable, "-c", _PEER_CODE[name], src, out]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    t = time.perf_counter() - t0
    if r.returncode not in (0, 3) or not os.path.exists(out):
        return t, None, (r.stderr or r.stdout).strip().splitlines()[-1:] or ["no output"]
    s = read_scan(out)
    return t, s["vertices"], np.asarray(s["faces"], np.int64)


def fill_peers(ctx, tmp):
    """The fill filter beside CGAL, MeshLib and MeshLab on random disc holes in five meshes."""
    import pyvista

    from fairspline.io import read_scan
    from fairspline.io.sample_data import pymeshlab_sample

    pv_dir = os.path.join(os.path.dirname(pyvista.__file__), "examples")
    seeds = (1, 2, 3) if not ctx.quick else (1,)
    cases = []  # (mesh, seed, path, radii, flat)
    for s in seeds:
        cases.append(("bunny.obj", s, pymeshlab_sample("bunny.obj"), (0.05,) * 4, False))
    for s in seeds:
        cases.append(("cow.obj", s, pymeshlab_sample("cow.obj"), (0.05,) * 3, False))
    cases.append(("bone.ply", 1, pymeshlab_sample("bone.ply"), (0.15, 0.10, 0.05), False))
    cases.append(("ant.ply", 1, os.path.join(pv_dir, "ant.ply"), (0.05,) * 3, False))
    cases.append(("nut.ply", 1, os.path.join(pv_dir, "nut.ply"), (0.06,) * 3, True))
    methods = [m for m in ("fairspline", "cgal", "meshlib", "meshlab") if _peer_available(m)]
    absent = [m for m in ("cgal", "meshlib", "meshlab") if m not in methods]
    res = {}  # (mesh, seed, method) -> dict
    for mesh, seed, path, radii, flat in cases:
        if not os.path.exists(path):
            continue
        s = read_scan(path)
        V, F = _compact(np.asarray(s["vertices"], float), np.asarray(s["faces"], np.int64))
        Vh, Fh, holes = random_disc_holes(V, F, radii, seed, flat=flat)
        diag = float(np.linalg.norm(np.ptp(V, axis=0)))
        src = os.path.join(tmp, f"{mesh.split('.')[0]}_{seed}.off")
        write_off(src, Vh, Fh)
        pts = sample_triangles(np.concatenate(holes), 4000, np.random.default_rng(seed))
        from fairspline.core.meshtopo import boundary_loops

        rims = boundary_loops(Fh, len(Vh))
        for m in methods:
            t, v, f = run_peer(m, src, tmp, f"{mesh.split('.')[0]}_{seed}")
            rec = {"time": t, "holes": len(holes), "diag": diag}
            if v is None:
                rec["error"] = f[0] if f else "failed"
            else:
                # CGAL writes 6 significant digits: "moved" means by more than 1e-5 of the diagonal
                moved = len(v) < len(Vh) or np.abs(v[: len(Vh)] - Vh).max() > 1e-5 * diag
                e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
                u, c = np.unique(e, axis=0, return_counts=True)
                open_e = {tuple(x) for x in u[c == 1].tolist()}
                closed = sum(
                    not any(tuple(sorted((int(a), int(b)))) in open_e for a, b in zip(lp, np.roll(lp, -1)))
                    for lp in rims
                )
                rec.update(
                    closed=closed,
                    boundary_edges=len(open_e),
                    moved=bool(moved),
                    rms=100 * vertices_to(pts, v, f) / diag,
                )
            res[mesh, seed, m] = rec
            print(f"  {mesh} seed {seed} {m}: {rec}", flush=True)
    # one row per mesh and method: holes closed over its hole sets, RMS over them (each set's RMS
    # squared and averaged), time per mesh (median over the sets, whole process)
    groups = {}
    for mesh, seed, *_ in cases:
        groups.setdefault(mesh, []).append(seed)
    rows, summary = [], {}
    for mesh, seeds_ in groups.items():
        for m in methods:
            recs = [res[mesh, s_, m] for s_ in seeds_ if (mesh, s_, m) in res]
            ok = [r for r in recs if "error" not in r]
            holes = sum(r["holes"] for r in recs)
            closed = sum(r["closed"] for r in ok)
            rms = float(np.sqrt(np.mean([r["rms"] ** 2 for r in ok]))) if ok else float("nan")
            t = statistics.median(r["time"] for r in recs)
            summary[mesh, m] = dict(
                closed=closed,
                holes=holes,
                rms=rms,
                time=t,
                ok=len(ok) == len(recs),
                edges=sum(r["boundary_edges"] for r in ok),
                moved=any(r["moved"] for r in ok),
            )
            rows.append(
                [
                    f"{mesh} ({len(seeds_)} set{'s' if len(seeds_) > 1 else ''}, {holes} holes)",
                    PEER_NAMES[m],
                    f"{closed}/{holes}",
                    f"{summary[mesh, m]['edges']}",
                    "**moved**" if summary[mesh, m]["moved"] else "unmoved",
                    f"{rms:.4g}",
                    fmt_t(t),
                    "; ".join(r["error"] for r in recs if "error" in r),
                ]
            )
    return rows, summary, absent


def _child_run(cmd, env=None):
    """(wall seconds, CPU seconds = user + system of the child) of one whole process."""
    import resource

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, env=env, timeout=900)
    t = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode not in (0, 3):
        return float("nan"), float("nan")
    return t, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def fill_floor(tmp, meshes, reps=5):
    """The floor of a whole-process fill, side by side: the interpreter alone, ``import numpy``, our fill
    and CGAL's on each mesh's first hole set, interleaved, best of ``reps`` (wall, child CPU).  Returns
    rows and {(what, mesh): (wall, cpu)}."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = os.path.join(tmp, "pycache")
    env["OPENBLAS_NUM_THREADS"] = "1"  # as the command line runs it: numpy's import alone, one BLAS thread
    cmds = [("python -c pass", None, [sys.executable, "-c", "pass"])]
    cmds.append(("python -c 'import numpy'", None, [sys.executable, "-c", "import numpy"]))
    for mesh, src in meshes:
        out = os.path.join(tmp, "floor.ply")
        fill = [sys.executable, "-m", "fairspline.doors.cli", "-q", "fill", src, "-o", out, "--overwrite"]
        cmds.append(("fairspline fill", mesh, fill + ["--max-hole-size", "0"]))
        if _peer_available("cgal"):
            cmds.append(("CGAL", mesh, [sys.executable, "-c", _PEER_CODE["cgal"], src, os.path.join(tmp, "floor.off")]))
    best = {}
    for _ in range(reps):
        for what, mesh, cmd in cmds:
            w, c = _child_run(cmd, env)
            b = best.get((what, mesh), (np.inf, np.inf))
            best[what, mesh] = (min(b[0], w), min(b[1], c))
    rows = []
    for what, mesh, _ in cmds:
        w, c = best[what, mesh]
        ratio = ""
        if what == "fairspline fill" and ("CGAL", mesh) in best:
            cw, cc = best["CGAL", mesh]
            ratio = f"{w / cw:.1f}x wall, {c / cc:.1f}x CPU"
        rows.append([what, mesh or "", fmt_t(w), fmt_t(c), ratio])
    return rows, best


def bench_fill(ctx):
    import pymeshlab

    from fairspline.app.holes import run_fill
    from fairspline.app.pipeline import run_surface
    from fairspline.core.meshtopo import boundary_loops
    from fairspline.io import read_scan
    from fairspline.io.sample_data import face000_path, pymeshlab_sample

    samples = make_samples_module()
    bunny = pymeshlab_sample("bunny.obj")
    tmp = tempfile.mkdtemp(prefix="fsbench-fill")
    seeds = (1, 3) if not ctx.quick else (1,)
    more = (5, 6, 7, 9, 11) if not ctx.quick else ()
    rows, ratios, cases = [], {}, {}

    def loops(f, n):
        return len(boundary_loops(f, n))

    def meshlab(h, refine=False):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(h["vertices"], h["faces"].astype(np.int32)))
        if refine:
            edge = float(
                np.median(np.linalg.norm(h["vertices"][h["faces"][:, 1]] - h["vertices"][h["faces"][:, 0]], axis=1))
            )
            ms.meshing_close_holes(maxholesize=100000, refinehole=True, refineholeedgelen=pymeshlab.PureValue(edge))
            ms.apply_coord_laplacian_smoothing(stepsmoothnum=10, selected=True)
        else:
            ms.meshing_close_holes(maxholesize=100000)
        m = ms.current_mesh()
        return m.vertex_matrix(), m.face_matrix(), m.face_selection_array()

    def poisson(h):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(h["vertices"], h["faces"].astype(np.int32)))
        ms.generate_surface_reconstruction_screened_poisson(depth=8)
        m = ms.current_mesh()
        return m.vertex_matrix(), m.face_matrix()

    for seed in seeds + more:
        h = samples.make_holed_bunny(tmp, bunny, seed=seed)
        cases[seed] = h
        scan = {"vertices": h["vertices"], "faces": h["faces"]}
        tv, tf = h["original_vertices"], h["removed"]
        n0, k0 = len(h["vertices"]), len(h["faces"])
        t, nrep, _, res = ctx.measure(lambda scan=scan: run_fill(scan))
        lay = res["layers"][0]
        kept = np.array_equal(lay["vertices"][:n0], h["vertices"])
        ours = truth_to(tv, tf, lay["vertices"], lay["faces"][k0:])
        t_ml, nrep_ml, _, (mv, mf, msel) = ctx.measure(lambda h=h: meshlab(h))
        ml = truth_to(tv, tf, mv, mf[msel])
        ratios[seed] = ours[0] / ml[0]
        h["ours"], h["meshlab"] = (lay, ours), ((mv, mf, msel), ml)
        if seed not in seeds:
            continue
        floor = noise_floor(h, 0.05 * h["diagonal"])
        m = res["measures"]
        what = f"{len(h['centres'])} holes (seed {seed})"
        rows.append(
            [
                what,
                "fairspline `meshing_close_holes_fair_bspline()` (defaults)",
                f"{fmt_t(t)} (n={nrep})",
                f"{ours[0]:.5f}",
                f"{ours[1]:.5f}",
                f"{m['holes_left_open']}",
                "all kept, unmoved" if kept else "**moved**",
                f"{m['patch_faces']} faces",
            ]
        )
        rows.append(
            [
                what,
                "MeshLab `meshing_close_holes(maxholesize=100000)`",
                f"{fmt_t(t_ml)} (n={nrep_ml})",
                f"{ml[0]:.5f}",
                f"{ml[1]:.5f}",
                f"{loops(mf, len(mv))}",
                "all kept",
                f"{int(msel.sum())} faces",
            ]
        )
        if ctx.quick:  # the smoke test: the slow comparisons (7 s and 30 s a set) only in a full run
            continue
        t_r, n_r, _, (rv, rf, rsel) = ctx.measure(lambda h=h: meshlab(h, refine=True), reps=1)
        rr = truth_to(tv, tf, rv, rf[rsel])
        rows.append(
            [
                what,
                "MeshLab close holes, refined at the mesh's edge length, + Laplacian ×10 on the patch",
                f"{fmt_t(t_r)} (n={n_r})",
                f"{rr[0]:.5f}",
                f"{rr[1]:.5f}",
                f"{loops(rf, len(rv))}",
                "all kept",
                f"{int(rsel.sum())} faces",
            ]
        )
        t_p, n_p, _, (pv_, pf) = ctx.measure(lambda h=h: poisson(h), reps=1)
        pp = truth_to(tv, tf, pv_, pf)
        rows.append(
            [
                what,
                "MeshLab screened Poisson (depth 8) of the holed mesh",
                f"{fmt_t(t_p)} (n={n_p})",
                f"{pp[0]:.5f}",
                f"{pp[1]:.5f}",
                f"{loops(pf, len(pv_))}",
                f"all replaced: the holed mesh's vertices lie {vertices_to(h['vertices'], pv_, pf):.5f} RMS "
                "off its surface",
                f"{len(pf):,} faces in all",
            ]
        )
        rows.append(
            [
                what,
                "for scale, not a method: the truth about its own least-squares quartic",
                "—",
                f"{floor:.5f}",
                "—",
                "—",
                "—",
                "—",
            ]
        )
    met = all(ratios[s] <= 0.5 for s in seeds)
    ctx.target(
        "bunny, holes of 5 % of the diagonal: RMS truth → patches <= 0.5 × MeshLab's close holes (both hole sets)",
        met,
        ", ".join(f"seed {s}: {ratios[s]:.2f}×" for s in seeds),
    )
    # the scan case: face000 with the surface filter's mode=fill (the quick run: the generated range map)
    scan = read_scan(face000_path() if not ctx.quick else samples.make_rangemap(tmp)["path"])
    t_f, n_f, _, fres = ctx.measure(lambda: run_surface(scan, mode="fill"))
    fm = fres["measures"]
    flay = fres["layers"][0]
    kept_idx = np.flatnonzero(fres["scan_grid"].vertex_cell[:, 0] >= 0)
    d_face = vertices_to(scan["vertices"][kept_idx], flay["vertices"], flay["faces"])
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(scan["vertices"], scan["faces"].astype(np.int32)))
    t0 = time.perf_counter()
    ms.meshing_close_holes(maxholesize=100)
    t_mlf = time.perf_counter() - t0
    mm = ms.current_mesh()
    face_rows = [
        [
            "fairspline `surface --mode fill`",
            fmt_t(t_f) + f" (n={n_f})",
            f"{loops(scan['faces'], len(scan['vertices']))} → {fm['boundary_loops']} (holes left inside the "
            f"footprint: {fm['holes_left_open']})",
            f"{fm['vertices_kept']:,} of {len(scan['vertices']):,} kept unmoved ({fm['vertices_dropped']} in floating "
            f"islands dropped); RMS measured vertices → result {d_face:.3g} mm "
            f"({fm['vertices_without_faces']} the scan itself leaves without faces)",
            f"{fm['gaps']} gaps, {fm['filled_samples']:,} cells, {fm['patch_faces']:,} faces; largest window "
            f"{fm['largest_window'][0]} × {fm['largest_window'][1]}",
        ],
        [
            "MeshLab `meshing_close_holes(maxholesize=100)`",
            fmt_t(t_mlf) + " (n=1)",
            f"{loops(scan['faces'], len(scan['vertices']))} → {loops(mm.face_matrix(), mm.vertex_number())}",
            "all kept",
            f"{mm.face_number() - len(scan['faces']):,} faces added",
        ],
    ]
    # the pictures: one hole of the first set, close up, ours beside MeshLab's and the truth; and a cut
    h = cases[seeds[0]]
    lay, (ours_rms, _) = h["ours"]
    (mv, mf, msel), (ml_rms, _) = h["meshlab"]
    r = 0.05 * h["diagonal"]
    V0, F0 = h["original_vertices"], h["original_faces"]
    # the hole where MeshLab's flat patch is farthest from the truth: the most curved one
    lab = np.argmin(np.linalg.norm(V0[h["removed"]].mean(1)[:, None] - h["centres"][None], axis=2), axis=1)
    ml_face = np.argmin(np.linalg.norm(mv[mf[msel]].mean(1)[:, None] - h["centres"][None], axis=2), axis=1)
    per_hole = [
        truth_to(V0, h["removed"][lab == k], mv, mf[msel][ml_face == k], 5000)[0] for k in range(len(h["centres"]))
    ]
    pf = lay["faces"][len(h["faces"]) :]
    our_face = np.argmin(np.linalg.norm(lay["vertices"][pf].mean(1)[:, None] - h["centres"][None], axis=2), axis=1)
    per_hole_ours = [
        truth_to(V0, h["removed"][lab == k], lay["vertices"], pf[our_face == k], 5000)[0]
        for k in range(len(h["centres"]))
    ]
    worst = int(np.argmax(per_hole))
    c = h["centres"][worst]
    fn = np.cross(V0[F0[:, 1]] - V0[F0[:, 0]], V0[F0[:, 2]] - V0[F0[:, 0]])
    n = fn[np.linalg.norm(V0[F0].mean(1) - c, axis=1) < 2.4 * r].sum(0)
    n /= np.linalg.norm(n)
    side = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    view = -(np.cos(np.radians(60)) * n + np.sin(np.radians(60)) * side)  # a grazing look shows the shape
    patch_rgba, rest_rgba = [245, 175, 110, 255], [205, 205, 205, 255]

    def crop(v, f, patch, radius=2.4 * r):
        keep = np.linalg.norm(v[f].mean(1) - c, axis=1) < radius
        col = np.where(patch[keep][:, None], patch_rgba, rest_rgba).astype(np.uint8)
        return dict(vertices=v, faces=f[keep], face_colors=col)

    k0 = len(h["faces"])
    ours_patch = np.arange(len(lay["faces"])) >= k0
    removed_set = {tuple(sorted(t)) for t in h["removed"].tolist()}
    truth_patch = np.array([tuple(sorted(t)) in removed_set for t in F0.tolist()])
    ctx.render(
        [
            dict(
                crop(lay["vertices"], lay["faces"], ours_patch, radius=10.0),
                title="fairspline: the bunny with its 4 holes closed\n"
                f"(patches orange, one in view; RMS to the truth {ours_rms:.5f})",
            ),
            dict(
                crop(lay["vertices"], lay["faces"], ours_patch),
                title=f"fairspline: fair B-spline patch, close up (hole {worst + 1})",
            ),
            dict(crop(mv, mf, msel), title=f"MeshLab close holes, close up\n(all 4 holes: RMS {ml_rms:.5f})"),
            dict(crop(V0, F0, truth_patch), title="the truth: the faces that were cut out"),
        ],
        "fill_bunny.png",
        view=view,
        window=(2000, 560),
    )

    def cut(v, f):
        """Segments where the plane through c spanned by n and the hole's other tangent meets the faces."""
        t2 = np.cross(n, side)
        d = (v - c) @ t2
        T, D = v[f], d[f]
        segs = []
        for k in range(3):  # each edge crossing the plane gives a point; a face crossing it gives two
            a, b = k, (k + 1) % 3
            cross = D[:, a] * D[:, b] < 0
            w = D[:, a] / np.where(cross, D[:, a] - D[:, b], 1.0)
            segs.append(np.where(cross[:, None], T[:, a] + w[:, None] * (T[:, b] - T[:, a]), np.nan))
        P = np.stack(segs, 1)
        ok = np.isfinite(P[..., 0]).sum(1) == 2
        P = P[ok]
        P = np.stack([p[np.isfinite(p[:, 0])] for p in P])
        xy = np.stack([(P - c) @ side, (P - c) @ n], -1)
        near = (np.abs(xy[..., 0]).max(1) < 1.6 * r) & (np.abs(xy[..., 1]).max(1) < r)
        return xy[near]

    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(9, 3.6))
    for (v, f), colour, width, label in (
        ((V0, F0[truth_patch]), "black", 2.2, "the truth (faces cut out)"),
        ((V0, F0[~truth_patch]), "grey", 1.5, "the mesh around the hole"),
        ((lay["vertices"], lay["faces"][ours_patch]), "tab:orange", 1.5, "fairspline patch"),
        ((mv, mf[msel]), "tab:blue", 1.5, "MeshLab close holes"),
    ):
        ax.add_collection(LineCollection(cut(v, f), colors=colour, linewidths=width, label=label))
    ax.autoscale()
    ax.set_xlabel("across the hole (mesh units; the hole's radius is 0.05)")
    ax.set_ylabel("height along its normal")
    ax.set_title(
        f"a cut through hole {worst + 1} of seed {seeds[0]} (heights exaggerated "
        f"{np.ptp(ax.get_xlim()) / np.ptp(ax.get_ylim()) * 3.6 / 9:.0f}x)"
    )
    ax.legend(loc="lower center", fontsize=8, ncol=4)
    fig.tight_layout()
    ctx.savefig(fig, "fill_cut.png")
    peer_rows, peer, absent = fill_peers(ctx, tmp)
    first = [
        (m, os.path.join(tmp, f"{m.split('.')[0]}_1.off"))
        for m in ("bunny.obj", "cow.obj", "bone.ply", "ant.ply", "nut.ply")
    ]
    load = os.getloadavg()
    floor_rows, floor = fill_floor(tmp, [(m, p) for m, p in first if os.path.exists(p)])
    peer_methods = [m for m in ("cgal", "meshlib", "meshlab") if m not in absent]

    def got(mesh, m, key):
        return peer[mesh, m][key] if (mesh, m) in peer else float("nan")

    meshes = sorted(
        {k[0] for k in peer}, key=lambda x: ["bunny.obj", "cow.obj", "bone.ply", "ant.ply", "nut.ply"].index(x)
    )
    every = all(
        got(x, "fairspline", "closed") >= max([got(x, m, "closed") for m in peer_methods] or [0])
        and got(x, "fairspline", "edges") == 0
        and not peer[x, "fairspline"]["moved"]
        for x in meshes
    )
    ctx.target(
        "random disc holes: every hole a peer closes is closed, 0 boundary edges left, input vertices unmoved",
        every,
        ", ".join(
            f"{x}: {got(x, 'fairspline', 'closed')}/{peer[x, 'fairspline']['holes']}, "
            f"{got(x, 'fairspline', 'edges')} edges"
            for x in meshes
        ),
    )
    if "cgal" in peer_methods:
        for x, bound in (("bunny.obj", 1.0), ("bone.ply", 1.0), ("cow.obj", 1.2), ("ant.ply", 1.2)):
            if (x, "cgal") in peer:
                r = got(x, "fairspline", "rms") / got(x, "cgal", "rms")
                ctx.target(f"{x}: RMS to the truth <= {bound:g} x CGAL fair C2's", r <= bound, f"{r:.2f}x")
        # side by side, best of 5 (the floor table), where the peer table's single runs are noisier
        ratio = {x: floor["fairspline fill", x][0] / floor["CGAL", x][0] for x in meshes if ("CGAL", x) in floor}
        slowest = max(ratio, key=ratio.get)
        ctx.target(
            "time per mesh (whole process, best of 5 side by side) <= 2 x CGAL's",
            ratio[slowest] <= 2.0,
            ", ".join(f"{x} {r:.1f}x" for x, r in ratio.items()) + f" (worst {slowest})",
        )
    if ("nut.ply", "fairspline") in peer:
        e = got("nut.ply", "fairspline", "rms") / 100
        ctx.target(
            "nut.ply, holes in flat facets: exact to 1e-9 of the diagonal", e <= 1e-9, f"RMS {e:.1e} of the diagonal"
        )
    ctx.section(
        "7. Closing holes in a mesh",
        [
            "Data: pymeshlab's `bunny.obj` (closed, 28,088 vertices, bounding-box diagonal 1.0, median edge 0.0062). "
            "`sample_scans/make_samples.py:punch_holes` cuts 4 discs of faces of radius 5 % of the diagonal at "
            "smooth, well separated spots (one sheet of surface within 1.6 radii, face normals within 35° of their "
            "mean, spots 4 radii apart); the cut faces are the truth. Error: distance from 20,000 samples on the "
            "truth to the patches (ours: the added faces; MeshLab close holes: its added, selected faces; Poisson: "
            "its whole surface), pymeshlab `get_hausdorff_distance`, in mesh units. Times: the filter alone "
            "(median of n). The last row of each set is for scale, not a method: the RMS of the truth about a "
            "least-squares quartic height field fitted to the truth disc and its surroundings (1.4 radii), i.e. the "
            "truth's own detail at scales below the hole, which a smooth fill from the rim cannot know (it is not "
            "a bound: the quartic is global, a patch is local).",
            table(
                [
                    "holes",
                    "method",
                    "time",
                    "RMS to truth",
                    "max to truth",
                    "holes left open",
                    "measured vertices",
                    "added",
                ],
                rows,
            ),
            "More hole sets (fairspline defaults vs MeshLab close holes, RMS ratio): "
            + ", ".join(f"seed {s}: {ratios[s]:.2f}×" for s in seeds + more)
            + ".",
            "![the bunny closed; one hole, ours beside MeshLab's close holes and the truth](docs/bench/fill_bunny.png)",
            "![a cut through that hole: the truth, our patch, MeshLab's](docs/bench/fill_cut.png)",
            f"Per hole of seed {seeds[0]}, RMS to the truth, ours / MeshLab's close holes: "
            + ", ".join(f"{a:.5f} / {b:.5f}" for a, b in zip(per_hole_ours, per_hole))
            + f"; the pictures show hole {worst + 1}, the most curved (MeshLab's largest error).",
            "Random disc holes in five meshes, every method as a whole process (Python start-up, reading the "
            "holed mesh as OFF, closing every hole, writing the result), one run each. Holes: discs of faces "
            "(centroid within r of a random face's centroid, r a share of the bounding-box diagonal), kept where "
            "they form one piece whose removal adds one simple boundary loop: bunny.obj 4 × 5 % and cow.obj "
            "3 × 5 % (seeds 1-3), bone.ply one each of 15, 10 and 5 %, pyvista's ant.ply 3 × 5 % (both ship in "
            "the pyvista wheel), nut.ply 3 × 6 % inside flat facets (the cut faces and every face touching them "
            "in one plane). Error: RMS distance from 4000 area-weighted random points on the cut faces to the "
            "result mesh (pymeshlab), in % of the diagonal; closed: holes none of whose rim edges is a boundary "
            "edge afterwards; boundary edges: those left in the result; unmoved: the input vertices within 1e-5 "
            "of the diagonal (CGAL writes 6 digits). Time: median over a mesh's hole sets."
            + (f" Not installed, so not run: {', '.join(absent)}." if absent else ""),
            table(
                [
                    "mesh (hole sets)",
                    "method",
                    "closed",
                    "boundary edges left",
                    "input vertices",
                    "RMS to truth (% diag)",
                    "time per mesh",
                    "failures",
                ],
                peer_rows,
            ),
            "The floor of a whole-process fill, side by side (the first hole set of each mesh; the runs "
            f"interleaved, best of 5; CPU is the child's user + system time; load average at the start "
            f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}; one BLAS thread):",
            table(["process", "mesh", "best wall", "best CPU", "fairspline / CGAL"], floor_rows),
            f"The scan case: {'face000' if not ctx.quick else 'the generated range map (quick run)'} through the "
            "surface filter with `mode=fill` (the scan's own vertices and faces "
            "kept; each gap of the footprint filled from a window of the grid), against MeshLab's close holes on "
            "the same scan (boundary loops walked through the faces' fans, so loops touching at a vertex count apart):",
            table(["pipeline", "time", "boundary loops", "measured vertices", "added"], face_rows),
        ],
    )

    shutil.rmtree(tmp, ignore_errors=True)

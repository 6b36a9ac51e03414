# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: the fill's per-hole method choice (section 7's appendix): every candidate patch of
every bunny hole against CGAL's, and a leave-rings-out cross-validation as a predictor of the best."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import numpy as np

from .common import table
from .fill import _PEER_CODE, _compact, _peer_available, random_disc_holes, sample_triangles, write_off

METHODS = ("spline", "disc", "faired")


def point_triangle_distance(P, T):
    """Distance from each point of ``P`` (n, 3) to the nearest triangle of ``T`` (k, 3, 3): each
    triangle's closest point by its Voronoi regions (Ericson, Real-Time Collision Detection, 5.1.5)."""
    best = np.full(len(P), np.inf)
    for s in range(0, len(T), 128):
        a, b, c = (T[s : s + 128, i][None] for i in range(3))
        p = P[:, None]
        ab, ac = b - a, c - a
        d1, d2 = (ab * (p - a)).sum(-1), (ac * (p - a)).sum(-1)
        d3, d4 = (ab * (p - b)).sum(-1), (ac * (p - b)).sum(-1)
        d5, d6 = (ab * (p - c)).sum(-1), (ac * (p - c)).sum(-1)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        den = np.where(va + vb + vc == 0, 1.0, va + vb + vc)
        q = a + ab * (vb / den)[..., None] + ac * (vc / den)[..., None]

        def ratio(x, y):
            return (x / np.where(x + y == 0, 1.0, x + y))[..., None]

        for m, x in (
            ((va <= 0) & (d4 >= d3) & (d5 >= d6), b + ratio(d4 - d3, d5 - d6) * (c - b)),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ratio(d2, -d6) * ac),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ratio(d1, -d3) * ab),
            ((d6 >= 0) & (d5 <= d6), np.broadcast_to(c, q.shape)),
            ((d3 >= 0) & (d4 <= d3), np.broadcast_to(b, q.shape)),
            ((d1 <= 0) & (d2 <= 0), np.broadcast_to(a, q.shape)),
        ):
            q = np.where(m[..., None], x, q)
        best = np.minimum(best, np.linalg.norm(p - q, axis=-1).min(1))
    return best


def _fit(method, V, F, loop, adjacency, p):
    """One candidate patch of a hole as triangles (k, 3, 3), or None where the method refuses it."""
    from fairspline.app import holes as H
    from fairspline.core.errors import FairsplineError

    try:
        if method == "spline":
            nv, nf, _, _ = H._patch(V, F, loop, adjacency, p, len(V))
        elif method == "disc":
            nv, nf, _, _ = H._disc_patch(V, F, loop, adjacency, p, len(V))
        else:
            nv, nf, _, _ = H._faired(V, F, loop, adjacency, p, len(V), 3, "faired", 0.0)
    except (FairsplineError, RuntimeError):
        return None
    return np.concatenate([V, nv])[nf]


def holdout(V, F, loop, p, depth):
    """The hole grown by ``depth`` rings of faces: (a local piece of the mesh without them, its
    adjacency, the grown rim, the hidden points: the hidden faces' vertices inside the grown rim and
    their centroids), or None where the grown hole is no simple loop."""
    from fairspline.core.meshtopo import boundary_loops, faces_within, vertex_adjacency, vertex_rings

    dist = vertex_rings(F, len(V), loop, max(int(p["rings"]), 3) + 3 + depth)
    local = F[faces_within(F, dist)]
    dl = dist[local]
    hidden = ((dl >= 0) & (dl < depth)).any(1)
    rest = local[~hidden]
    ring = np.zeros(len(V), bool)
    ring[local[hidden].ravel()] = True
    inside = ring.copy()
    inside[rest.ravel()] = False
    ring[inside] = False
    grown = [lp for lp in boundary_loops(rest, len(V)) if ring[lp].all()] if len(rest) else []
    if len(grown) != 1 or len(set(grown[0].tolist())) != len(grown[0]) or len(grown[0]) < 4:
        return None
    pts = np.concatenate([V[inside], V[local[hidden]].mean(1)])
    return rest, vertex_adjacency(rest, len(V)), grown[0], pts


def bench_fill_choice(ctx):
    from fairspline.app import catalogue as filters
    from fairspline.core.meshtopo import mesh_topology, simple_loops, vertex_adjacency
    from fairspline.io import read_scan
    from fairspline.io.sample_data import pymeshlab_sample

    seeds = (1, 2, 3, 4, 5, 6) if not ctx.quick else (1,)  # 1-3: section 7's peer table; 4-6: held out
    p = filters.check_params(filters.FILL, {"max_hole_size": 0})
    s = read_scan(pymeshlab_sample("bunny.obj"))
    V, F = _compact(np.asarray(s["vertices"], float), np.asarray(s["faces"], np.int64))
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    tmp = tempfile.mkdtemp(prefix="fairspline-bench-choice-")
    cgal = _peer_available("cgal")
    rows, recs = [], []
    for seed in seeds:
        Vh, Fh, holes = random_disc_holes(V, F, (0.05,) * 4, seed)
        if cgal:
            src, dst = os.path.join(tmp, f"b{seed}.off"), os.path.join(tmp, f"b{seed}.cgal.off")
            write_off(src, Vh, Fh)
            subprocess.run([sys.executable, "-c", _PEER_CODE["cgal"], src, dst], check=True, capture_output=True)
            c = read_scan(dst)
            cv, cf = np.asarray(c["vertices"], float), np.asarray(c["faces"], np.int64)

            def key(A):
                return (np.sort(A, 1) * np.array([1, 1 << 20, 1 << 40])).sum(1)

            cgal_faces = cf[~np.isin(key(cf), key(Fh))]
        adjacency = vertex_adjacency(Fh, len(Vh))
        rims = [pc for lp in mesh_topology(Fh, len(Vh)).loops for pc in simple_loops(lp)]
        rng = np.random.default_rng(seed)
        for k, T in enumerate(holes):
            pts = sample_triangles(T, 1000, rng)
            centre = T.mean((0, 1))
            loop = min(rims, key=lambda lp: np.linalg.norm(Vh[lp].mean(0) - centre))
            r = np.linalg.norm(Vh[loop] - centre, axis=1).max()
            around = Vh[Fh[np.linalg.norm(Vh[Fh].mean(1) - centre, axis=1) < 2 * r]]

            def err(tris, pts=pts, around=around):
                d = point_triangle_distance(pts, np.concatenate([tris, around]))
                return 100 * float(np.sqrt(np.mean(d**2))) / diag

            rec = {"seed": seed, "hole": k + 1}
            for m in METHODS:
                tris = _fit(m, Vh, Fh, loop, adjacency, p)
                rec[m] = None if tris is None else err(tris)
            if cgal:
                near = cgal_faces[np.linalg.norm(cv[cgal_faces].mean(1) - centre, axis=1) < 2 * r]
                rec["cgal"] = err(cv[near])
            for depth in (1, 2):
                ho = holdout(Vh, Fh, loop, p, depth)
                for m in METHODS:
                    tris = None if ho is None or rec[m] is None else _fit(m, Vh, ho[0], ho[2], ho[1], p)
                    hidden = None if tris is None else point_triangle_distance(ho[3], tris)
                    rec[f"cv{depth}_{m}"] = None if hidden is None else 100 * float(np.sqrt(np.mean(hidden**2))) / diag
            recs.append(rec)
            print(f"  fill_choice {rec}", flush=True)

    def pick(rec, score):
        known = {m: score(m) for m in METHODS if rec[m] is not None and score(m) is not None}
        first = next(m for m in METHODS if rec[m] is not None)
        return min(known, key=known.get) if known else first

    rules = {
        "the order (spline > disc > faired)": lambda r: next(m for m in METHODS if r[m] is not None),
        "hold-out, 1 ring hidden": lambda r: pick(r, lambda m: r[f"cv1_{m}"]),
        "hold-out, 2 rings hidden": lambda r: pick(r, lambda m: r[f"cv2_{m}"]),
        "oracle (the best per hole)": lambda r: pick(r, lambda m: r[m]),
    }

    def f(x):
        return "—" if x is None else f"{x:.3f}"

    for r in recs:
        rows.append(
            [f"seed {r['seed']} hole {r['hole']}"]
            + [f(r[m]) for m in METHODS]
            + [f(r.get("cgal"))]
            + ["/".join(f(r[f"cv{d}_{m}"]) for m in METHODS) for d in (1, 2)]
            + [rules[k](r) for k in list(rules)[:3]]
        )
    summary = []
    for group in ((1, 2, 3), (4, 5, 6)):
        rs = [r for r in recs if r["seed"] in group]
        if not rs:
            continue
        base = np.sqrt(np.mean([r["cgal"] ** 2 for r in rs])) if cgal else None
        for name, rule in rules.items():
            e = float(np.sqrt(np.mean([r[rule(r)] ** 2 for r in rs])))
            summary.append([f"seeds {group[0]}-{group[-1]}", name, f"{e:.4f}", f"{e / base:.3f}x" if base else "—"])
        if base:
            summary.append([f"seeds {group[0]}-{group[-1]}", "CGAL fair C2", f"{base:.4f}", "1x"])
    ctx.section(
        "7a. Closing holes: the method per hole",
        [
            f"`scripts/bench --only fill_choice` (bunny.obj, 4 random 5 % holes, seeds {', '.join(map(str, seeds))}; "
            "seeds 1-3 are the holes of section 7's peer table, 4-6 others). "
            "Per hole, in-process: the RMS distance (% of the diagonal) "
            "from 1000 area-weighted points of the cut faces to each candidate patch (with the holed mesh's "
            "faces around it) and to CGAL's (its added faces near the hole). The hold-out columns: the hole "
            "grown by 1 or 2 rings of faces, each method fitted to the rings beyond, and the RMS distance of "
            "the hidden faces' inner vertices and centroids to that patch (spline/disc/faired; — where the "
            "method refuses the grown hole).",
            table(
                (
                    "hole",
                    "spline",
                    "disc",
                    "faired",
                    "CGAL",
                    "hold-out 1",
                    "hold-out 2",
                    "order",
                    "by hold-out 1",
                    "by hold-out 2",
                ),
                rows,
            ),
            table(("holes", "rule", "RMS to truth (% diag)", "vs CGAL"), summary),
        ],
    )

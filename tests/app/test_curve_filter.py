# SPDX-License-Identifier: GPL-3.0-or-later
"""The curve filter on real meshes: face000's boundary loop at its pinch vertices, closed meshes and
point clouds refused with a clear error, and finite curvature and torsion in the written PLY."""

import os
import subprocess
import sys

import numpy as np
import pytest

from fairspline import FairsplineError, io
from fairspline.app import pipeline
from fairspline.core import meshtopo


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def _border_edges(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return uniq[count == 1]


def _distance_to_segments(q, a, b, step=0.02):
    """Distance of each point of q to the segments a[i]-b[i], from below by at most step / 2: the
    segments sampled every ``step`` (an upper bound of the distance, so a bound checked on it holds)."""
    from scipy.spatial import cKDTree

    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step)).astype(int)
    seg = np.repeat(np.arange(len(a)), n + 1)
    t = np.concatenate([np.linspace(0, 1, k + 1) for k in n])
    samples = a[seg] + t[:, None] * (b - a)[seg]
    return cKDTree(samples).query(q)[0]


def _same_fan(faces, v, e1, e2):
    """Whether boundary edges e1 = (x, v) and e2 = (v, y) bound the same fan of faces around v: faces at v
    joined across the edges at v that two of them share (union-find, independent of the filter's walk)."""
    around = np.flatnonzero((faces == v).any(axis=1))
    parent = {int(f): int(f) for f in around}

    def root(x):
        while parent[x] != x:
            x = parent[x]
        return x

    by_edge = {}
    for f in around:
        for w in faces[f]:
            if w != v:
                by_edge.setdefault(int(w), []).append(int(f))
    for fs in by_edge.values():
        for g in fs[1:]:
            parent[root(g)] = root(fs[0])
    f1 = [f for f in by_edge[int(e1[0])]]
    f2 = [f for f in by_edge[int(e2[1])]]
    return root(f1[0]) == root(f2[0])


@pytest.fixture(scope="module")
def face(face000_path):
    return io.read_scan(face000_path)


def test_face000_boundary_loop_follows_the_faces_at_pinch_vertices(face):
    faces, v = face["faces"], face["vertices"]
    border = _border_edges(faces)
    deg = np.bincount(border.ravel(), minlength=len(v))
    pinches = np.flatnonzero(deg > 2)
    assert len(pinches) == 6  # vertices shared by two boundary loops, the case the filter got wrong
    pts, source, closed = pipeline.polyline(face)
    assert source == "boundary" and closed and np.array_equal(pts[0], pts[-1])
    loops = meshtopo.boundary_loops(faces, len(v))
    assert sum(len(lp) for lp in loops) == len(border)  # every boundary edge in exactly one loop
    lengths = [np.linalg.norm(np.diff(v[np.r_[lp, lp[:1]]], axis=0), axis=1).sum() for lp in loops]
    loop = loops[int(np.argmax(lengths))]
    assert np.array_equal(pts, v[np.r_[loop, loop[:1]]])
    steps = np.sort(np.c_[loop, np.roll(loop, -1)], axis=1)
    known = {tuple(e) for e in border.tolist()}
    assert all(tuple(e) in known for e in steps.tolist())  # each step is a boundary edge of the scan: no chord
    assert len({tuple(e) for e in steps.tolist()}) == len(steps)  # none twice
    k = len(loop)
    visits = [i for i in range(k) if loop[i] in set(pinches.tolist())]
    assert visits  # the outer loop passes pinch vertices ...
    for i in visits:  # ... and at each it leaves through the fan it came in by
        assert _same_fan(faces, loop[i], (loop[i - 1], loop[i]), (loop[i], loop[(i + 1) % k]))


def test_face000_curve_lies_on_the_boundary(face000_path, tmp_path):
    out = tmp_path / "curve.ply"
    r = _cli("-q", "curve", face000_path, "-o", out)
    assert r.returncode == 0, r.stderr
    c = io.read_scan(out)
    raw = io.read_scan(face000_path)
    border = _border_edges(raw["faces"])
    d = _distance_to_segments(c["vertices"], raw["vertices"][border[:, 0]], raw["vertices"][border[:, 1]])
    print(
        f"curve to the scan's boundary edges: median {np.median(d):.3f}, p95 {np.percentile(d, 95):.3f}, "
        f"max {d.max():.3f} mm"
    )
    assert d.max() < 2.0  # a fair interpolant of the loop; the chord across the face was 39 mm off
    props = c["vertex_properties"]
    for key in ("quality", "curve_curvature", "curve_torsion"):
        assert np.all(np.isfinite(props[key])), key
    # a closed curve: a cycle of edges without a seam vertex, its closing edge as long as the others
    e, w = c["edges"], c["vertices"]
    assert len(e) == len(w) and np.array_equal(np.sort(e.ravel()), np.repeat(np.arange(len(w)), 2))
    steps = np.linalg.norm(w[e[:, 1]] - w[e[:, 0]], axis=1)
    closing = steps[(e[:, 0] == len(w) - 1) & (e[:, 1] == 0)]
    assert len(closing) == 1 and closing[0] <= 3 * np.median(steps)


def test_pinched_quads_give_two_loops():
    # two unit squares (two triangles each) touching at vertex 2; the second is larger
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [3, 1, 0], [3, 3, 0], [1, 3, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 6]])
    loops = meshtopo.boundary_loops(f, len(v))
    assert sorted(sorted(lp.tolist()) for lp in loops) == [[0, 1, 2, 3], [2, 4, 5, 6]]
    pts, source, closed = pipeline.polyline({"vertices": v, "faces": f})
    assert source == "boundary" and closed
    assert sorted(map(tuple, pts[:-1].tolist())) == sorted(map(tuple, v[[2, 4, 5, 6]].tolist()))
    # orientation follows the faces (counter-clockwise seen from +z)
    x, y = pts[:, 0], pts[:, 1]
    assert 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) == pytest.approx(4.0)


def test_an_edge_cycle_is_a_loop():
    t = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    v = np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]
    e = np.c_[np.arange(30), (np.arange(30) + 1) % 30]
    pts, source, closed = pipeline.polyline({"vertices": v, "edges": e})
    assert source == "edges" and closed and len(pts) == 31 and np.array_equal(pts[0], pts[-1])
    out = pipeline.run_curve({"vertices": v, "edges": e})
    assert out["fit"].curve.closed and out["measures"]["closed"] and out["measures"]["points"] == 30
    # a closed fair interpolant of a circle's points: radius 1 all round, the seam included
    r = np.linalg.norm(out["layers"][0]["vertices"][:, :2], axis=1)
    assert np.abs(r - 1).max() < 1e-3
    pts, _, closed = pipeline.polyline({"vertices": v, "edges": e[:-1]})
    assert not closed and len(pts) == 30


def _closed_and_clouds(bunny_path):
    from fairspline.io.sample_data import pymeshlab_sample

    bunny = io.read_scan(bunny_path)
    cube = io.read_scan(pymeshlab_sample("cube.obj"))
    return {
        "bunny": bunny,
        "cube": cube,
        "bunny points": dict(bunny, faces=None),
        "cube points": dict(cube, faces=None),
    }


@pytest.mark.parametrize("name", ["bunny", "cube", "bunny points", "cube points"])
def test_no_boundary_and_no_edges_is_a_clear_error(bunny_path, name):
    scan = _closed_and_clouds(bunny_path)[name]
    with pytest.raises(FairsplineError) as e:
        pipeline.run_curve(scan)
    msg = str(e.value)
    assert "closed" in msg if "points" not in name else "not in polyline order" in msg, msg
    assert "source=vertex_order" in msg and "edge layer" in msg


def test_closed_mesh_through_the_cli_exits_2(bunny_path, tmp_path):
    r = _cli("curve", bunny_path, "-o", tmp_path / "c.ply")
    assert r.returncode == 2 and "closed" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not os.path.exists(tmp_path / "c.ply")


def test_face000_vertices_as_a_point_cloud_are_refused(face):
    with pytest.raises(FairsplineError, match="not in polyline order"):
        pipeline.polyline(dict(face, faces=None))
    pts, source, _ = pipeline.polyline(dict(face, faces=None), "vertex_order")  # asked for: the user's call
    assert source == "vertex_order" and len(pts) == len(face["vertices"])


def test_sampled_curves_pass_the_polyline_order_test():
    rng = np.random.default_rng(3)
    s = np.sort(rng.random(200)) * 10  # uneven spacing
    helix = np.c_[np.cos(s), np.sin(s), 0.3 * s] + rng.normal(0, 0.01, (200, 3))
    gap = np.delete(helix, np.s_[80:120], axis=0)  # a long gap, what ADP is for
    for pts in (helix, gap):
        assert pipeline._in_polyline_order(pts) >= pipeline._ORDERED_SHARE
        assert pipeline.polyline({"vertices": pts, "faces": None})[1] == "vertex_order"


def test_straight_space_curve_has_zero_torsion_not_nan(tmp_path):
    # a straight edge along the x axis (as in CAD meshes): r' x r'' vanishes, torsion is undefined
    x = np.arange(12.0) ** 1.1
    v = np.c_[x, np.zeros(12), np.zeros(12)]
    src = io.write_mesh(tmp_path / "line.ply", v, None, edges=np.c_[np.arange(11), np.arange(1, 12)])
    r = _cli("-q", "curve", src, "-o", tmp_path / "c.ply")
    assert r.returncode == 0, r.stderr
    props = io.read_scan(tmp_path / "c.ply")["vertex_properties"]
    assert np.all(np.isfinite(props["curve_torsion"])) and np.all(props["curve_torsion"] == 0)
    assert np.all(np.isfinite(props["curve_curvature"]))

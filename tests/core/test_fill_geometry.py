# SPDX-License-Identifier: GPL-3.0-or-later
"""The numeric pieces of hole filling, against independent computations: the planar triangulation
(matplotlib's point-in-polygon, exact integer segment tests, lifted-paraboloid determinants), the mesh
topology (edge counts with a Counter, BFS distances from scipy.sparse.csgraph), triangle crossings (a
segment-plane formulation) and the lattice completion of a range map."""

from collections import Counter

import numpy as np
import pytest
from matplotlib.path import Path
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from fairspline.core.intersect import triangles_cross
from fairspline.core.meshtopo import boundary_loops, faces_within, mesh_topology, vertex_rings
from fairspline.core.tessellate import grid_faces, lattice_fill
from fairspline.core.triangulate import (
    distance_to_polygon,
    lattice_points,
    points_in_polygon,
    polygon_is_simple,
    triangulate_polygon,
)


def star(n, seed, wobble=0.6):
    rng = np.random.default_rng(seed)
    th = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = 1.0 + wobble * rng.uniform(-1, 1, n)
    return np.c_[r * np.cos(th), r * np.sin(th)]


def u_shape(k=12):
    """A U whose two arms are deep: points in one arm cannot be reached from the other by a straight walk."""
    outer = [(0, 0), (3, 0), (3, 4), (2, 4), (2, 1), (1, 1), (1, 4), (0, 4)]
    pts = []
    for (x0, y0), (x1, y1) in zip(outer, outer[1:] + outer[:1]):
        for t in np.linspace(0, 1, k, endpoint=False):
            pts.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
    return np.array(pts, float)


POLYGONS = [
    ("star", star(40, 1)),
    ("star-cw", star(60, 2)[::-1]),
    ("circle", star(50, 3, wobble=0.0)),
    ("spiky", star(120, 4, wobble=0.9)),
    ("U", u_shape()),
    ("triangle", np.array([[0, 0], [1, 0], [0, 1.0]])),
]


def _area(P, T):
    a, b, c = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


@pytest.mark.parametrize("name,poly", POLYGONS, ids=[n for n, _ in POLYGONS])
def test_triangulation_covers_the_polygon_edge_for_edge(name, poly):
    edge = float(np.mean(np.linalg.norm(np.roll(poly, -1, 0) - poly, axis=1)))
    pts = lattice_points(poly, edge)
    T = triangulate_polygon(poly, pts)
    P = np.vstack([poly, pts])
    n, m = len(poly), len(pts)
    assert T.shape == (n - 2 + 2 * m, 3)
    area = _area(P, T)
    assert (area > 0).all()
    q = np.roll(poly, -1, 0)
    ref = abs(0.5 * np.sum(poly[:, 0] * q[:, 1] - poly[:, 1] * q[:, 0]))  # shoelace, written independently
    assert abs(area.sum() - ref) <= 1e-9 * ref
    uses = Counter((int(a), int(b)) for t in T for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])))
    assert max(uses.values()) == 1  # no directed edge twice: no overlap, consistent orientation
    for i in range(n):  # every rim edge exactly once, the others (interior) once each way
        j = (i + 1) % n
        assert ((i, j) in uses) != ((j, i) in uses)
    for a, b in uses:
        rim = (b - a) % n in (1, n - 1) and a < n and b < n
        assert rim or (b, a) in uses
    assert set(np.unique(T)) == set(range(n + m))  # every interior point is a vertex


@pytest.mark.parametrize("name,poly", POLYGONS, ids=[n for n, _ in POLYGONS])
def test_triangulation_is_constrained_delaunay(name, poly):
    """Every interior edge is locally Delaunay: the vertex across it is not inside the circle of its
    triangle (the lifted-paraboloid determinant, via numpy.linalg.det)."""
    edge = float(np.mean(np.linalg.norm(np.roll(poly, -1, 0) - poly, axis=1)))
    pts = lattice_points(poly, 0.8 * edge)
    T = triangulate_polygon(poly, pts)
    P = np.vstack([poly, pts])
    third = {}
    for t in T:
        for k in range(3):
            third[(int(t[k]), int(t[(k + 1) % 3]))] = int(t[(k + 2) % 3])
    scale = float(np.ptp(P, axis=0).max())
    for (a, b), c in third.items():
        d = third.get((b, a))
        if d is None:
            continue
        M = np.array([[*P[v], P[v] @ P[v], 1.0] for v in (a, b, c, d)])
        assert np.linalg.det(M) <= 1e-9 * scale**4, (a, b, c, d)


def test_points_in_polygon_and_distances_match_independent_references():
    rng = np.random.default_rng(7)
    for _, poly in POLYGONS:
        q = rng.uniform(poly.min(0) - 0.2, poly.max(0) + 0.2, (300, 2))
        ref = Path(poly).contains_points(q)
        d = distance_to_polygon(q, poly)
        ours = points_in_polygon(q, poly)
        clear = d > 1e-9
        np.testing.assert_array_equal(ours[clear], ref[clear])
        # distance: the nearest of 200 samples per edge is at most half a sample step farther
        t = np.linspace(0, 1, 201)
        seg = (poly[:, None] + t[None, :, None] * (np.roll(poly, -1, 0) - poly)[:, None]).reshape(-1, 2)
        brute = np.sqrt(((q[:, None] - seg[None]) ** 2).sum(-1)).min(1)
        step = np.linalg.norm(np.roll(poly, -1, 0) - poly, axis=1).max() / 200
        assert np.all(d <= brute + 1e-12) and np.all(brute - d <= step)


def _segments_meet_exact(p, q, r, s):
    """Closed segments pq and rs meet (exact integer orientation tests)."""

    def o(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (v > 0) - (v < 0)

    def on(a, b, c):
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    o1, o2, o3, o4 = o(p, q, r), o(p, q, s), o(r, s, p), o(r, s, q)
    if o1 != o2 and o3 != o4:
        return True
    return any(
        x == 0 and on(*seg, c) for x, seg, c in ((o1, (p, q), r), (o2, (p, q), s), (o3, (r, s), p), (o4, (r, s), q))
    )


def test_polygon_is_simple_matches_exact_brute_force():
    rng = np.random.default_rng(11)
    seen = Counter()
    for _ in range(300):
        n = int(rng.integers(3, 9))
        pts = [tuple(int(x) for x in rng.integers(0, 6, 2)) for _ in range(n)]
        simple = len(set(pts)) == n
        for i in range(n):
            for j in range(i + 1, n):
                if j == i + 1 or (i == 0 and j == n - 1):
                    continue
                if _segments_meet_exact(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                    simple = False
        # adjacent edges must meet only at their shared vertex (no fold-back along a line)
        for i in range(n):
            a, b, c = pts[i - 1], pts[i], pts[(i + 1) % n]
            cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
            dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
            if cross == 0 and dot < 0:
                simple = False
        seen[simple] += 1
        assert polygon_is_simple(np.array(pts, float)) == simple, pts
    assert seen[True] > 20 and seen[False] > 20


def test_simplicity_and_triangulation_do_not_depend_on_units():
    """Scaled by 1e-6 and moved 1e3 away, or scaled by 1e6, the polygons stay simple and triangulate
    (the tolerances are relative to the polygon's size), the same way where no four points are
    cocircular (the circle and the U's collinear sides may be split either way)."""
    bowtie = np.array([[0, 0], [1, 1], [1, 0], [0, 1.0]])
    for scale, shift in ((1e-6, 1e3), (1e6, 0.0)):
        assert not polygon_is_simple(bowtie * scale + shift)
        for name, poly in POLYGONS:
            assert polygon_is_simple(poly)
            moved = poly * scale + shift
            assert polygon_is_simple(moved)
            T = triangulate_polygon(moved)
            area = _area(poly, T)
            assert (area > 0).all() and abs(area.sum() - abs(_area(poly, triangulate_polygon(poly)).sum())) < 1e-9
            if name not in ("circle", "U"):
                np.testing.assert_array_equal(T, triangulate_polygon(poly))


# ------------------------------------------------------------------------------------------------
# mesh topology
# ------------------------------------------------------------------------------------------------
def lattice_mesh(nu, nv, hole=None):
    keep = np.ones((nu, nv), bool)
    if hole is not None:
        keep[hole] = False  # cells whose quads go: remove the quads touching them
    F = grid_faces(np.ones((nu, nv), bool))
    idx = np.arange(nu * nv).reshape(nu, nv)
    if hole is not None:
        F = F[keep.ravel()[F].all(axis=1)]
    I, J = np.meshgrid(np.arange(nu, dtype=float), np.arange(nv, dtype=float), indexing="ij")
    return np.stack([I.ravel(), J.ravel(), np.zeros(nu * nv)], 1), F, idx


def test_loops_run_the_way_their_faces_do():
    V, F, idx = lattice_mesh(12, 10, hole=(slice(4, 7), slice(3, 6)))
    topo = mesh_topology(F, len(V))
    uses = Counter(tuple(sorted(e)) for t in F for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])))
    border = {e for e, c in uses.items() if c == 1}
    half = {(int(a), int(b)) for t in F for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    walked = set()
    for loop in topo.loops:
        for a, b in zip(loop, np.roll(loop, -1)):
            assert (int(a), int(b)) in half  # the loop runs each boundary edge the way its face does
            walked.add(tuple(sorted((int(a), int(b)))))
    assert walked == border and len(topo.loops) == 2  # the outer border and the hole
    assert not len(topo.nonmanifold_edges) and not len(topo.misoriented_edges) and not len(topo.bad_rim_vertices)
    assert len(boundary_loops(F)) == 2


def test_defects_are_found():
    V, F, _ = lattice_mesh(6, 6)
    extra = np.array([[0, 7, 20]])  # a third face on the diagonal 0-7 of the first quad
    topo = mesh_topology(np.r_[F, extra], len(V))
    assert np.sort(topo.nonmanifold_edges, 1).tolist() == [[0, 7]]
    bowtie = np.array([[0, 1, 2], [0, 3, 4]])  # two triangles meeting at vertex 0 only
    assert 0 in mesh_topology(bowtie, 5).bad_rim_vertices
    tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert not len(mesh_topology(tet, 4).misoriented_edges) and not mesh_topology(tet, 4).loops
    flipped = tet.copy()
    flipped[0] = flipped[0, ::-1]
    assert len(mesh_topology(flipped, 4).misoriented_edges) == 3


def test_rings_are_graph_distances():
    V, F, _ = lattice_mesh(15, 13, hole=(slice(5, 8), slice(5, 8)))
    n = len(V)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    G = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    seeds = mesh_topology(F, n).loops[1] if len(mesh_topology(F, n).loops[0]) > 30 else mesh_topology(F, n).loops[0]
    ref = shortest_path(G, unweighted=True, directed=False, indices=seeds).min(0)
    for k in (1, 2, 4):
        d = vertex_rings(F, n, seeds, k)
        expect = np.where(ref <= k, ref, -1)
        np.testing.assert_array_equal(d, expect)
        inside = faces_within(F, d)
        np.testing.assert_array_equal(inside, np.flatnonzero((expect[F] >= 0).all(1)))


# ------------------------------------------------------------------------------------------------
# triangle crossings
# ------------------------------------------------------------------------------------------------
def _cross_reference(A, B):
    """Crossing by segment-plane points and barycentric coordinates (another formulation)."""

    def seg_hits(p, q, tri):
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        dp, dq = n @ (p - tri[0]), n @ (q - tri[0])
        if dp * dq >= 0:
            return False
        x = p + (q - p) * (dp / (dp - dq))
        M = np.c_[tri[1] - tri[0], tri[2] - tri[0]]
        lam = np.linalg.lstsq(M, x - tri[0], rcond=None)[0]
        return lam[0] > 0 and lam[1] > 0 and lam.sum() < 1

    return any(seg_hits(A[k], A[(k + 1) % 3], B) or seg_hits(B[k], B[(k + 1) % 3], A) for k in range(3))


def test_triangles_cross_matches_a_reference():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(300, 3, 3))
    B = rng.normal(size=(300, 3, 3)) * 0.8
    got = np.array([triangles_cross(A[i : i + 1], B[i : i + 1])[0] for i in range(300)])
    ref = np.array([_cross_reference(A[i], B[i]) for i in range(300)])
    np.testing.assert_array_equal(got, ref)
    assert 30 < got.sum() < 270
    # many against many: A[i] crosses some B iff some pair does
    many = triangles_cross(A[:40], B[:60])
    ref_many = [any(_cross_reference(A[i], B[j]) for j in range(60)) for i in range(40)]
    np.testing.assert_array_equal(many, ref_many)


# ------------------------------------------------------------------------------------------------
# lattice completion (the surface filter's mode=fill)
# ------------------------------------------------------------------------------------------------
def test_lattice_fill_completes_a_range_map_triangulation():
    rng = np.random.default_rng(5)
    nu, nv = 14, 11
    idx = np.arange(nu * nv).reshape(nu, nv)
    cells = np.stack(np.unravel_index(np.arange(nu * nv), (nu, nv)), 1)
    full = grid_faces(np.ones((nu, nv), bool))  # 2 per quad: (a, b, c), (a, c, d)
    keep = rng.random(len(full)) > 0.3  # a range map that lost 30 % of its half-quads
    keep[: len(full) // 2][rng.random(len(full) // 2) < 0.1] = False
    F = full[keep]
    extra = lattice_fill(idx, cells, F, np.ones((nu, nv), bool))
    allf = np.r_[F, extra]
    I, J = cells[:, 0].astype(float), cells[:, 1].astype(float)
    P = np.c_[I, J]
    area = _area(P, allf)
    assert (area > 0).all()  # counter-clockwise in (u, v), as the range map's own faces
    assert abs(area.sum() - (nu - 1) * (nv - 1)) < 1e-9  # the whole rectangle, no overlap (next line)
    topo = mesh_topology(allf, nu * nv)
    assert not len(topo.nonmanifold_edges) and not len(topo.misoriented_edges)
    assert len(topo.loops) == 1 and len(topo.loops[0]) == 2 * (nu - 1 + nv - 1)  # the outer border only
    # a quad touched by a face that is not a half-quad is left alone
    odd = np.array([[idx[2, 2], idx[4, 2], idx[2, 4]]])
    F2 = np.r_[full[(np.abs(cells[full][:, :, 0] - 3) > 2).any(1) | (np.abs(cells[full][:, :, 1] - 3) > 2).any(1)], odd]
    extra2 = lattice_fill(idx, cells, F2, np.ones((nu, nv), bool))
    touched = (
        (cells[extra2][:, :, 0] <= 5).all(1)
        & (cells[extra2][:, :, 1] <= 5).all(1)
        & (cells[extra2][:, :, 0] >= 1).all(1)
        & (cells[extra2][:, :, 1] >= 1).all(1)
    )
    assert not touched.any()

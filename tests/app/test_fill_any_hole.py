# SPDX-License-Identifier: GPL-3.0-or-later
"""Every hole closed: known surfaces recovered (sphere, cylinder), flat holes exact, a fold-over that
forces the faired triangulation, pinched rims split hole by hole, and holes left open said so."""

import subprocess
import sys

import numpy as np

from fairspline.app.holes import run_fill
from fairspline.core.hole_fairing import faired_patch
from fairspline.core.meshtopo import boundary_loops, mesh_topology, simple_loops
from fairspline.core.tessellate import grid_faces


def _sphere(subdiv=4):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_sphere(radius=1.0, subdiv=subdiv)
    return ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix().astype(np.int64)


def _cap(V, F, axis, angle):
    c = np.asarray(axis, float) / np.linalg.norm(axis)
    cen = V[F].mean(1)
    cen /= np.linalg.norm(cen, axis=1, keepdims=True)
    return F[np.arccos(np.clip(cen @ c, -1, 1)) > angle]


def _closed(layer):
    """No boundary edge left, one orientation throughout."""
    topo = mesh_topology(layer["faces"], len(layer["vertices"]))
    return not topo.loops and not len(topo.misoriented_edges) and not len(topo.nonmanifold_edges)


def test_faired_triangulation_recovers_a_sphere():
    """The thin-plate fairing alone (no spline): a cap of 20 degrees of the unit sphere comes back
    within 0.6 % of the radius; a flat cap would be 6 % off at its centre (1 - cos 20 deg)."""
    V, F = _sphere(4)
    F = _cap(V, F, [0.3, 0.5, 0.8], 0.35)
    (loop,) = boundary_loops(F, len(V))
    fp = faired_patch(V, loop, F, order=2)
    r = np.linalg.norm(fp.points, axis=1)
    assert len(fp.points) > 30 and np.abs(r - 1).max() < 0.006
    assert (1 - r).max() < 0.006  # not flat: the centre is lifted to the sphere
    # faces sized like the rim's edges: the patch's median edge within 30 % of the rim's
    P = np.r_[V[loop], fp.points]
    e = np.linalg.norm(P[fp.faces[:, [1, 2, 0]]] - P[fp.faces], axis=2).ravel()
    rim = np.linalg.norm(np.roll(V[loop], -1, 0) - V[loop], axis=1)
    assert abs(np.median(e) / np.median(rim) - 1) < 0.3


def _cylinder(n_theta=48, n_z=30, height=3.0):
    t = np.linspace(0, 2 * np.pi, n_theta, endpoint=False)
    z = np.linspace(0, height, n_z)
    T, Z = np.meshgrid(t, z, indexing="ij")
    V = np.stack([np.cos(T), np.sin(T), Z], -1).reshape(-1, 3)
    idx = np.arange(n_theta * n_z).reshape(n_theta, n_z)
    nxt = np.roll(idx, -1, axis=0)  # wrap around the axis
    a, b, c, d = idx[:, :-1], nxt[:, :-1], nxt[:, 1:], idx[:, 1:]
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def test_a_hole_in_a_cylinder_comes_back_on_the_cylinder():
    """Known surface: a hole of 0.6 radius in the side of the unit cylinder closes within 1 % of the
    radius (a flat patch would be 4.5 % off: 1 - cos(0.3 rad)); the two open ends stay open."""
    V, F = _cylinder()
    cen = V[F].mean(1)
    ang = np.arctan2(cen[:, 1], cen[:, 0])
    F = F[np.hypot(ang, cen[:, 2] - 1.5) > 0.3]
    res = run_fill({"vertices": V, "faces": F})
    m = res["measures"]
    holes = [h for h in m["holes"] if h["status"] == "closed"]
    assert len(holes) == 1, m["summary"]
    new = res["layers"][0]["vertices"][len(V) :]
    r = np.hypot(new[:, 0], new[:, 1])
    assert len(new) > 5 and np.abs(r - 1).max() < 0.01
    assert np.array_equal(res["layers"][0]["vertices"][: len(V)], V)


def test_a_sphere_hole_whose_rings_wrap_past_a_hemisphere_comes_back_on_the_sphere():
    """Known surface: a cap of 0.3 rad cut from the unit sphere, with 8 rings around it reaching past
    the equator of the cap's axis, so that no plane sees them as a height field; the spline over the
    disc domain closes it within 1 % of the radius (a flat patch would be 4.5 % off at its centre)."""
    V, F = _sphere(3)
    F = _cap(V, F, [0.3, 0.5, 0.8], 0.3)
    res = run_fill({"vertices": V, "faces": F}, rings=8)
    (h,) = res["measures"]["holes"]
    assert h["method"] == "disc" and "not a height field over any local plane" in h["spline_refused"]
    new = res["layers"][0]["vertices"][len(V) :]
    assert len(new) >= 5 and np.abs(np.linalg.norm(new, axis=1) - 1).max() < 0.01
    assert _closed(res["layers"][0]) and np.array_equal(res["layers"][0]["vertices"][: len(V)], V)


def test_a_hole_in_a_tight_cylinder_comes_back_on_the_cylinder():
    """Known surface: a hole 0.9 rad wide (half of it: 103 degrees of the way round) in a cylinder of 12
    sides, its rings wrapping more than half way round, so no plane sees them as a height field: the
    spline over the disc domain lands within 8 % of the radius (a flat patch is 38 % off: 1 - cos 0.9),
    the faces' own chords being 3.4 % inside the circle."""
    V, F = _cylinder(n_theta=12, n_z=60, height=12.0)
    cen = V[F].mean(1)
    ang = np.arctan2(cen[:, 1], cen[:, 0])
    F = F[np.hypot(ang, cen[:, 2] - 6.0) > 0.9]
    res = run_fill({"vertices": V, "faces": F})
    layer = res["layers"][0]
    (mid,) = [h for h in res["measures"]["holes"] if h["rim_edges"] != 12]  # the ends are holes too
    assert mid["method"] == "disc" and "not a height field" in mid["spline_refused"]
    new = layer["vertices"][layer["attributes"]["fill_patch"] == mid["hole"] + 1]
    assert len(new) >= 5 and np.abs(np.hypot(new[:, 0], new[:, 1]) - 1).max() < 0.08
    assert _closed(layer)


def _tilted_plane_hole(n=20):
    """A 20 x 20 grid in a tilted plane (its unit normal ``q[:, 2]``) with a disc of radius 3.2 cut out."""
    x = np.arange(n, dtype=float)
    X, Y = np.meshgrid(x, x, indexing="ij")
    flat = np.stack([X, Y, np.zeros_like(X)], -1).reshape(-1, 3)
    q, _ = np.linalg.qr(np.array([[0.6, 0.2, 0.3], [0.1, 0.9, -0.4], [0.5, -0.3, 0.8]]))
    V = flat @ q.T + np.array([3.0, -2.0, 7.0])
    F = grid_faces(np.ones((n, n), bool))
    cells = flat[F][:, :, :2].mean(1)
    return V, F[np.hypot(cells[:, 0] - 9.3, cells[:, 1] - 9.6) > 3.2], q


def test_a_planar_hole_is_closed_flat_exactly():
    """A rim and a first ring in one (tilted) plane: the patch lies in it to rounding."""
    V, F, q = _tilted_plane_hole()
    res = run_fill({"vertices": V, "faces": F})
    m = res["measures"]
    closed = [h for h in m["holes"] if h["status"] == "closed"]
    assert len(closed) == 1 and closed[0]["method"] == "flat"
    new = res["layers"][0]["vertices"][len(V) :]
    normal = q[:, 2]
    off = np.abs((new - V[0]) @ normal)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    assert len(new) > 5 and off.max() <= 1e-12 * diag


def _hairpin(R=0.8, n_s=120, n_y=40):
    """A sheet bent into a hairpin of radius R: straight, half a circle, straight back (arc length s)."""
    s = np.linspace(-12.0, 12.0 + np.pi * R, n_s)  # arc length: straight, half circle, straight back
    y = np.linspace(0.0, 12.0, n_y)
    S, Yg = np.meshgrid(s, y, indexing="ij")

    def bend(s):
        t = np.clip(s, 0.0, np.pi * R) / R
        x = np.where(s < 0, s, np.where(s > np.pi * R, -(s - np.pi * R), R * np.sin(t)))
        z = np.where(s < 0, 0.0, np.where(s > np.pi * R, 2 * R, R * (1 - np.cos(t))))
        return x, z

    x, z = bend(S)
    V = np.stack([x, Yg, z], -1).reshape(-1, 3)
    F = grid_faces(np.ones((n_s, n_y), bool))
    return V, F, np.stack([S, Yg], -1).reshape(-1, 2)[F].mean(1)


def test_the_disc_domain_spline_of_a_planar_hole_is_planar_exactly():
    """The spline over the disc domain of a hole in a tilted plane (the filter closes such a hole flat
    before it tries this): x, y, z are linear over each ring face and the energy leaves linear
    functions free, so the spline, over the cells inside the rim's image too, lies in the plane to
    rounding (1e-9 of the diagonal)."""
    from fairspline.core.energies import CURVATURE_VARIATION
    from fairspline.core.hole_fairing import faired_patch
    from fairspline.core.meshtopo import faces_within, vertex_rings
    from fairspline.core.surfaces import interpolate_surface
    from fairspline.scan.hole import disc_grid

    V, F, q = _tilted_plane_hole()
    (loop,) = [lp for lp in boundary_loops(F, len(V)) if len(lp) < 40]
    ring = F[faces_within(F, vertex_rings(F, len(V), loop, 2))]
    cap = faired_patch(V, loop, F, order=3, density=0.5)
    dg = disc_grid(V, loop, ring, 0.75, cap=(cap.points, cap.faces))
    assert (~dg.mask).sum() > 50  # the hole's cells (and those outside the disc) are unknowns
    fit = interpolate_surface(dg.points, mask=dg.mask, adp=False, energy=CURVATURE_VARIATION, alpha=0.0)
    S = fit.surface(*fit.parameters)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    assert np.abs((S.reshape(-1, 3) - V[0]) @ q[:, 2]).max() <= 1e-9 * diag
    assert np.allclose(S[dg.mask], dg.points[dg.mask], atol=1e-9 * diag)  # the ring's samples interpolated


def test_a_fold_over_is_closed_by_the_disc_domain_patch():
    """A hairpin (radius 0.8) with a hole on the bend, 1.2 in radius: from no plane is the
    neighbourhood a height field, even with one ring, so the height-field patch is refused and the
    spline over the disc domain closes it, within 5 % of the bend's radius of the true surface, where a
    membrane through the rim alone (order 1) is more than twice as far off."""
    R = 0.8
    V, F, param = _hairpin(R)
    F = F[np.hypot(param[:, 0] - np.pi * R / 2, param[:, 1] - 6.0) > 1.2]
    res = run_fill({"vertices": V, "faces": F})
    m = res["measures"]
    inner = [h for h in m["holes"] if h["rim_edges"] < 100]
    assert len(inner) == 1 and inner[0]["status"] == "closed", m["summary"]
    assert inner[0]["method"] == "disc" and "height field" in inner[0]["spline_refused"]
    layer = res["layers"][0]
    new = layer["vertices"][layer["attributes"]["fill_patch"] == inner[0]["hole"] + 1]
    # distance to the bend's half-cylinder (axis along y through (0, R))
    d = np.abs(np.hypot(new[:, 0], new[:, 2] - R) - R)
    assert len(new) > 10 and d.max() < 0.05 * R
    loop = [lp for lp in boundary_loops(F, len(V)) if len(lp) < 100][0]
    membrane = faired_patch(V, loop, F, order=1).points
    assert np.abs(np.hypot(membrane[:, 0], membrane[:, 2] - R) - R).max() > 2 * d.max()


def test_where_the_disc_patch_folds_the_faired_triangulation_closes_the_hole():
    """The hairpin with a hole of radius 2.0 on its bend, wider than the gap between its sheets (1.6):
    the spline over the disc domain folds over itself there, so the faired triangulation closes the
    hole all the same, with every rim edge given its second face."""
    R = 0.8
    V, F, param = _hairpin(R)
    F = F[np.hypot(param[:, 0] - np.pi * R / 2, param[:, 1] - 6.0) > 2.0]
    res = run_fill({"vertices": V, "faces": F})
    (inner,) = [h for h in res["measures"]["holes"] if h["rim_edges"] < 100]
    assert inner["status"] == "closed" and inner["method"] == "faired", inner
    assert "disc domain: the patch over the disc domain folds over itself" in inner["spline_refused"]
    loops = boundary_loops(res["layers"][0]["faces"], len(res["layers"][0]["vertices"]))
    assert [len(lp) for lp in loops] == [len(lp) for lp in boundary_loops(F, len(V)) if len(lp) >= 100]


def test_a_pinched_rim_is_split_and_each_hole_closed():
    """Two holes touching at one vertex: one walk around both; split there, each hole gets a patch."""
    n = 12
    x = np.arange(n, dtype=float)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.stack([X, Y, 0.02 * X * Y], -1).reshape(-1, 3)
    F = grid_faces(np.ones((n, n), bool))
    idx = np.arange(n * n).reshape(n, n)
    cells = V[F][:, :, :2].mean(1)
    gone = ((cells[:, 0] > 4) & (cells[:, 0] < 6) & (cells[:, 1] > 4) & (cells[:, 1] < 6)) | (
        (cells[:, 0] > 6) & (cells[:, 0] < 8) & (cells[:, 1] > 6) & (cells[:, 1] < 8)
    )
    F = F[~gone]
    topo = mesh_topology(F, len(V))
    assert idx[6, 6] in topo.bad_rim_vertices
    inner = [lp for lp in topo.loops if len(lp) < 40]
    assert len(inner) == 1 and list(inner[0]).count(idx[6, 6]) == 2  # the walk passes the pinch twice
    pieces = simple_loops(inner[0])
    assert sorted(len(p) for p in pieces) == [8, 8] and all(len(set(p)) == len(p) for p in pieces)
    res = run_fill({"vertices": V, "faces": F})
    m = res["measures"]
    assert m["holes_found"] == 3 and m["holes_closed"] == 2  # the outer border stays open (too large)
    layer = res["layers"][0]
    assert [len(lp) for lp in boundary_loops(layer["faces"])] == [4 * (n - 1)]
    new = layer["vertices"][len(V) :]
    assert np.abs(new[:, 2] - 0.02 * new[:, 0] * new[:, 1]).max() < 0.002


def test_holes_left_open_exit_3_with_the_reason(tmp_path):
    """The CLI writes the result, says which hole stayed open and why, and exits 3."""
    from fairspline.io import write_mesh

    V, F = _sphere(3)
    F = _cap(V, F, [0, 0, 1], 0.25)
    F = _cap(V, F, [0, 0, -1], 0.25)
    src, out = tmp_path / "holed.ply", tmp_path / "closed.ply"
    write_mesh(str(src), V, F)
    cmd = [sys.executable, "-m", "fairspline.doors.cli", "fill", str(src), "-o", str(out)]
    r = subprocess.run(cmd + ["--max-hole-edges", "5"], capture_output=True, text=True)
    assert r.returncode == 3, r.stderr
    assert "2 hole(s) left open" in r.stderr and "max_hole_edges" in r.stderr and out.exists()
    r = subprocess.run(cmd + ["--overwrite"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "closed 2 of 2" in r.stdout


def test_the_fill_picture_colours_patches_and_marks_open_holes(tmp_path):
    """The PNG shows what was done: patch faces in their method's colour, the mesh grey, the rims left
    open as red loops; rendered, both colours are there to see."""
    from fairspline.app.holes import PICTURE_COLOURS, fill_picture
    from fairspline.io.render import render_meshes

    V, F = _sphere(3)
    F = _cap(V, F, [0, 0, 1], 0.25)
    F = _cap(V, F, [1, 0, 0], 0.5)  # the larger hole: more rim edges
    res = run_fill({"vertices": V, "faces": F}, max_hole_edges=12)
    m = res["measures"]
    assert m["holes_closed"] == 1 and m["holes_left_open"] == 1
    pic = fill_picture(res)
    patch = res["layers"][0]["face_quality"] > 0
    how = next(h["method"] for h in m["holes"] if h["status"] == "closed")
    assert (pic["face_colors"][patch] == PICTURE_COLOURS[how]).all()
    assert (pic["face_colors"][~patch] == PICTURE_COLOURS["mesh"]).all()
    (rim,) = pic["loops"]
    assert len(rim) == next(h["rim_edges"] for h in m["holes"] if h["status"] == "open")
    assert "left open" in pic["title"] and pic["view"] is not None
    png = tmp_path / "fill.png"
    render_meshes(str(png), [pic], view=pic.pop("view"), window=(400, 400))
    import matplotlib.image

    img = (matplotlib.image.imread(str(png))[..., :3] * 255).astype(int)
    red = (img[..., 0] > 180) & (img[..., 1] < 80) & (img[..., 2] < 80)
    colour = np.array(PICTURE_COLOURS[how][:3])
    near = (np.abs(img - colour).max(-1) < 70) & ~red
    assert red.sum() > 20 and near.sum() > 20

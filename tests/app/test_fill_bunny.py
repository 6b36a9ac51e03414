# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 14 on a real closed scan mesh: holes punched into pymeshlab's bunny.obj and closed again.

Two sets of four holes (discs of faces of radius 5 % of the bounding-box diagonal, at smooth, well
separated spots; sample_scans/make_samples.py:punch_holes) are cut out; the cut faces are the truth.
Distances are pymeshlab's (``get_hausdorff_distance``: 20,000 samples on the truth, nearest point on the
patches), so they do not depend on our code; MeshLab's own ``meshing_close_holes`` and screened Poisson
run on the same holed meshes, through real pymeshlab.
"""

import numpy as np
import pytest

from fairspline.app.holes import run_fill
from fairspline.core.meshtopo import boundary_loops, mesh_topology

SEEDS = (1, 3)


def truth_to(truth_v, truth_f, v, f, samples=20000):
    """(RMS, max) distance from samples on the truth surface to the mesh (v, f) (pymeshlab)."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(v, float), np.asarray(f, np.int32)))
    ms.add_mesh(pymeshlab.Mesh(np.asarray(truth_v, float), np.asarray(truth_f, np.int32)))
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


def meshlab_close_holes(v, f):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(v, f.astype(np.int32)))
    ms.meshing_close_holes(maxholesize=100000, newfaceselected=True)
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix(), m.face_selection_array()


@pytest.fixture(scope="module", params=SEEDS, ids=[f"holes{s}" for s in SEEDS])
def case(request, make_samples, bunny_path, tmp_path_factory):
    h = make_samples.make_holed_bunny(str(tmp_path_factory.mktemp("bunny")), bunny_path, seed=request.param)
    res = run_fill({"vertices": h["vertices"], "faces": h["faces"]})
    return h, res


def test_every_hole_closed_manifold_and_oriented(case):
    h, res = case
    m = res["measures"]
    assert len(mesh_topology(h["faces"], len(h["vertices"])).loops) == 4
    assert (m["holes_found"], m["holes_closed"], m["holes_left_open"]) == (4, 4, 0)
    layer = res["layers"][0]
    topo = mesh_topology(layer["faces"], len(layer["vertices"]))
    assert not topo.loops and not len(topo.bad_rim_vertices)
    assert not len(topo.nonmanifold_edges) and not len(topo.misoriented_edges)
    import pymeshlab  # and pymeshlab's own count

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(layer["vertices"], layer["faces"].astype(np.int32)))
    t = ms.get_topological_measures()
    assert t["boundary_edges"] == 0 and t["non_two_manifold_edges"] == 0 and t["non_two_manifold_vertices"] == 0
    assert t["is_mesh_two_manifold"] and t["genus"] == 0 and t["connected_components_number"] == 1
    ms.compute_selection_by_self_intersections_per_face()
    assert ms.current_mesh().selected_face_number() == 0


def test_every_vertex_and_face_of_the_holed_mesh_kept(case):
    h, res = case
    layer = res["layers"][0]
    n, k = len(h["vertices"]), len(h["faces"])
    assert np.array_equal(layer["vertices"][:n], h["vertices"])  # unmoved, in order, bit for bit
    assert np.array_equal(layer["faces"][:k], h["faces"])
    assert np.all(layer["faces"][k:] >= 0) and res["measures"]["patch_faces"] == len(layer["faces"]) - k
    np.testing.assert_array_equal(layer["face_quality"][k:] > 0, True)
    np.testing.assert_array_equal(
        layer["face_selection"], np.r_[np.zeros(k, bool), np.ones(len(layer["faces"]) - k, bool)]
    )


def test_patches_follow_the_removed_surface(case):
    """RMS from the removed surface to the patches <= 0.5 x MeshLab's Close Holes on the same mesh."""
    h, res = case
    layer = res["layers"][0]
    k = len(h["faces"])
    ours = truth_to(h["original_vertices"], h["removed"], layer["vertices"], layer["faces"][k:])
    v, f, sel = meshlab_close_holes(h["vertices"], h["faces"])
    assert mesh_topology(f, len(v)).loops == []
    theirs = truth_to(h["original_vertices"], h["removed"], v, f[sel])
    print(
        f"\n  truth -> patches, RMS (max): ours {ours[0]:.5f} ({ours[1]:.5f}), MeshLab close holes "
        f"{theirs[0]:.5f} ({theirs[1]:.5f}); ratio {ours[0] / theirs[0]:.3f} (diagonal {h['diagonal']:.3f})"
    )
    assert ours[0] <= 0.5 * theirs[0]
    assert ours[1] < theirs[1]


def test_tubular_holes_are_closed_by_the_faired_triangulation(make_samples, bunny_path, tmp_path):
    """A band cut around the bunny's ear: two holes whose surroundings are tubes, no height field over
    any plane.  The spline patch is refused and says why; the faired triangulation closes both (caps:
    no hole-by-hole filler can know that the truth is a band joining them), the mesh's vertices
    unmoved and no boundary left; each cap stays within its rim's radius of the rim's centre rather
    than running on along the tube."""
    e = make_samples.make_ear_band(str(tmp_path), bunny_path)
    res = run_fill({"vertices": e["vertices"], "faces": e["faces"]})
    m = res["measures"]
    assert m["holes_found"] == 2 and m["holes_closed"] == 2 and m["holes_left_open"] == 0
    for h in m["holes"]:
        assert h["method"] == "faired" and "not a height field" in h["spline_refused"]
    layer = res["layers"][0]
    assert np.array_equal(layer["vertices"][: len(e["vertices"])], e["vertices"])
    assert not mesh_topology(layer["faces"], len(layer["vertices"])).loops
    v = e["vertices"]
    for k, loop in enumerate(boundary_loops(e["faces"], len(v))):
        c = v[loop].mean(0)
        cap = layer["vertices"][layer["attributes"]["fill_patch"] == m["holes"][k]["hole"] + 1]
        assert len(cap) > 20 and np.linalg.norm(cap - c, axis=1).max() < np.linalg.norm(v[loop] - c, axis=1).max()


def test_a_hole_in_a_sphere_is_capped_by_the_sphere():
    """Known surface, known curvature: a cap of 20 degrees cut out of a unit sphere comes back within
    0.5 % of the radius (a flat patch is 5 % off), with mean curvature -1 (outward normals)."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_sphere(radius=1.0, subdiv=5)
    V, F = ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix().astype(np.int64)
    c = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    cen = V[F].mean(1)
    cen /= np.linalg.norm(cen, axis=1, keepdims=True)
    F = F[np.arccos(np.clip(cen @ c, -1, 1)) > 0.35]
    res = run_fill({"vertices": V, "faces": F}, curvature="mean")
    layer = res["layers"][0]
    new = layer["vertices"][len(V) :]
    assert res["measures"]["holes_closed"] == 1 and len(new) > 100
    assert np.abs(np.linalg.norm(new, axis=1) - 1).max() < 0.005
    H = layer["attributes"]["curvature_mean"][len(V) :]
    assert abs(np.median(H) + 1) < 0.05 and np.all(np.abs(H + 1) < 0.15)
    assert np.array_equal(layer["vertex_colors"][: len(V)], np.tile([200, 200, 200, 255], (len(V), 1)))
    v, f, sel = meshlab_close_holes(V, F)
    flat = np.abs(np.linalg.norm(v[f[sel]].mean(1), axis=1) - 1).max()
    assert flat > 0.03

# SPDX-License-Identifier: GPL-3.0-or-later
"""The pymeshlab door on real MeshSets: layers added, input unchanged, measures returned."""
import numpy as np
import pytest

pymeshlab = pytest.importorskip("pymeshlab")
import fairspline.meshlab  # noqa: E402,F401  (adds the filters to pymeshlab.MeshSet)
from fairspline import FairsplineError
from fairspline.app import catalogue as filters  # noqa: E402


@pytest.fixture()
def face(face000_path):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(face000_path)
    return ms


def snapshot(ms):
    return (ms.mesh_number(), ms.current_mesh_id(), ms.current_mesh().vertex_matrix().copy(),
            ms.current_mesh().face_matrix().copy())


def test_methods_exist_with_catalogue_docs():
    for f in filters.FILTERS:
        method = getattr(pymeshlab.MeshSet, f.name)
        for p in f.params:
            assert p.name in method.__doc__


def test_surface_on_face000_adds_a_coloured_layer(face):
    n0, id0, v0, f0 = snapshot(face)
    out = face.generate_fair_bspline_surface(tolerance=1.0, inserted_layer=True, control_net_layer=True)
    for key in ("rms_error", "segments", "inserted_rows", "inserted_cols", "filled_samples", "curvature_range",
                "timings", "layer_ids"):
        assert key in out
    assert out["rms_error"] <= 1.0 and out["filled_samples"] > 0
    assert face.mesh_number() == n0 + 3  # surface, inserted points, control net
    m = face.current_mesh()
    assert face.current_mesh_id() == out["layer_ids"][0]
    assert m.vertex_number() > 5000 and m.face_number() > 5000
    assert m.has_vertex_color() and m.has_vertex_scalar()
    q = m.vertex_scalar_array()
    np.testing.assert_allclose(q, m.vertex_custom_scalar_attribute_array("curvature_mean"))
    assert np.all(np.isfinite(m.vertex_custom_scalar_attribute_array("curvature_gaussian")))
    # the input layer is untouched
    face.set_current_mesh(id0)
    np.testing.assert_array_equal(face.current_mesh().vertex_matrix(), v0)
    np.testing.assert_array_equal(face.current_mesh().face_matrix(), f0)


@pytest.mark.parametrize("bad", [dict(tolerance=-1), dict(grid="nonsense"), dict(curvature="purple"),
                                 dict(segments_u=10**9), dict(no_such_parameter=1), dict(alpha=0, beta=0)])
def test_failed_call_leaves_the_meshset_as_it_was(face, bad):
    before = snapshot(face)
    with pytest.raises(FairsplineError):
        face.generate_fair_bspline_surface(**bad)
    after = snapshot(face)
    assert before[:2] == after[:2]
    np.testing.assert_array_equal(before[2], after[2])
    np.testing.assert_array_equal(before[3], after[3])


def test_curve_on_an_edge_layer():
    t = np.linspace(0, 2 * np.pi, 40)
    pts = np.c_[np.cos(t) * 10, np.sin(t) * 10, t]
    pts = np.delete(pts, np.s_[15:22], axis=0)  # a gap: ADP goes there
    edges = np.c_[np.arange(len(pts) - 1), np.arange(1, len(pts))]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=pts, edge_matrix=edges.astype(np.int32)), "helix")
    out = ms.generate_fair_bspline_curve()
    assert out["source"] == "edges" and out["inserted"] > 0 and out["rms_error"] < 1e-9
    m = ms.current_mesh()
    assert m.edge_number() == m.vertex_number() - 1 and m.has_vertex_scalar()
    # curvature of a helix of radius 10, pitch 1 per radian: r / (r^2 + c^2)
    k = m.vertex_scalar_array()
    assert abs(np.median(k) - 10 / 101) < 0.01


def test_grid_layer(face):
    out = face.generate_scan_parameter_grid()
    assert out["grid_strategy"] == "camera" and out["measured_cells"] > 80000
    q = face.current_mesh().vertex_scalar_array()
    assert set(np.unique(q)) <= {0.0, 1.0} and (q == 0).sum() == out["filled_samples"]


def test_empty_meshset_is_a_clear_error():
    ms = pymeshlab.MeshSet()
    with pytest.raises(FairsplineError, match="load one first"):
        ms.generate_fair_bspline_surface()

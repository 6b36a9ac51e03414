# SPDX-License-Identifier: GPL-3.0-or-later
"""The pymeshlab door on real MeshSets, through both ways in: the native plugin (when it is installed for
this pymeshlab: ``scripts/install-meshlab-plugin --pymeshlab``) and the Python door.  Layers added, the
input unchanged, measures returned, and bad calls refused as pymeshlab refuses them."""

import inspect
import os

import numpy as np
import pytest

pymeshlab = pytest.importorskip("pymeshlab")
import fairspline.meshlab as fm
from fairspline import FairsplineError
from fairspline.app import catalogue as filters


@pytest.fixture(params=["native", "python"], scope="module")
def door(request):
    try:
        used = fm.install(request.param)
    except FairsplineError as exc:
        if os.environ.get("FAIRSPLINE_REQUIRE_MESHLAB") == "1":
            pytest.fail(str(exc))
        pytest.skip(f"{exc} (scripts/install-meshlab-plugin --pymeshlab)")
    assert used == request.param
    yield used
    fm.install()


@pytest.fixture()
def face(door, face000_path):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(face000_path)
    return ms


def snapshot(ms):
    return (
        ms.mesh_number(),
        ms.current_mesh_id(),
        ms.current_mesh().vertex_matrix().copy(),
        ms.current_mesh().face_matrix().copy(),
        ms.current_mesh().has_vertex_color(),
    )


def assert_unchanged(ms, before):
    after = snapshot(ms)
    assert before[:2] == after[:2] and before[4] == after[4]
    np.testing.assert_array_equal(before[2], after[2])
    np.testing.assert_array_equal(before[3], after[3])


def test_methods_exist_with_catalogue_docs(door):
    for f in filters.FILTERS:
        method = getattr(pymeshlab.MeshSet, f.name)
        for p in f.params:
            assert p.name in method.__doc__
        sig = inspect.signature(method)  # (self, **kwargs): no hidden parameter that picks the filter
        assert [p.kind for p in sig.parameters.values()] == [
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
            inspect.Parameter.VAR_KEYWORD,
        ]


def test_surface_on_face000_adds_a_coloured_layer(face):
    n0, id0, v0, f0, c0 = snapshot(face)
    out = face.generate_fair_bspline_surface(tolerance=1.0, inserted_layer=True, control_net_layer=True)
    for key in (
        "rms_error",
        "segments",
        "inserted_rows",
        "inserted_cols",
        "filled_samples",
        "curvature_range",
        "timings",
        "layer_ids",
    ):
        assert key in out
    assert out["rms_error"] <= 1.0 and out["filled_samples"] > 0
    assert face.mesh_number() == n0 + 3 and len(out["layer_ids"]) == 3  # surface, inserted points, control net
    m = face.current_mesh()
    assert face.current_mesh_id() == out["layer_ids"][0]
    assert m.vertex_number() > 5000 and m.face_number() > 5000
    assert m.has_vertex_color() and m.has_vertex_scalar()
    np.testing.assert_allclose(
        m.vertex_scalar_array(), m.vertex_custom_scalar_attribute_array("curvature_mean"), rtol=1e-6, atol=1e-9
    )
    assert np.all(np.isfinite(m.vertex_custom_scalar_attribute_array("curvature_gaussian")))
    # the input layer is untouched: same data, and no colour appeared on it
    face.set_current_mesh(id0)
    np.testing.assert_array_equal(face.current_mesh().vertex_matrix(), v0)
    np.testing.assert_array_equal(face.current_mesh().face_matrix(), f0)
    assert not c0 and not face.current_mesh().has_vertex_color()


def test_apply_filter_and_the_method_are_the_same_filter(face, face000_path):
    a = face.generate_fair_bspline_surface(tolerance=1.0, resolution=0.5)
    other = pymeshlab.MeshSet()
    other.load_new_mesh(face000_path)
    b = other.apply_filter("generate_fair_bspline_surface", tolerance=1.0, resolution=0.5)
    assert {k: v for k, v in a.items() if k != "timings"} == {k: v for k, v in b.items() if k != "timings"}
    np.testing.assert_array_equal(face.current_mesh().vertex_matrix(), other.current_mesh().vertex_matrix())


def test_lengths_take_percentage_and_pure_values(face, face000_path):
    diag = face.current_mesh().bounding_box().diagonal()
    out = face.generate_fair_bspline_surface(tolerance=pymeshlab.PercentageValue(0.4), resolution=0.5)
    assert out["tolerance"] == pytest.approx(diag * 0.004, rel=1e-6)
    other = pymeshlab.MeshSet()
    other.load_new_mesh(face000_path)
    pure = other.generate_fair_bspline_surface(
        tolerance=pymeshlab.PureValue(0.75), resolution=0.5, grid="plane", cell_size=pymeshlab.PercentageValue(0.5)
    )
    assert pure["tolerance"] == 0.75 and pure["grid_strategy"] == "plane"


BAD = [
    (dict(tolerance=-1), "parameter 'tolerance' is -1.0; it must be at least 0.0"),
    (dict(grid="nonsense"), "parameter 'grid' is 'nonsense'"),
    (dict(curvature="purple"), "parameter 'curvature' is 'purple'"),
    (dict(segments_u=10**9), "parameter 'segments_u'"),
    (dict(no_such_parameter=1), "unknown parameter(s) no_such_parameter"),
    (dict(alpha=0, beta=0), "alpha = beta = 0 leaves no energy"),
    # typed as pymeshlab types them (issue 12): no case folding, no strings for numbers or booleans
    (dict(curvature="MEAN"), "parameter 'curvature' is 'MEAN'; choose one of"),
    (dict(degree="3"), "parameter 'degree' must be an integer, not '3'"),
    (dict(degree=3.7), "parameter 'degree' must be an integer, not 3.7"),
    (dict(inserted_layer="no"), "parameter 'inserted_layer' must be True or False, not 'no'"),
    (dict(tolerance="abc"), "parameter 'tolerance' must be a number, pymeshlab.PureValue or pymeshlab.PercentageValue"),
    (dict(alpha=pymeshlab.PureValue(1.0)), "parameter 'alpha' must be a number"),  # not a length
    (dict(_name="generate_scan_parameter_grid"), "unknown parameter(s) _name"),  # cannot switch the filter
]


@pytest.mark.parametrize("bad,message", BAD, ids=[str(b[0]) for b in BAD])
def test_failed_call_is_one_line_and_leaves_the_meshset_as_it_was(face, bad, message):
    before = snapshot(face)
    with pytest.raises(FairsplineError) as info:
        face.generate_fair_bspline_surface(**bad)
    assert isinstance(info.value, pymeshlab.PyMeshLabException)  # what pymeshlab's own filters raise
    text = str(info.value)
    assert "\n" not in text and text.startswith("generate_fair_bspline_surface: ") and message in text, text
    assert_unchanged(face, before)


def test_the_engine_refusing_a_scan_leaves_the_meshset_as_it_was(door):
    ms = pymeshlab.MeshSet()
    ms.create_cube()  # a closed mesh: no scan grid in it
    before = snapshot(ms)
    with pytest.raises(FairsplineError, match="grid"):
        ms.generate_fair_bspline_surface(grid="camera")
    assert_unchanged(ms, before)


def test_curve_on_an_edge_layer(door):
    t = np.linspace(0, 2 * np.pi, 40)
    pts = np.c_[np.cos(t) * 10, np.sin(t) * 10, t]
    pts = np.delete(pts, np.s_[15:22], axis=0)  # a gap: ADP goes there
    edges = np.c_[np.arange(len(pts) - 1), np.arange(1, len(pts))]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=pts, edge_matrix=edges.astype(np.int32)), "helix")
    out = ms.generate_fair_bspline_curve()
    assert out["source"] == "edges" and out["inserted"] > 0 and out["rms_error"] < 1e-6
    m = ms.current_mesh()
    assert m.edge_number() == m.vertex_number() - 1 and m.has_vertex_scalar()
    # curvature of a helix of radius 10, pitch 1 per radian: r / (r^2 + c^2)
    k = m.vertex_scalar_array()
    assert abs(np.median(k) - 10 / 101) < 0.01


def test_curve_with_additional_control_points(door):
    """dof=acp through the door: three segments per interval, through every point; a bad combination
    leaves the MeshSet as it was."""
    t = np.linspace(0, 2 * np.pi, 25)
    pts = np.c_[np.cos(t) * 10, np.sin(t) * 10, t]
    edges = np.c_[np.arange(len(pts) - 1), np.arange(1, len(pts))]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=pts, edge_matrix=edges.astype(np.int32)), "helix")
    before = snapshot(ms)
    with pytest.raises(FairsplineError, match="mode=interpolate"):
        ms.generate_fair_bspline_curve(dof="acp", mode="approximate")
    assert_unchanged(ms, before)
    out = ms.generate_fair_bspline_curve(dof="acp")
    assert out["segments"] == 3 * (len(pts) - 1) and out["inserted"] == 0 and out["rms_error"] < 1e-9


def test_grid_layer(face):
    out = face.generate_scan_parameter_grid()
    assert out["grid_strategy"] == "camera" and out["measured_cells"] > 80000
    q = face.current_mesh().vertex_scalar_array()
    assert set(np.unique(q)) <= {0.0, 1.0} and (q == 0).sum() == out["filled_samples"]


def test_empty_meshset_is_a_clear_error(door):
    ms = pymeshlab.MeshSet()
    with pytest.raises(FairsplineError, match="load one first"):
        ms.generate_fair_bspline_surface()
    assert ms.mesh_number() == 0


def test_both_doors_close_holes_alike(make_samples, bunny_path, tmp_path):
    """The hole filler through each door: the same layer, the patch faces selected and holding their
    hole's number in face quality (the native door sets these from the report: its PLY cannot carry them)."""
    holed = make_samples.make_holed_bunny(str(tmp_path), bunny_path, seed=1)["path"]
    got = {}
    try:
        for name in ("python", "native"):
            try:
                fm.install(name)
            except FairsplineError as exc:
                if os.environ.get("FAIRSPLINE_REQUIRE_MESHLAB") == "1":
                    pytest.fail(str(exc))
                pytest.skip(str(exc))
            ms = pymeshlab.MeshSet()
            ms.load_new_mesh(holed)
            n_faces = ms.current_mesh().face_number()
            out = ms.meshing_close_holes_fair_bspline()
            m = ms.current_mesh()
            got[name] = (
                out,
                n_faces,
                m.vertex_matrix().copy(),
                m.face_matrix().copy(),
                m.face_selection_array().copy(),
                m.face_scalar_array().copy(),
            )
    finally:
        fm.install()
    (po, pn, pv, pf, psel, pq), (no, nn, nv, nf, nsel, nq) = got["python"], got["native"]
    assert po["holes_closed"] == no["holes_closed"] > 0 and pn == nn
    np.testing.assert_array_equal(pv, nv)
    np.testing.assert_array_equal(pf, nf)
    np.testing.assert_array_equal(psel, nsel)
    np.testing.assert_array_equal(psel, np.arange(len(pf)) >= pn)
    np.testing.assert_array_equal(pq, nq)
    assert set(np.unique(nq[nn:])) == {h["hole"] + 1 for h in no["holes"] if h["status"] == "closed"}

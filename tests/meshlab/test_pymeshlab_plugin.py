"""The double flavour in the real pymeshlab 2025.7.post1 wheel: pymeshlab's own filters, FilterScripts,
types and exceptions, the output values, and the same mesh as the CLI."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import EXAMPLES, bridge_env, catalogue, mesh_arrays, missing, write_mlx

pymeshlab = pytest.importorskip("pymeshlab")
SURFACE = "generate_fair_bspline_surface"


@pytest.fixture(scope="module")
def door():
    import fairspline.meshlab as fm

    try:
        fm.install("native")
    except ValueError as exc:
        missing(f"{exc} (scripts/install-meshlab-plugin --pymeshlab)")
    yield fm
    fm.install()


@pytest.fixture
def face(door, face000):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(face000))
    return ms


def snapshot(ms):
    """Everything a failed call must leave as it was: layer ids, current layer, every layer's data."""
    ids = [i for i in range(64) if ms.mesh_id_exists(i)]
    cur = ms.current_mesh_id()
    data = []
    for i in ids:
        m = ms.mesh(i)
        data.append((m.vertex_matrix().copy(), m.face_matrix().copy(), m.has_vertex_color(), m.has_vertex_scalar()))
    return ids, cur, data


def assert_same(a, b):
    assert a[0] == b[0] and a[1] == b[1]
    for (v1, f1, c1, q1), (v2, f2, c2, q2) in zip(a[2], b[2]):
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_array_equal(f1, f2)
        assert (c1, q1) == (c2, q2)


def test_filters_are_pymeshlab_filters(door):
    names = pymeshlab.filter_list()
    for f in catalogue():
        assert f["name"] in names
        assert callable(getattr(pymeshlab.MeshSet, f["name"]))


def test_print_filter_parameter_list_shows_our_parameters(door, capfd):
    pymeshlab.print_filter_parameter_list(SURFACE)
    text = capfd.readouterr().out
    filt = next(f for f in catalogue() if f["name"] == SURFACE)
    for p in filt["params"]:
        assert f"\t{p['name']} : " in text, p["name"]
    assert "tolerance : PercentageValue" in text and "cell_size : PercentageValue" in text
    assert "degree : int = 3" in text and "curvature : str = 'mean'" in text


def test_parameter_defaults_are_the_catalogues(face):
    """pymeshlab's view of our dialog (initParameterList on face000) against the catalogue."""
    got = face.filter_parameter_values(SURFACE)
    filt = next(f for f in catalogue() if f["name"] == SURFACE)
    for p in filt["params"]:
        want = p["choices"].index(p["default"]) if p["type"] == "enum" else p["default"]
        if p["type"] == "path":  # no file by default
            assert got[p["name"]] == want == "", p["name"]
        else:
            assert got[p["name"]] == pytest.approx(want, rel=1e-6), p["name"]


def test_apply_filter_on_face000_gives_the_cli_mesh(face, cli_face000):
    before = snapshot(face)
    out = face.apply_filter(SURFACE, tolerance=0.5)
    assert out["rms_error"] <= 0.5 and out["grid_strategy"] == "camera" and out["tolerance"] == 0.5
    (new,) = out["layer_ids"]
    assert face.current_mesh_id() == new and face.mesh_number() == 2
    m = face.current_mesh()
    assert m.has_vertex_color() and m.has_vertex_scalar()
    colours = m.vertex_color_matrix()
    assert np.ptp(colours[:, 0]) > 0.5 and np.ptp(colours[:, 2]) > 0.5  # a blue-white-red map, not white
    np.testing.assert_allclose(
        m.vertex_custom_scalar_attribute_array("curvature_mean"), m.vertex_scalar_array(), rtol=1e-6, atol=1e-9
    )
    v_cli, f_cli = mesh_arrays(cli_face000)
    np.testing.assert_array_equal(m.vertex_matrix(), v_cli)  # double precision end to end: exactly
    np.testing.assert_array_equal(m.face_matrix(), f_cli)
    scan = face.mesh(before[0][0])  # the input layer is untouched: same data, still no colour
    np.testing.assert_array_equal(scan.vertex_matrix(), before[2][0][0])
    np.testing.assert_array_equal(scan.face_matrix(), before[2][0][1])
    assert (scan.has_vertex_color(), scan.has_vertex_scalar()) == before[2][0][2:]


def test_method_and_apply_filter_are_the_same_filter(face, face000):
    a = face.generate_fair_bspline_surface(tolerance=1.0, resolution=0.5)
    other = pymeshlab.MeshSet()
    other.load_new_mesh(str(face000))
    b = other.apply_filter(SURFACE, tolerance=1.0, resolution=0.5)
    assert a["segments"] == b["segments"] and a["vertices"] == b["vertices"]
    np.testing.assert_array_equal(face.current_mesh().vertex_matrix(), other.current_mesh().vertex_matrix())


def test_output_values_are_pymeshlabs_dict(face):
    """pymeshlab's own apply_filter, unwrapped: the plugin's measures as numbers and numpy arrays."""
    from fairspline.doors.pymeshlab import _raw_apply_filter as raw_apply_filter

    out = raw_apply_filter(face, "generate_scan_parameter_grid")
    assert isinstance(out["measured_cells"], int) and out["measured_cells"] > 80000
    np.testing.assert_array_equal(out["grid_shape"], [308, 425])
    assert isinstance(out["timings_total"], float) and out["timings_total"] > 0
    np.testing.assert_array_equal(out["layer_ids"], [1])
    assert "grid_strategy" not in out  # pymeshlab has no string type; the wrapped call returns it


@pytest.mark.parametrize("mlx", EXAMPLES, ids=lambda p: p.name)
def test_example_filterscripts_run(door, mlx, example_input):
    mesh, expect = example_input(mlx)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(mesh))
    scan = ms.current_mesh()
    n_vertices, n_faces = scan.vertex_number(), scan.face_number()
    ms.load_filter_script(str(mlx))
    ms.apply_filter_script()
    assert ms.mesh_number() == 2
    m = ms.current_mesh()
    if expect == "closed":  # every vertex and face kept, patches added
        assert m.vertex_number() > n_vertices and m.face_number() > n_faces
    else:
        assert m.vertex_number() > 80000 and m.has_vertex_color() and m.has_vertex_scalar()
    ms.set_current_mesh(0)
    assert not ms.current_mesh().has_vertex_color()  # the input itself is untouched
    assert ms.current_mesh().face_number() == n_faces


def test_filterscript_gives_the_same_mesh_as_the_call(face, face000, tmp_path):
    face.load_filter_script(str(write_mlx(tmp_path / "s.mlx", tolerance=1.0, resolution=0.5, alpha=0.05)))
    face.apply_filter_script()
    other = pymeshlab.MeshSet()
    other.load_new_mesh(str(face000))
    other.generate_fair_bspline_surface(tolerance=1.0, resolution=0.5, alpha=0.05)
    np.testing.assert_array_equal(face.current_mesh().vertex_matrix(), other.current_mesh().vertex_matrix())


def test_the_fallback_is_announced_once_where_the_plugin_cannot_load(tmp_path):
    code = (
        "import warnings, pymeshlab\nwarnings.simplefilter('default')\nimport fairspline.meshlab as fm\n"
        "import fairspline.meshlab\nfm.install(); fm.install('auto')\nprint(fm.door()[0])\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
        env=bridge_env(FAIRSPLINE_PYMESHLAB_PLUGIN=str(tmp_path / "nope.so")),
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["python"]
    notices = [line for line in p.stderr.splitlines() if "using the Python door" in line]
    assert len(notices) == 1 and "nope.so does not exist" in notices[0], p.stderr


def test_status_command(door):
    p = subprocess.run(
        [sys.executable, "-m", "fairspline.meshlab", "--status"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
        env=bridge_env(),
    )
    assert p.returncode == 0 and p.stdout.startswith("door: native ("), p.stdout + p.stderr


def test_failed_filters_do_not_corrupt_later_loads(door, face000):
    """pymeshlab 2025.7.post1 leaves a dangling progress logger behind a filter that throws (its own
    filters too): the next load into a new MeshSet wrote into freed memory and crashed or raised
    std::bad_alloc.  Through fairspline.meshlab a failed call is followed by a clean one; run in a child
    process so that a crash fails this test instead of killing the session."""
    code = (
        "import sys, pymeshlab, fairspline.meshlab as fm\n"
        "fm.install('native')\n"
        "for i in range(12):\n"
        "    ms = pymeshlab.MeshSet()\n"
        "    ms.load_new_mesh(sys.argv[1])\n"
        "    for call in (lambda: ms.generate_fair_bspline_surface(tolerance=-1),\n"
        "                 lambda: ms.compute_selection_by_condition_per_vertex(condselect='x >')):\n"
        "        try:\n"
        "            call()\n"
        "        except pymeshlab.PyMeshLabException:\n"
        "            pass\n"
        "    del ms\n"
        "print('survived')\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, str(face000)],
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
        env=bridge_env(),
    )
    assert p.returncode == 0 and p.stdout.strip() == "survived", (p.returncode, p.stderr[-2000:])


def test_pymeshlab_still_prints_after_a_failed_call(face, capfd):
    """pymeshlab 2025.7.post1 leaves std::cout redirected into a buffer after a filter throws; the door
    points it back, so the parameter list a user asks for after a refused call is still printed."""
    with pytest.raises(pymeshlab.PyMeshLabException):
        face.generate_fair_bspline_surface(tolerance=-1)
    with pytest.raises(pymeshlab.PyMeshLabException):
        face.compute_selection_by_condition_per_vertex(condselect="x >")  # one of pymeshlab's own
    capfd.readouterr()
    pymeshlab.print_filter_parameter_list(SURFACE)
    assert "\ttolerance : PercentageValue" in capfd.readouterr().out

# SPDX-License-Identifier: GPL-3.0-or-later
"""The native pymeshlab door runs the engine in pymeshlab's own interpreter (the plugin calls it through
the Python C API, with the layers in memory), and gives the same layers, bit for bit, as the plugin's
subprocess (``FAIRSPLINE_ENGINE=subprocess``: a PLY round trip through ``python -m
fairspline.doors.bridge``, as in MeshLab's GUI) and as the CLI.  Needs the native plugin
(``scripts/install-meshlab-plugin --pymeshlab``)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pymeshlab = pytest.importorskip("pymeshlab")
import fairspline.meshlab as fm  # noqa: E402 (after the importorskip)
from fairspline import FairsplineError  # noqa: E402
from fairspline.doors import pymeshlab as door  # noqa: E402
from fairspline.io import read_scan  # noqa: E402


@pytest.fixture(scope="module")
def native():
    try:
        fm.install("native")
    except FairsplineError as exc:
        if os.environ.get("FAIRSPLINE_REQUIRE_MESHLAB") == "1":
            pytest.fail(str(exc))
        pytest.skip(f"{exc} (scripts/install-meshlab-plugin --pymeshlab)")
    yield
    os.environ.pop("FAIRSPLINE_ENGINE", None)
    fm.install()


def _run(ms, engine, name, **kw):
    """Filter ``name`` on the current layer with the engine in ``engine``; (result, layer arrays)."""
    os.environ["FAIRSPLINE_ENGINE"] = engine
    try:
        out = ms.apply_filter(name, **kw)
    finally:
        os.environ.pop("FAIRSPLINE_ENGINE", None)
    assert json.loads(door._last_report())["engine"] == engine
    m = ms.current_mesh()
    arrays = {
        "vertices": m.vertex_matrix(),
        "faces": m.face_matrix(),
        "edges": m.edge_matrix(),
        "colors": m.vertex_color_matrix(),
        "quality": m.vertex_scalar_array(),
        "normals": m.vertex_normal_matrix(),
    }
    for a in ("curvature_mean", "curvature_gaussian"):
        try:
            arrays[a] = m.vertex_custom_scalar_attribute_array(a)
        except Exception:  # noqa: BLE001, S110 - a layer without that attribute
            pass
    if m.face_number():
        if m.has_face_scalar():
            arrays["face_quality"] = m.face_scalar_array()
        arrays["face_selection"] = m.face_selection_array()
    return out, arrays


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k


def test_face000_in_process_is_the_subprocess_and_the_cli(native, face000_path, tmp_path):
    got = {}
    for engine in ("in-process", "subprocess"):
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(face000_path)
        got[engine] = _run(ms, engine, "generate_fair_bspline_surface", tolerance=0.5, curvature="mean")
    (oi, ai), (os_, as_) = got["in-process"], got["subprocess"]
    assert "curvature_mean" in ai and ai["vertices"].shape[0] > 80000
    _same(ai, as_)
    assert {k: v for k, v in oi.items() if k != "timings"}.keys() == {k for k in os_ if k != "timings"}
    for k in oi:
        if k != "timings":
            assert np.array_equal(oi[k], os_[k]), k
    r = subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", "-q", "surface", face000_path, "-o", str(tmp_path / "c.ply")]
        + ["--tolerance", "0.5", "--curvature", "mean"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    cli = read_scan(tmp_path / "c.ply")
    assert np.array_equal(cli["vertices"], ai["vertices"]) and np.array_equal(cli["faces"], ai["faces"])
    q = np.asarray(cli["vertex_properties"]["quality"], np.float64)
    assert np.array_equal(q, ai["quality"])


def test_curve_and_fill_in_process_are_the_subprocess(native, make_samples, bunny_path, tmp_path):
    t = np.linspace(0, 2 * np.pi, 60)
    pts = np.delete(np.c_[np.cos(t) * 10, np.sin(t) * 10, t], np.s_[15:24], axis=0)
    edges = np.c_[np.arange(len(pts) - 1), np.arange(1, len(pts))].astype(np.int32)
    holed = make_samples.make_holed_bunny(str(tmp_path), bunny_path, seed=1)["path"]
    for load, name in (
        (
            lambda ms: ms.add_mesh(pymeshlab.Mesh(vertex_matrix=pts, edge_matrix=edges), "helix"),
            "generate_fair_bspline_curve",
        ),
        (lambda ms: ms.load_new_mesh(holed), "meshing_close_holes_fair_bspline"),
    ):
        got = []
        for engine in ("in-process", "subprocess"):
            ms = pymeshlab.MeshSet()
            load(ms)
            got.append(_run(ms, engine, name)[1])
        _same(*got)


def test_refused_input_in_process_is_one_line_and_leaves_the_meshset(native):
    ms = pymeshlab.MeshSet()
    ms.create_cube()
    n, v = ms.mesh_number(), ms.current_mesh().vertex_matrix().copy()
    with pytest.raises(FairsplineError, match="grid"):
        ms.generate_fair_bspline_surface(grid="camera")
    report = json.loads(door._last_report())
    assert report["engine"] == "in-process" and report["kind"] == "bad_input" and "\n" not in report["error"]
    assert ms.mesh_number() == n and np.array_equal(ms.current_mesh().vertex_matrix(), v)

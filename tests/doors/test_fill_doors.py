# SPDX-License-Identifier: GPL-3.0-or-later
"""The hole filler through every door (issue 14): pymeshlab (a new layer, the patch selected, the input
untouched), ``fairspline fill``, ``fairspline batch --filter fill``, the MeshLab bridge, and the surface
filter's ``--mode fill``; real files, real MeshSets, subprocesses."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pymeshlab = pytest.importorskip("pymeshlab")
import fairspline.meshlab  # noqa: E402,F401  (adds the filters to pymeshlab.MeshSet)
from fairspline import FairsplineError  # noqa: E402
from fairspline.core.meshtopo import mesh_topology  # noqa: E402
from fairspline.io import read_scan, write_mesh  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run(*args, module="fairspline.doors.cli"):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "plugin"))
    return subprocess.run(
        [sys.executable, "-m", module, *map(str, args)], capture_output=True, text=True, env=env, timeout=600
    )


@pytest.fixture(scope="module")
def meshes(make_samples, bunny_path, tmp_path_factory):
    d = tmp_path_factory.mktemp("fill")
    h = make_samples.make_holed_bunny(str(d), bunny_path, seed=1)
    closed = read_scan(bunny_path)
    write_mesh(str(d / "whole.ply"), closed["vertices"], closed["faces"])
    write_mesh(str(d / "cloud.ply"), closed["vertices"], None)
    return {"holed": h["path"], "whole": str(d / "whole.ply"), "cloud": str(d / "cloud.ply"), "dir": d, "truth": h}


def test_pymeshlab_adds_a_closed_layer_with_the_patch_selected(meshes):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(meshes["holed"])
    v0, f0 = ms.current_mesh().vertex_matrix().copy(), ms.current_mesh().face_matrix().copy()
    out = ms.meshing_close_holes_fair_bspline()
    assert (out["holes_found"], out["holes_closed"], out["holes_left_open"]) == (4, 4, 0)
    assert ms.mesh_number() == 2 and ms.current_mesh_id() == out["layer_ids"][0]
    m = ms.current_mesh()
    assert m.selected_face_number() == out["patch_faces"] == m.face_number() - len(f0) > 0
    sel = m.face_selection_array()
    assert not sel[: len(f0)].any() and sel[len(f0) :].all()
    np.testing.assert_array_equal(m.face_scalar_array()[len(f0) :] > 0, True)
    np.testing.assert_array_equal(m.vertex_matrix()[: len(v0)], v0)
    t = ms.get_topological_measures()
    assert t["boundary_edges"] == 0 and t["is_mesh_two_manifold"]
    ms.set_current_mesh(0)  # the input layer is as it was
    np.testing.assert_array_equal(ms.current_mesh().vertex_matrix(), v0)
    np.testing.assert_array_equal(ms.current_mesh().face_matrix(), f0)
    assert ms.current_mesh().selected_face_number() == 0


def test_pymeshlab_failure_leaves_the_meshset_as_it_was(meshes):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(meshes["cloud"])
    with pytest.raises(FairsplineError, match="point cloud"):
        ms.meshing_close_holes_fair_bspline()
    with pytest.raises(FairsplineError, match="rings"):
        ms.meshing_close_holes_fair_bspline(rings=0)
    assert ms.mesh_number() == 1 and ms.current_mesh_id() == 0


def test_cli_fill_writes_the_mesh_and_a_report(meshes, tmp_path):
    out, rep, png = tmp_path / "closed.ply", tmp_path / "r.json", tmp_path / "closed.png"
    r = run("fill", meshes["holed"], "-o", out, "--report", rep, "--png", png, "--rings", "3", "--curvature", "mean")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote {out}: closed 4 of 4 hole(s)")
    report = json.loads(rep.read_text())
    m = report["measures"]
    assert m["holes_closed"] == 4 and report["params"]["rings"] == 3 and len(m["holes"]) == 4
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res, src = read_scan(out), read_scan(meshes["holed"])
    np.testing.assert_array_equal(res["vertices"][: len(src["vertices"])], src["vertices"])  # doubles in the PLY
    assert not mesh_topology(res["faces"], len(res["vertices"])).loops
    patch = res["vertex_properties"]["fill_patch"]
    assert (patch[: len(src["vertices"])] == 0).all() and (patch[len(src["vertices"]) :] > 0).all()
    r = run("fill", meshes["holed"], "-o", out)  # no --overwrite: refused, nothing written
    assert r.returncode == 2 and "already exists" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_no_holes_exits_0_with_a_note_and_a_cloud_exits_2(meshes, tmp_path):
    r = run("fill", meshes["whole"], "-o", tmp_path / "same.ply")
    assert r.returncode == 0, r.stderr
    assert "fairspline: notice: the mesh has no holes" in r.stderr and "closed 0 of 0 hole(s)" in r.stdout
    r = run("fill", meshes["cloud"], "-o", tmp_path / "x.ply")
    assert r.returncode == 2 and not (tmp_path / "x.ply").exists()
    assert r.stderr.startswith("fairspline: error:") and "point cloud" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_batch_fill_reports_each_mesh(meshes, tmp_path):
    r = run(
        "batch",
        meshes["holed"],
        meshes["whole"],
        meshes["cloud"],
        "-o",
        tmp_path / "out",
        "--filter",
        "fill",
        "--workers",
        "1",
        "--rings",
        "3",
    )
    assert r.returncode == 1, r.stderr  # the point cloud failed alone
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    status = {os.path.basename(s["input"]): s for s in rep["scans"]}
    assert status["bunny_holes_1.ply"]["status"] == "ok" and status["whole.ply"]["status"] == "ok"
    assert status["cloud.ply"]["status"] == "failed" and "point cloud" in status["cloud.ply"]["error"]
    assert status["bunny_holes_1.ply"]["measures"]["holes_closed"] == 4 and rep["params"]["rings"] == 3
    assert status["bunny_holes_1.ply"]["filled"] > 0
    assert (tmp_path / "out" / "bunny_holes_1.ply").exists() and (tmp_path / "out" / "whole.ply").exists()
    r = run("batch", meshes["holed"], "-o", tmp_path / "out2", "--filter", "fill", "--tolerance", "1")
    assert r.returncode == 2 and "--tolerance: not an option of the fill filter" in r.stderr


def test_bridge_runs_the_fill_filter(meshes, tmp_path):
    params = tmp_path / "p.json"
    params.write_text(json.dumps({"rings": 2, "select_patch": True}))
    out, rep = tmp_path / "out.ply", tmp_path / "rep.json"
    r = run(
        "meshing_close_holes_fair_bspline",
        "--input",
        meshes["holed"],
        "--output",
        out,
        "--params",
        params,
        "--report",
        rep,
        module="fairspline.doors.bridge",
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["measures"]["holes_closed"] == 4 and report["layers"][0]["faces"] > 0
    r = run(
        "meshing_close_holes_fair_bspline",
        "--input",
        meshes["cloud"],
        "--output",
        tmp_path / "o2.ply",
        module="fairspline.doors.bridge",
    )
    assert r.returncode == 2 and r.stderr.startswith("ERROR ") and "point cloud" in r.stderr


def test_surface_mode_fill_through_the_cli(samples, tmp_path):
    out = tmp_path / "filled.ply"
    r = run("surface", samples["rangemap"]["path"], "-o", out, "--mode", "fill")
    assert r.returncode == 0, r.stderr
    res, src = read_scan(out), read_scan(samples["rangemap"]["path"])
    island = samples["rangemap"]["island"][samples["rangemap"]["mask"]]  # the floating island is dropped
    np.testing.assert_array_equal(res["vertices"][: int((~island).sum())], src["vertices"][~island])
    r = run(
        "surface",
        samples["rangemap"]["path"],
        "-o",
        tmp_path / "f2.ply",
        "--mode",
        "fill",
        "--spline",
        tmp_path / "f2.npz",
    )
    assert r.returncode == 2 and "spline" in r.stderr and not (tmp_path / "f2.ply").exists()

# SPDX-License-Identifier: GPL-3.0-or-later
"""The same scan and parameters give the same mesh, bit for bit, through every door.

face000 (pymeshlab's real range scan) at tolerance 0.5 through the CLI, the pymeshlab door (which hands
the pipeline the mesh without the PLY camera element), batch on local processes, batch on a real Dask
scheduler with workers on 127.0.0.1 (the session's cluster), and the MeshLab bridge's Python side run as
the C++ plugin runs it (``python -m fairspline.doors.bridge``).  Vertices and faces are compared with
``np.array_equal``.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from fairspline.doors import batch
from fairspline.io import read_scan

TOL = 0.5


def _run(*args):
    r = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def meshes(face000_path, tmp_path_factory, session_cluster):
    """name -> (vertices, faces, grid shape, segments) for every door."""
    tmp = tmp_path_factory.mktemp("doors")
    out = {}

    _run(
        "fairspline.doors.cli",
        "-q",
        "surface",
        face000_path,
        "-o",
        str(tmp / "cli.ply"),
        "--tolerance",
        str(TOL),
        "--report",
        str(tmp / "cli.json"),
    )
    rep = json.loads((tmp / "cli.json").read_text())
    m = read_scan(tmp / "cli.ply")
    out["cli"] = (m["vertices"], m["faces"], rep["measures"]["grid_shape"], rep["measures"]["segments"])

    pymeshlab = pytest.importorskip("pymeshlab")
    import fairspline.meshlab  # noqa: F401  (adds the filters to pymeshlab.MeshSet)

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(face000_path)
    res = ms.generate_fair_bspline_surface(tolerance=TOL)
    layer = ms.current_mesh()
    out["pymeshlab"] = (layer.vertex_matrix(), layer.face_matrix(), res["grid_shape"], res["segments"])

    recs = batch.run([face000_path], str(tmp / "local"), params={"tolerance": TOL}, workers=1, progress=False)
    assert recs[0]["status"] == "ok", recs[0]["error"]
    m = read_scan(recs[0]["output"])
    out["batch local"] = (m["vertices"], m["faces"], recs[0]["measures"]["grid_shape"], recs[0]["segments"])

    session_cluster.wait_for_workers(2, timeout=120)  # the session's Dask cluster (tests/conftest.py)
    recs = batch.run(
        [face000_path],
        str(tmp / "dask"),
        params={"tolerance": TOL},
        scheduler=session_cluster.scheduler_address,
        progress=False,
    )
    assert recs[0]["status"] == "ok", recs[0]["error"]
    assert recs[0]["worker"].startswith("tcp://127.0.0.1:")
    m = read_scan(recs[0]["output"])
    out["batch dask"] = (m["vertices"], m["faces"], recs[0]["measures"]["grid_shape"], recs[0]["segments"])

    (tmp / "params.json").write_text(json.dumps({"tolerance": TOL}))
    _run(
        "fairspline.doors.bridge",
        "generate_fair_bspline_surface",
        "--input",
        face000_path,
        "--output",
        str(tmp / "bridge.ply"),
        "--params",
        str(tmp / "params.json"),
        "--report",
        str(tmp / "bridge.json"),
    )
    rep = json.loads((tmp / "bridge.json").read_text())
    m = read_scan(tmp / "bridge.ply")
    out["bridge"] = (m["vertices"], m["faces"], rep["measures"]["grid_shape"], rep["measures"]["segments"])
    return out


@pytest.mark.parametrize("door", ["pymeshlab", "batch local", "batch dask", "bridge"])
def test_every_door_gives_the_cli_mesh_bit_for_bit(meshes, door):
    v0, f0, shape0, seg0 = meshes["cli"]
    v, f, shape, seg = meshes[door]
    assert (list(shape), list(seg)) == (list(shape0), list(seg0))
    assert v.shape == v0.shape and f.shape == f0.shape
    assert np.array_equal(v, v0)
    assert np.array_equal(f, f0)


def test_the_cli_mesh_is_the_camera_lattice(meshes):
    """The shared grid is face000's camera lattice (about 308 x 449 pixels, u along the image's x, which
    is the world's +x: the rule of scan/shared.py::_canonical_axes), cropped to the kept cells."""
    v, f, shape, seg = meshes["cli"]
    assert abs(shape[0] - 308) <= 3 and 400 <= shape[1] <= 452
    assert len(v) > 80000 and len(f) > 150000

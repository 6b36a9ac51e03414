# SPDX-License-Identifier: GPL-3.0-or-later
"""Organised PLY point clouds with NaN dropouts: read, gridded with the NaN vertices as missing cells,
and fitted through the CLI, like the same heights saved as a .npy height field.

The files are written here byte by byte in the two header conventions organised PLYs use: PCL's
binary writer with a camera element (no focal length, viewport = width x height, every point written,
NaN for dropouts) and an ASCII file with ``obj_info num_cols / num_rows``; and a third with no header
hint, which needs ``--grid order --width``.
"""

import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

from fairspline import FairsplineError, io, scan

ROWS, COLS = 30, 40


@pytest.fixture(scope="module")
def organised(tmp_path_factory):
    d = tmp_path_factory.mktemp("organised")
    rng = np.random.default_rng(11)
    y, x = np.mgrid[0:ROWS, 0:COLS].astype(float)
    z = 2.0 * np.exp(-((x - 25) ** 2 + (y - 12) ** 2) / 60.0) + 0.3 * np.sin(x / 5.0)
    drop = ((x - 12) ** 2 + (y - 18) ** 2 < 10) | (rng.random((ROWS, COLS)) < 0.03)  # a hole and dropouts
    z[drop] = np.nan
    v = np.stack([x, y, z], -1).reshape(-1, 3)
    v[drop.ravel()] = np.nan  # a dropout has no x and y either
    np.save(d / "heights.npy", z)

    names = [
        "view_px",
        "view_py",
        "view_pz",
        "x_axisx",
        "x_axisy",
        "x_axisz",
        "y_axisx",
        "y_axisy",
        "y_axisz",
        "z_axisx",
        "z_axisy",
        "z_axisz",
        "focal",
        "scalex",
        "scaley",
        "centerx",
        "centery",
    ]
    head = [
        "ply",
        "format binary_little_endian 1.0",
        "comment PCL generated",
        f"element vertex {len(v)}",
        "property float x",
        "property float y",
        "property float z",
        "element face 0",
        "property list uchar int vertex_indices",
        "element camera 1",
    ]
    head += [f"property float {n}" for n in names] + [
        "property int viewportx",
        "property int viewporty",
        "property float k1",
        "property float k2",
        "end_header",
    ]
    cam = struct.pack("<12f", 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1) + struct.pack("<5f", 0, 0, 0, 0, 0)
    cam += struct.pack("<ii", COLS, ROWS) + struct.pack("<2f", 0, 0)
    (d / "pcl.ply").write_bytes(("\n".join(head) + "\n").encode() + v.astype("<f4").tobytes() + cam)

    rows = "\n".join(" ".join("nan" if np.isnan(c) else repr(float(c)) for c in p) for p in v.astype(np.float32))
    (d / "ascii.ply").write_text(
        "ply\nformat ascii 1.0\nobj_info num_cols %d\nobj_info num_rows %d\nelement vertex "
        "%d\nproperty float x\nproperty float y\nproperty float z\nend_header\n%s\n" % (COLS, ROWS, len(v), rows)
    )
    (d / "plain.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n%s\n" % (len(v), rows)
    )
    return {"dir": d, "vertices": v.astype(np.float32).astype(float), "measured": ~drop}


@pytest.mark.parametrize("name", ["pcl.ply", "ascii.ply", "plain.ply"])
def test_nan_vertices_are_read_as_dropouts(organised, name):
    path = organised["dir"] / name
    s = io.read_scan(path)
    assert np.array_equal(s["vertices"], organised["vertices"], equal_nan=True)
    assert np.array_equal(s["valid"], organised["measured"].ravel())
    assert s["shape"] == (None if name == "plain.ply" else (ROWS, COLS))
    pymeshlab = pytest.importorskip("pymeshlab")  # pymeshlab loads the same file (dropping the NaN points)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    assert ms.current_mesh().vertex_number() == organised["measured"].sum()


@pytest.mark.parametrize("name, width", [("pcl.ply", 0), ("ascii.ply", 0), ("plain.ply", COLS)])
def test_nan_vertices_become_missing_cells(organised, name, width):
    s = io.read_scan(organised["dir"] / name)
    for strategy in ("auto", "order"):
        g = scan.grid_from_scan(s, strategy=strategy, width=width, min_island=0)
        assert g.strategy == "order" and g.shape == (ROWS, COLS)
        assert np.array_equal(g.mask, organised["measured"])
        assert np.array_equal(g.grid[g.mask], organised["vertices"].reshape(ROWS, COLS, 3)[g.mask])
        assert np.all(g.vertex_cell[~organised["measured"].ravel()] == -1)


def _surface(*args):
    r = subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", "-q", "surface", *args, "--tolerance", "0.05", "--overwrite"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    return r


@pytest.mark.parametrize(
    "name, extra",
    [("pcl.ply", []), ("ascii.ply", ["--grid", "order"]), ("plain.ply", ["--grid", "order", "--width", str(COLS)])],
)
def test_cli_fits_an_organised_ply_with_dropouts_as_it_fits_the_npy(organised, name, extra):
    d = organised["dir"]
    ref = _surface(str(d / "heights.npy"), "-o", str(d / "npy.ply"), "--report", str(d / "npy.json"))
    assert ref.returncode == 0, ref.stderr
    r = _surface(str(d / name), "-o", str(d / "out.ply"), "--report", str(d / "out.json"), *extra)
    assert r.returncode == 0, r.stderr
    got = json.loads((d / "out.json").read_text())["measures"]
    want = json.loads((d / "npy.json").read_text())["measures"]
    assert got["grid_strategy"] == "order"
    assert got["measured_cells"] == want["measured_cells"] == int(organised["measured"].sum())
    assert got["filled_samples"] == want["filled_samples"] > 0  # the hole and the dropouts are filled
    assert got["rms_error"] <= 0.05
    out = io.read_scan(d / "out.ply")
    assert np.all(np.isfinite(out["vertices"])) and len(out["faces"]) > 0
    os.unlink(d / "out.ply")


def test_infinite_coordinates_are_still_corrupt(tmp_path):
    p = tmp_path / "inf.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n1 inf 0\n0 1 0\n"
    )
    with pytest.raises(FairsplineError, match="infinite"):
        io.read_scan(p)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The real face scan through the whole CLI: crack-free fair mesh over the face's footprint.

Distances from the scan to the output are measured by pymeshlab (point-to-surface, independent of
our code); boundary loops by our counter, cross-checked against pymeshlab's own count.
"""

import subprocess
import sys

import numpy as np
import pytest

TOL = 0.5


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.fixture(scope="module")
def fair(face000_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("face") / "fair.ply"
    rep = out.with_suffix(".json")
    r = run_cli("-q", "surface", face000_path, "-o", str(out), "--tolerance", str(TOL), "--report", str(rep))
    assert r.returncode == 0, r.stderr
    return out, rep


def test_bridged_sheet_has_few_loops(face000_path, tmp_path):
    from fairspline import io
    from fairspline.core.meshtopo import boundary_loops

    out = tmp_path / "bridged.ply"
    r = run_cli("-q", "surface", face000_path, "-o", str(out), "--tolerance", str(TOL), "--steps", "bridge")
    assert r.returncode == 0, r.stderr
    assert len(boundary_loops(io.read_scan(out)["faces"])) <= 6


def test_boundary_loops_few(fair, face000_path):
    from fairspline import io
    from fairspline.core.meshtopo import boundary_loops

    raw = io.read_scan(face000_path)
    mesh = io.read_scan(fair[0])
    # the scan's own holes and cracks (44 loops: loops touching at a vertex are apart)
    assert len(boundary_loops(raw["faces"])) == 44
    loops = len(boundary_loops(mesh["faces"]))
    # the outer border and the openings at occlusion steps (shadows under the nose and chin, beside the
    # ears, above the band: the scan's own triangulation leaves them open too); holes and cracks filled
    assert loops <= 16
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(fair[0]))
    topo = ms.get_topological_measures()
    assert topo["boundary_edges"] > 0 and topo["number_holes"] == loops


def test_scan_lies_on_the_surface(fair, face000_path):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(face000_path)  # id 0: the scan
    ms.load_new_mesh(str(fair[0]))  # id 1: the fair surface
    ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False)
    d = np.abs(ms.mesh(0).vertex_scalar_array())
    covered = d <= 3 * TOL
    print(
        f"\n  within 3 tol: {covered.mean():.4f}; rms over those {np.sqrt(np.mean(d[covered] ** 2)):.3f}; "
        f"max {d.max():.2f}"
    )
    assert covered.mean() >= 0.95
    assert np.sqrt(np.mean(d[covered] ** 2)) <= 1.5 * TOL


def test_no_vertex_outside_the_grown_box(fair, face000_path):
    from fairspline import io

    v = io.read_scan(face000_path)["vertices"]
    w = io.read_scan(fair[0])["vertices"]
    lo, hi = v.min(0), v.max(0)
    grow = 0.05 * np.linalg.norm(hi - lo)
    assert np.all(w >= lo - grow) and np.all(w <= hi + grow)


def test_colour_quality_and_curvature_attributes(fair):
    from fairspline import io

    s = io.read_scan(fair[0])
    props = s["vertex_properties"]
    for k in (
        "red",
        "green",
        "blue",
        "quality",
        "curvature_mean",
        "curvature_gaussian",
        "curvature_k1",
        "curvature_k2",
    ):
        assert k in props and np.all(np.isfinite(props[k]))
    # quality is the chosen field (mean, the default); k1 >= k2 and H = (k1 + k2) / 2
    np.testing.assert_allclose(props["quality"], props["curvature_mean"], rtol=1e-6, atol=1e-7)
    assert np.all(props["curvature_k1"] >= props["curvature_k2"] - 1e-6)
    np.testing.assert_allclose(
        props["curvature_mean"], 0.5 * (props["curvature_k1"] + props["curvature_k2"]), atol=1e-5
    )
    colours = np.c_[props["red"], props["green"], props["blue"]]
    assert len(np.unique(colours, axis=0)) > 50  # a colour map, not a flat colour


def test_report(fair):
    import json

    m = json.loads(fair[1].read_text())["measures"]
    assert m["rms_error"] <= TOL and m["grid_strategy"] == "camera"
    assert m["tolerance"] == TOL and len(m["segments"]) == 2
    lo, hi = m["curvature_range"]
    assert lo == -hi and hi > 0  # zero-symmetric for the signed mean curvature

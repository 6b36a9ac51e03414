# SPDX-License-Identifier: GPL-3.0-or-later
"""The job runner (fairspline.app.jobs): the in-memory unit and the file job every door runs.

Checked against the pieces it is made of (the pipeline's own result, io.write_mesh of the same
layers), not against figures copied from a run.
"""

import json
import os
import warnings

import numpy as np
import pytest

from fairspline import FairsplineError, FairsplineWarning, io
from fairspline.app import catalogue as filters
from fairspline.app import jobs, pipeline


@pytest.fixture(scope="module")
def sheet(make_samples, tmp_path_factory):
    return make_samples.make_sheet(str(tmp_path_factory.mktemp("jobs")), nu=24, nv=16)["ply"]


def test_run_scan_is_the_pipeline_with_checked_params_and_plain_measures(sheet):
    scan = io.read_scan(sheet)
    res = jobs.run_scan("surface", scan, {"tolerance": 0.05, "inserted_layer": True})
    ref = pipeline.run_surface(scan, tolerance=0.05, inserted_layer=True)
    assert res["filter"] == filters.SURFACE.name
    assert res["params"] == dict(filters.SURFACE.defaults(), tolerance=0.05, inserted_layer=True)
    assert [layer["name"] for layer in res["layers"]] == [layer["name"] for layer in ref["layers"]]
    for a, b in zip(res["layers"], ref["layers"]):  # the same numbers: the runner computes nothing
        np.testing.assert_array_equal(a["vertices"], b["vertices"])
    assert res["measures"]["segments"] == list(ref["fit"].segments)
    json.dumps(res["measures"], allow_nan=False)  # plain data
    assert res["notices"] == [] and res["fit"] is not None
    for bad in ({"tolerance": -1}, {"no_such": 1}):
        with pytest.raises(FairsplineError):
            jobs.run_scan(filters.SURFACE, scan, bad)
    with pytest.raises(FairsplineError, match="unknown filter"):
        jobs.run_scan("generate_nothing", scan)


def test_warnings_become_one_line_notices_and_warnings():
    notices, others = [], []
    with jobs._collect_warnings(notices, others):
        np.array([0.0, 1.0]) / np.array([0.0, 0.0])  # numpy: divide by zero and invalid value
        warnings.warn("dropped 2 points\n  (repeated)", FairsplineWarning, stacklevel=1)
        for _ in range(3):
            warnings.warn("same again", FairsplineWarning, stacklevel=1)
    assert notices == ["dropped 2 points (repeated)", "same again (3 times)"]
    assert len(others) == 2 and all(w.startswith("RuntimeWarning: ") and "test_jobs.py:" in w for w in others)
    with jobs._collect_warnings(notices, others):  # a second stage repeating the first adds nothing
        warnings.warn("same again", FairsplineWarning, stacklevel=1)
    assert len(notices) == 2


def test_layer_paths_name_every_layer_once():
    layers = [
        {"name": "fair_bspline_surface", "faces": np.zeros((1, 3))},
        {"name": "inserted_points", "faces": None},
        {"name": "control_net", "faces": np.zeros((1, 3))},
        {"name": "control net", "faces": np.zeros((1, 3))},
    ]
    paths = jobs.layer_paths("out/fair.obj", layers)
    assert paths[:3] == ["out/fair.obj", "out/fair_inserted_points.ply", "out/fair_control_net.obj"]
    assert len(set(paths)) == 4 and paths[3].startswith("out/fair_control_net")


def test_run_file_writes_what_run_scan_makes_and_reports_it(sheet, tmp_path):
    out = tmp_path / "fair.ply"
    rep = jobs.run_file(
        "surface", sheet, out, params={"tolerance": 0.05, "control_net_layer": True}, report_path=tmp_path / "fair.json"
    )
    res = jobs.run_scan("surface", io.read_scan(sheet), {"tolerance": 0.05, "control_net_layer": True})
    for layer, entry in zip(res["layers"], rep["layers"]):  # byte for byte what write_mesh makes of the layer
        ref = tmp_path / ("ref_" + entry["file"])
        io.write_mesh(
            ref,
            layer["vertices"],
            layer.get("faces"),
            vertex_colors=layer.get("vertex_colors"),
            vertex_quality=layer.get("vertex_quality"),
            attributes=layer.get("attributes"),
            edges=layer.get("edges"),
        )
        assert (tmp_path / entry["file"]).read_bytes() == ref.read_bytes()
        assert entry["vertices"] == len(layer["vertices"]) and entry["faces"] == len(layer["faces"])
    assert [e["file"] for e in rep["layers"]] == ["fair.ply", "fair_control_net.ply"]
    assert json.loads((tmp_path / "fair.json").read_text()) == rep
    assert set(rep) == {"filter", "input", "output", "params", "layers", "measures", "notices", "warnings", "seconds"}
    assert rep["measures"] == res["measures"] | {"timings": rep["measures"]["timings"]}


def test_run_file_checks_everything_before_the_work(sheet, tmp_path):
    (tmp_path / "r.json").write_text("keep")
    with pytest.raises(io.OutputExistsError):
        jobs.run_file("surface", sheet, tmp_path / "o.ply", report_path=tmp_path / "r.json")
    with pytest.raises(FairsplineError, match="spline"):
        jobs.run_file("curve", sheet, tmp_path / "o.ply", spline=tmp_path / "s.npz")
    with pytest.raises(FairsplineError, match="STL cannot hold a curve"):
        jobs.run_file("curve", sheet, tmp_path / "o.stl")
    with pytest.raises(FairsplineError, match="input"):
        jobs.run_file("surface", sheet, sheet, overwrite=True)
    assert sorted(os.listdir(tmp_path)) == ["r.json"]


def test_a_failing_output_leaves_none_of_them(sheet, tmp_path):
    def broken(tmp, result, scan):
        raise RuntimeError("the renderer broke")

    with pytest.raises(RuntimeError, match="renderer broke"):
        jobs.run_file(
            "surface",
            sheet,
            tmp_path / "o.ply",
            params={"inserted_layer": True},
            report_path=tmp_path / "o.json",
            spline=tmp_path / "o.npz",
            renders=[(tmp_path / "x.png", broken)],
        )
    assert os.listdir(tmp_path) == []  # no mesh, layer, spline or report, and no temporary files


def test_progress_runs_forward_and_says_done_once(sheet, tmp_path):
    seen = []
    jobs.run_file("surface", sheet, tmp_path / "o.ply", progress=lambda f, text: seen.append((f, text)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert [t for _, t in seen].count("done") == 1 and seen[-1][1] == "done"
    assert any(t.startswith("fitting") for _, t in seen) and any(t.startswith("writing") for _, t in seen)


def test_progress_moves_during_a_fine_tessellation_and_its_curvature(make_samples, tmp_path):
    """A fine resolution (seconds on a real scan) reports block by block, not one frozen step, and the
    blocks give the same mesh and curvature as one evaluation of the whole lattice."""
    from fairspline.core.tessellate import tessellate

    scan = io.read_scan(make_samples.make_sheet(str(tmp_path), nu=48, nv=32)["ply"])
    seen = []
    res = jobs.run_scan("surface", scan, {"resolution": 16}, progress=lambda f, text: seen.append((f, text)))
    stages = [t for _, t in seen]
    assert stages.index("tessellating") < stages.index("computing the curvature") < stages.index("colouring")
    for stage in ("tessellating", "computing the curvature"):
        steps = sorted({f for f, t in seen if t == stage})
        assert len(steps) >= 3, (stage, steps)  # the bar moves within the stage
    assert [f for f, _ in seen] == sorted(f for f, _ in seen)
    fit, layer = res["fit"], res["layers"][0]
    fp = np.ones([len(q) for q in fit.parameters], bool)
    whole = tessellate(fit.surface, fit.parameters, fp, 16)
    steps = []
    blocks = tessellate(fit.surface, fit.parameters, fp, 16, progress=steps.append)
    assert len(steps) > 1 and steps[-1] == 1.0
    for k in ("vertices", "normals", "faces"):
        np.testing.assert_array_equal(whole[k], blocks[k])
    u, v = whole["lattice_params"]
    ref, steps = fit.surface.curvature(u, v), []
    blocks = pipeline._curvature(fit.surface, u, v, steps.append, block=5000)
    assert len(steps) > 3 and steps[-1] == 1.0
    for k in ref:
        np.testing.assert_array_equal(ref[k], blocks[k])
    assert len(layer["vertices"]) > 0.5 * len(whole["vertices"])

"""The single flavour in MeshLab 2025.07 built from source, without the GUI: ``fairspline-meshlab-run``
loads the plugins through that build's own PluginManager, opens face000 with its io_base plugin and
applies our filters (by name, or from a FilterScript) as meshlabserver did."""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import EXAMPLES, catalogue, mesh_arrays, process_gone, read_mesh, run_host


def _layers(summary):
    return {layer["id"]: layer for layer in summary["layers"]}


def test_the_filters_are_listed_with_their_pymeshlab_names(meshlab2025):
    rc, summary, err = run_host(meshlab2025, ["--list"])
    assert rc == 0, err
    assert summary["meshlab_version"] == "2025.07"
    ours = {f["name"]: f for f in summary["filters"] if f["plugin"] == "FilterFairspline"}
    for f in catalogue():
        assert ours[f["menu_name"]]["python_name"] == f["name"]
    assert ours["Fair B-spline Surface from Scan Grid"]["class"] & 0x04000  # FilterPlugin::RangeMap


def test_surface_on_face000_gives_the_cli_mesh_and_leaves_the_scan(meshlab2025, face000, cli_face000, tmp_path):
    out = tmp_path / "fair.ply"
    rc, summary, err = run_host(
        meshlab2025, ["-i", face000, "-f", "generate_fair_bspline_surface", "tolerance=0.5", "-o", out]
    )
    assert rc == 0, err
    (run,) = summary["runs"]
    values = run["output_values"]
    assert values["rms_error"] <= 0.5 and values["tolerance"] == 0.5 and values["layer_ids"] == [1]
    layers = _layers(summary)
    assert layers[0]["label"] == "face000.ply" and layers[0]["vertex_color"] is False  # the scan: untouched
    assert layers[1]["label"] == "fair_bspline_surface" and layers[1]["current"]
    assert layers[1]["vertex_color"] and layers[1]["vertex_quality"]
    assert "fairspline: grid_strategy = camera" in summary["log"]
    assert [line for line in err.splitlines() if "done" in line] == ["[100%] fairspline: done"]
    v, f = mesh_arrays(out)
    v_cli, f_cli = mesh_arrays(cli_face000)
    # MeshLab 2025.07's GUI build holds single-precision coordinates: the CLI's mesh rounded to float32
    np.testing.assert_array_equal(v, v_cli.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(f, f_cli)
    assert read_mesh(out).has_vertex_color()


@pytest.mark.parametrize("mlx", EXAMPLES, ids=lambda p: p.name)
def test_example_filterscripts_run(meshlab2025, mlx, example_input, tmp_path):
    mesh, expect = example_input(mlx)
    rc, summary, err = run_host(meshlab2025, ["-i", mesh, "-s", mlx, "--save-all", tmp_path])
    assert rc == 0, err
    layers = _layers(summary)
    assert len(layers) == 2 and layers[0]["vertex_color"] is False
    if expect == "closed":
        assert layers[1]["vertices"] > layers[0]["vertices"] and layers[1]["faces"] > layers[0]["faces"]
    else:
        assert layers[1]["vertices"] > 80000 and layers[1]["vertex_color"]


def test_lengths_take_a_percentage(meshlab2025, face000):
    rc, summary, err = run_host(
        meshlab2025, ["-i", face000, "-f", "generate_fair_bspline_surface", "tolerance=0.4%", "resolution=0.5"]
    )
    assert rc == 0, err
    ms_diag = read_mesh(face000).bounding_box().diagonal()
    assert summary["runs"][0]["output_values"]["tolerance"] == pytest.approx(0.004 * ms_diag, rel=1e-5)


def test_a_bad_parameter_fails_and_changes_nothing(meshlab2025, face000):
    rc, summary, _ = run_host(meshlab2025, ["-i", face000, "-f", "generate_fair_bspline_surface", "tolerance=-1"])
    assert rc == 1
    assert "fairspline: generate_fair_bspline_surface: parameter 'tolerance' is -1.0" in summary["error"]
    assert [layer["id"] for layer in summary["layers"]] == [0] and summary["layers"][0]["vertex_color"] is False
    assert any("fairspline error:" in line for line in summary["log"])


def test_cancel_through_the_callback_stops_the_engine(meshlab2025, small_mesh, fake_python):
    python, pidfile = fake_python("hang")
    t0 = time.monotonic()
    rc, summary, err = run_host(
        meshlab2025,
        ["-i", small_mesh, "-f", "generate_scan_parameter_grid", "--cancel-after", "2"],
        FAIRSPLINE_PYTHON=python,
        timeout=120,
    )
    assert rc == 1 and "cancelled; the Python engine was stopped" in summary["error"], err
    assert time.monotonic() - t0 < 30
    assert process_gone(pidfile)
    assert [layer["id"] for layer in summary["layers"]] == [0]
    assert "fairspline: pretending to fit" in err  # the engine's progress reached the callback


@pytest.mark.parametrize(
    "mode,message",
    [
        ("crash", "the Python engine crashed"),
        ("garbage", "the Python engine's report is not valid"),
        ("raise", "RuntimeError: a Python error inside the engine"),
    ],
)
def test_engine_failures_are_filter_failures(meshlab2025, small_mesh, fake_python, mode, message):
    python, _ = fake_python(mode)
    rc, summary, err = run_host(
        meshlab2025, ["-i", small_mesh, "-f", "generate_scan_parameter_grid"], FAIRSPLINE_PYTHON=python, timeout=120
    )
    assert rc == 1 and message in summary["error"], err
    assert [layer["id"] for layer in summary["layers"]] == [0]

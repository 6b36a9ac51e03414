"""Real meshlabserver (Debian's MeshLab 2020.09) runs of the plugin: the example FilterScript, the same
mesh as the CLI, the log it writes, and every way the engine can fail (through a fake interpreter)."""

from __future__ import annotations

import os
import re
import time

import numpy as np
from conftest import (
    EXAMPLE_MLX,
    assert_clean_failure,
    load_ply,
    mesh_arrays,
    process_gone,
    run_meshlabserver,
    write_mlx,
)


def _fairspline_temp_files(tmpdir):
    """What the plugin left in its private temporary folder (TMPDIR of the meshlabserver run); Qt's
    own runtime-<user> fallback folder is not ours."""
    return {n for n in os.listdir(tmpdir) if n.startswith("fairspline")}


def _private_tmp(tmp_path):
    d = tmp_path / "tmpdir"
    d.mkdir()
    return d


def test_example_on_face000_gives_the_cli_mesh(meshlab, face000, cli_face000, tmp_path):
    out, tmpdir = tmp_path / "fair.ply", _private_tmp(tmp_path)
    mlx = write_mlx(tmp_path / "surface.mlx", tolerance=0.5)
    p = run_meshlabserver(
        ["-i", face000, "-o", out, "-m", "vc", "vq", "-s", mlx],
        TMPDIR=str(tmpdir),
        timeout=1200,
        FAIRSPLINE_TIMEOUT=900,
    )
    assert p.returncode == 0, p.stdout[-4000:]
    assert "fairspline: added layer 'fair_bspline_surface'" in p.stdout
    _, has_color, has_quality, q = load_ply(out)
    assert has_color and has_quality and np.isfinite(q).all() and np.ptp(q) > 0
    v, f = mesh_arrays(out)
    v_cli, f_cli = mesh_arrays(cli_face000)
    # MeshLab 2020.09 holds single-precision coordinates: the CLI's mesh rounded to float32, exactly
    np.testing.assert_array_equal(v, v_cli.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(f, f_cli)
    assert not _fairspline_temp_files(tmpdir)


def test_the_shipped_example_runs(meshlab, small_mesh, tmp_path):
    out = tmp_path / "fair.ply"
    p = run_meshlabserver(["-i", small_mesh, "-o", out, "-m", "vc", "vq", "-s", EXAMPLE_MLX])
    assert p.returncode == 0, p.stdout[-4000:]
    n, has_color, has_quality, _ = load_ply(out)
    assert n > 100 and has_color and has_quality


def test_camera_reaches_python_and_layers_come_back(meshlab, face000, tmp_path):
    """The plumbing end to end: layer -> PLY (with the range map's camera) -> Python -> PLY -> layer."""
    out = tmp_path / "grid.ply"
    p = run_meshlabserver(
        [
            "-i",
            face000,
            "-o",
            out,
            "-m",
            "vc",
            "vq",
            "-s",
            write_mlx(tmp_path / "grid.mlx", "generate_scan_parameter_grid"),
        ]
    )
    assert p.returncode == 0, p.stdout[-4000:]
    assert "fairspline: grid_strategy = camera" in p.stdout  # only the camera lattice gives this
    m = re.search(r"fairspline: added layer 'scan_parameter_grid' \((\d+) vertices", p.stdout)
    n, has_color, has_quality, q = load_ply(out)
    assert m and int(m.group(1)) == n and has_color and has_quality
    assert set(np.unique(q)) == {0.0, 1.0}


def test_progress_lines_are_separate_and_done_is_said_once(meshlab, small_mesh, tmp_path):
    p = run_meshlabserver(
        [
            "-i",
            small_mesh,
            "-o",
            tmp_path / "g.ply",
            "-s",
            write_mlx(tmp_path / "grid.mlx", "generate_scan_parameter_grid"),
        ]
    )
    assert p.returncode == 0, p.stdout[-4000:]
    lines = p.stdout.splitlines()
    assert "fairspline: writing the layer" in lines and "fairspline: reading the result" in lines
    assert lines.count("fairspline: done") == 1 and p.stdout.count("done") == 1
    glued = [line for line in lines if line.count("fairspline:") > 1]
    assert not glued, glued


def test_interpolate_mode_does_not_log_an_empty_tolerance(meshlab, small_mesh, tmp_path):
    p = run_meshlabserver(
        ["-i", small_mesh, "-o", tmp_path / "i.ply", "-s", write_mlx(tmp_path / "i.mlx", mode="interpolate")]
    )
    assert p.returncode == 0, p.stdout[-4000:]
    assert "fairspline: mode = interpolate" in p.stdout and "fairspline: rms_error = " in p.stdout
    assert "tolerance =" not in p.stdout and "{}" not in p.stdout


def test_bad_parameter_value(meshlab, small_mesh, tmp_path):
    mlx = write_mlx(tmp_path / "bad.mlx", alpha=-1.0)
    out = tmp_path / "never.ply"
    p = run_meshlabserver(["-i", small_mesh, "-o", out, "-s", mlx])
    assert_clean_failure(p, "parameter 'alpha' is -1.0; it must be at least 0.0")
    assert not out.exists()


def test_bad_enum_index(meshlab, small_mesh, tmp_path):
    mlx = write_mlx(tmp_path / "bad.mlx", grid="raw:9")
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", mlx])
    assert_clean_failure(p, "parameter 'grid' is choice 9; choose 0 to 4")


def test_unreadable_input(meshlab, tmp_path):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n" + os.urandom(200))
    p = run_meshlabserver(["-i", bad, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX])
    assert p.returncode != 0 and p.returncode > 0 and p.returncode not in (134, 139), p.stdout[-3000:]
    assert "Segmentation fault" not in p.stdout
    assert not (tmp_path / "never.ply").exists()


def test_python_crash_is_a_clean_failure(meshlab, small_mesh, tmp_path, fake_python):
    python, _ = fake_python("crash")
    tmpdir = _private_tmp(tmp_path)
    p = run_meshlabserver(
        ["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
        TMPDIR=str(tmpdir),
        FAIRSPLINE_PYTHON=python,
    )
    assert_clean_failure(p, "the Python engine crashed")
    assert not _fairspline_temp_files(tmpdir)


def test_python_exception_is_a_clean_failure(meshlab, small_mesh, tmp_path, fake_python):
    python, _ = fake_python("raise")
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX], FAIRSPLINE_PYTHON=python)
    assert_clean_failure(
        p, "the Python engine failed with exit code 1", "RuntimeError: a Python error inside the engine"
    )


def test_python_hang_is_cut_by_the_timeout(meshlab, small_mesh, tmp_path, fake_python):
    python, pidfile = fake_python("hang")
    tmpdir = _private_tmp(tmp_path)
    t0 = time.monotonic()
    p = run_meshlabserver(
        ["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
        TMPDIR=str(tmpdir),
        timeout=120,
        FAIRSPLINE_PYTHON=python,
        FAIRSPLINE_TIMEOUT=3,
    )
    elapsed = time.monotonic() - t0
    assert_clean_failure(p, "did not finish within 3 s and was stopped", "fairspline: pretending to fit")
    assert elapsed < 60
    assert process_gone(pidfile)
    assert not _fairspline_temp_files(tmpdir)


def test_garbage_report_is_a_clean_failure(meshlab, small_mesh, tmp_path, fake_python):
    python, _ = fake_python("garbage")
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX], FAIRSPLINE_PYTHON=python)
    assert_clean_failure(p, "the Python engine's report is not valid", "fairspline: garbage written")


def test_garbage_layer_is_a_clean_failure(meshlab, small_mesh, tmp_path, fake_python):
    python, _ = fake_python("garbage_ply")
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX], FAIRSPLINE_PYTHON=python)
    assert_clean_failure(p, "is not a readable PLY")


def test_missing_interpreter_is_a_clean_failure(meshlab, small_mesh, tmp_path):
    p = run_meshlabserver(
        ["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX], FAIRSPLINE_PYTHON="/nonexistent/python3"
    )
    assert_clean_failure(p, "cannot start the Python engine '/nonexistent/python3'")

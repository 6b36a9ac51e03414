"""Real meshlabserver runs of the bridge plugin: the example FilterScript, and every way it can fail.

The failure tests use the bridge's test-only hook FAIRSPLINE_BRIDGE_SELFTEST (crash, hang, garbage...)
and so do not need the numeric pipeline.  ``test_example_on_face000`` needs ``fairspline.app.pipeline``
and skips until it exists.
"""
from __future__ import annotations

import importlib.util
import os
import time

import numpy as np
import pytest

from conftest import (EXAMPLE_MLX, PLUGIN_PY, assert_clean_failure, load_ply, run_meshlabserver,
                      write_mlx)


def _pipeline_available():
    import sys

    sys.path.insert(0, str(PLUGIN_PY))
    try:
        return importlib.util.find_spec("fairspline.app.pipeline") is not None
    finally:
        sys.path.remove(str(PLUGIN_PY))


def _no_temporary_files_left(tmpdir):
    """What the plugin left in its private temporary folder (TMPDIR of the meshlabserver run); Qt's
    own runtime-<user> fallback folder is not ours."""
    return {n for n in os.listdir(tmpdir) if n.startswith("fairspline")}


@pytest.fixture
def tmp_snapshot(tmp_path):
    """A private TMPDIR for meshlabserver, so other processes' temporary files cannot interfere."""
    d = tmp_path / "tmpdir"
    d.mkdir()
    return d


@pytest.mark.skipif(not _pipeline_available(), reason="fairspline.app.pipeline (run_surface) has not landed yet")
def test_example_on_face000(meshlab, face000, tmp_path, tmp_snapshot):
    out = tmp_path / "fair.ply"
    p = run_meshlabserver(["-i", face000, "-o", out, "-m", "vc", "vq", "-s", EXAMPLE_MLX],
                          TMPDIR=str(tmp_snapshot), timeout=1200, FAIRSPLINE_TIMEOUT=900)
    assert p.returncode == 0, p.stdout[-4000:]
    assert "fairspline: added layer" in p.stdout
    n, has_color, has_quality, q = load_ply(out)
    assert n > 5000 and has_color and has_quality
    assert np.isfinite(q).all() and np.ptp(q) > 0
    assert not _no_temporary_files_left(tmp_snapshot)


def test_selftest_echo_round_trip(meshlab, face000, tmp_path, tmp_snapshot):
    """The plumbing end to end: layer -> PLY (with the camera) -> Python -> PLY -> new layer."""
    out = tmp_path / "echo.ply"
    p = run_meshlabserver(["-i", face000, "-o", out, "-m", "vc", "vq", "-s", EXAMPLE_MLX],
                          TMPDIR=str(tmp_snapshot), FAIRSPLINE_BRIDGE_SELFTEST="echo")
    assert p.returncode == 0, p.stdout[-4000:]
    assert "fairspline: added layer 'selftest echo' (85849 vertices, 166259 faces" in p.stdout
    assert "fairspline: camera = true" in p.stdout          # the range map's camera reached Python
    assert "fairspline: reading input.ply" in p.stdout      # PROGRESS lines relayed to CallBackPos
    n, has_color, has_quality, q = load_ply(out)
    assert (n, has_color, has_quality) == (85849, True, True)
    assert np.ptp(q) > 0
    assert not _no_temporary_files_left(tmp_snapshot)


def test_selftest_echo_small_mesh(meshlab, small_mesh, tmp_path):
    out = tmp_path / "echo.ply"
    p = run_meshlabserver(["-i", small_mesh, "-o", out, "-m", "vc", "vq", "-s", EXAMPLE_MLX],
                          FAIRSPLINE_BRIDGE_SELFTEST="echo")
    assert p.returncode == 0, p.stdout[-4000:]
    n, has_color, has_quality, q = load_ply(out)
    assert n == 144 and has_color and has_quality
    z = [0.1 * ((i - 5) ** 2 + (j - 5) ** 2) for j in range(12) for i in range(12)]
    assert np.allclose(q, z, atol=1e-5)  # the echo's quality is z, vertex order kept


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


def test_python_crash_is_a_clean_failure(meshlab, small_mesh, tmp_path, tmp_snapshot):
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
                          TMPDIR=str(tmp_snapshot), FAIRSPLINE_BRIDGE_SELFTEST="crash")
    assert_clean_failure(p, "the Python engine crashed")
    assert not _no_temporary_files_left(tmp_snapshot)


def test_python_exception_is_a_clean_failure(meshlab, small_mesh, tmp_path):
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
                          FAIRSPLINE_BRIDGE_SELFTEST="raise")
    assert_clean_failure(p, "RuntimeError: selftest: a Python error inside the engine")


def test_python_hang_is_cut_by_the_timeout(meshlab, small_mesh, tmp_path, tmp_snapshot):
    t0 = time.monotonic()
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
                          TMPDIR=str(tmp_snapshot), timeout=120, FAIRSPLINE_BRIDGE_SELFTEST="hang", FAIRSPLINE_TIMEOUT=3)
    elapsed = time.monotonic() - t0
    assert_clean_failure(p, "did not finish within 3 s and was stopped")
    assert elapsed < 60
    assert not _no_temporary_files_left(tmp_snapshot)


@pytest.mark.parametrize("mode,message", [
    ("garbage", "the Python engine's report is not valid"),
    ("garbage_ply", "is not a readable PLY"),
])
def test_garbage_output_is_a_clean_failure(meshlab, small_mesh, tmp_path, mode, message):
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
                          FAIRSPLINE_BRIDGE_SELFTEST=mode)
    assert_clean_failure(p, message)


def test_missing_interpreter_is_a_clean_failure(meshlab, small_mesh, tmp_path):
    p = run_meshlabserver(["-i", small_mesh, "-o", tmp_path / "never.ply", "-s", EXAMPLE_MLX],
                          FAIRSPLINE_PYTHON="/nonexistent/python3")
    assert_clean_failure(p, "cannot start the Python engine '/nonexistent/python3'")

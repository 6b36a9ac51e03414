"""``python -m fairspline.doors.bridge``: the protocol the C++ plugin relies on (no MeshLab needed)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import bridge_env, load_ply


def bridge(*args, **env):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.bridge", *map(str, args)],
        check=False,
        env=bridge_env(**env),
        capture_output=True,
        text=True,
        timeout=120,
    )


def error_line(p):
    lines = [l for l in p.stderr.splitlines() if l.startswith("ERROR ")]
    assert len(lines) == 1, p.stderr
    return lines[0]


def test_unreadable_input(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"not a mesh")
    p = bridge("surface", "--input", bad, "--output", tmp_path / "o.ply")
    assert p.returncode == 2
    assert "bad.ply" in error_line(p)  # fairspline.io (or pymeshlab) says what is wrong with it


def test_missing_input(tmp_path):
    p = bridge("surface", "--input", tmp_path / "nope.ply", "--output", tmp_path / "o.ply")
    assert p.returncode == 2 and "no such file" in error_line(p)


def test_bad_parameters(small_mesh, tmp_path):
    params = tmp_path / "p.json"
    params.write_text(json.dumps({"degree": 9}))
    p = bridge("surface", "--input", small_mesh, "--output", tmp_path / "o.ply", "--params", params)
    assert p.returncode == 2
    assert "parameter 'degree' is 9; it must be at most 5" in error_line(p)
    params.write_text(json.dumps({"no_such": 1}))
    p = bridge("surface", "--input", small_mesh, "--output", tmp_path / "o.ply", "--params", params)
    assert p.returncode == 2 and "unknown parameter(s) no_such" in error_line(p)
    params.write_text("{not json")
    p = bridge("surface", "--input", small_mesh, "--output", tmp_path / "o.ply", "--params", params)
    assert p.returncode == 2 and "cannot read the parameters" in error_line(p)


def test_unknown_filter(small_mesh, tmp_path):
    p = bridge("generate_nothing", "--input", small_mesh, "--output", tmp_path / "o.ply")
    assert p.returncode == 2 and "unknown filter" in error_line(p)


def test_run_writes_layers_report_and_progress(small_mesh, tmp_path):
    """The protocol the plugin reads: PROGRESS lines, the layers' PLYs and a report naming them."""
    out = tmp_path / "o.ply"
    p = bridge("grid", "--input", small_mesh, "--output", out, "--report", tmp_path / "r.json")
    assert p.returncode == 0, p.stderr
    prog = [l for l in p.stdout.splitlines() if l.startswith("PROGRESS ")]
    assert prog[0].startswith("PROGRESS 0 ") and prog[-1].startswith("PROGRESS 100")
    pct = [float(l.split()[1]) for l in prog]
    assert pct == sorted(pct) and 0 <= min(pct) and max(pct) <= 100
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["filter"] == "generate_scan_parameter_grid" and report["params"]["grid"] == "auto"
    (layer,) = report["layers"]
    assert layer["file"] == "o.ply"
    n, has_color, has_quality, q = load_ply(out)
    assert (n, has_color, has_quality) == (layer["vertices"], True, True)
    assert report["measures"]["measured_cells"] == 144 and set(np.unique(q)) <= {0.0, 1.0}


def test_write_ply_round_trip(tmp_path):
    from fairspline.doors.bridge import write_ply

    v = np.random.default_rng(0).normal(size=(50, 3))
    f = np.array([[0, 1, 2], [2, 3, 4]])
    e = np.array([[5, 6], [6, 7]])
    col = np.tile(np.array([[10, 20, 30, 255]], np.uint8), (50, 1))
    assert write_ply(
        tmp_path / "a.ply", {"vertices": v, "faces": f, "edges": e, "vertex_colors": col, "vertex_quality": v[:, 0]}
    ) == (50, 2, 2)
    pymeshlab = pytest.importorskip("pymeshlab")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(tmp_path / "a.ply"))
    m = ms.current_mesh()
    assert np.allclose(m.vertex_matrix(), v, atol=1e-6)
    assert np.allclose(m.vertex_scalar_array(), v[:, 0], atol=1e-6)
    assert np.allclose(m.vertex_color_matrix()[0], [10 / 255, 20 / 255, 30 / 255, 1], atol=1e-3)
    assert m.face_number() == 2


def test_write_ply_rejects_bad_layers(tmp_path):
    from fairspline.core.errors import FairsplineError
    from fairspline.doors.bridge import write_ply

    with pytest.raises(FairsplineError, match="indices into the 3 vertices"):
        write_ply(tmp_path / "a.ply", {"vertices": np.zeros((3, 3)), "faces": [[0, 1, 5]]})
    with pytest.raises(FairsplineError, match="must be a finite"):
        write_ply(tmp_path / "a.ply", {"vertices": [[0, 0, np.nan]]})

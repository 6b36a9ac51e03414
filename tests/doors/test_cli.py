# SPDX-License-Identifier: GPL-3.0-or-later
"""The fairspline CLI as a user runs it: a subprocess, real files."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest


def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_help_shows_units_and_defaults():
    r = cli("surface", "--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    from fairspline.app import catalogue as filters

    for p in filters.SURFACE.params:
        assert "--" + p.name.replace("_", "-") in text
    assert "[mesh units] (default: 0.0" in text and "(default: mean)" in text and "[MB]" in text


def test_surface_writes_mesh_png_report_spline(samples, tmp_path):
    src = samples["sheet"]["ply"]
    out, rep, png, spl = (tmp_path / n for n in ("fair.ply", "r.json", "fair.png", "fair.npz"))
    r = cli(
        "-q",
        "surface",
        src,
        "-o",
        out,
        "--report",
        rep,
        "--png",
        png,
        "--spline",
        spl,
        "--tolerance",
        "0.05",
        "--curvature",
        "gaussian",
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    m = report["measures"]
    assert m["rms_error"] <= 0.05 and m["curvature"] == "gaussian" and report["params"]["tolerance"] == 0.05
    assert png.stat().st_size > 10000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from fairspline import io

    surf = io.load_spline(spl)
    assert tuple(surf.segments) == tuple(m["segments"])
    mesh = io.read_scan(out)
    # the saved spline reproduces the written mesh: every vertex lies on it (nearest of a dense sampling)
    (u0, u1), (v0, v1) = surf.domain
    dense = surf(np.linspace(u0, u1, 400), np.linspace(v0, v1, 400)).reshape(-1, 3)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(dense).query(mesh["vertices"])
    assert d.max() < 0.2
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]  # no temporary files left


def test_curve_png_and_edges(samples, tmp_path):
    src = samples["profile"]["ply"]
    r = cli(
        "-q",
        "curve",
        src,
        "-o",
        tmp_path / "c.ply",
        "--png",
        tmp_path / "c.png",
        "--mode",
        "approximate",
        "--tolerance",
        "0.3",
        "--report",
        tmp_path / "c.json",
    )
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "c.json").read_text())["measures"]
    assert m["rms_error"] <= 0.3 and m["source"] in ("edges", "vertex_order")
    from fairspline import io

    c = io.read_scan(tmp_path / "c.ply")
    assert c["edges"] is not None and len(c["edges"]) == len(c["vertices"]) - 1
    assert (tmp_path / "c.png").stat().st_size > 10000


def test_grid_command(samples, tmp_path):
    r = cli("-q", "grid", samples["rangemap"]["path"], "-o", tmp_path / "g.ply")
    assert r.returncode == 0, r.stderr
    from fairspline import io

    g = io.read_scan(tmp_path / "g.ply")
    assert set(np.unique(g["vertex_properties"]["quality"])) <= {0.0, 1.0}


def test_existing_output_needs_overwrite_and_input_is_never_overwritten(samples, tmp_path):
    src = samples["sheet"]["ply"]
    out = tmp_path / "fair.ply"
    assert cli("-q", "surface", src, "-o", out, "--segments-u", "6", "--segments-v", "5").returncode == 0
    before = out.read_bytes()
    r = cli("-q", "surface", src, "-o", out, "--segments-u", "7", "--segments-v", "5")
    assert r.returncode == 2 and "already exists" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert out.read_bytes() == before
    assert cli("-q", "surface", src, "-o", out, "--segments-u", "7", "--segments-v", "5", "--overwrite").returncode == 0
    assert out.read_bytes() != before
    raw = open(src, "rb").read()
    link = tmp_path / "link.ply"
    os.symlink(src, link)
    for target in (src, link):
        r = cli("-q", "surface", src, "-o", target, "--overwrite")
        assert r.returncode == 2 and "input" in r.stderr and "Traceback" not in r.stderr
    assert open(src, "rb").read() == raw


@pytest.mark.parametrize(
    "args, needle",
    [
        (("surface", "nofile.ply", "-o", "x.ply"), "no such file"),
        (("surface", "{src}", "-o", "x.ply", "--tolerance", "-1"), "tolerance"),
        (("surface", "{src}", "-o", "x.ply", "--energy", "soap"), "invalid choice"),
        (("surface", "{src}", "-o", "x.ply", "--alpha", "abc"), "alpha"),
        (("surface", "{src}", "-o", "x.xyz"), "cannot write"),
        (("frobnicate",), "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line(samples, tmp_path, args, needle):
    args = [a.format(src=samples["sheet"]["ply"]) for a in args]
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0].lower() and "Traceback" not in r.stderr
    assert not os.path.exists(tmp_path / "x.ply")


def test_conversions_evaluate_like_ours():
    import fairspline as fs

    x = np.linspace(0, 1, 12)
    X, Y = np.meshgrid(x, x, indexing="ij")
    fit = fs.approximate_surface(np.dstack([X, Y, np.sin(3 * X) * Y]), segments=(5, 4))
    tm = fit.to_trimesh((9, 7))
    pvm = fit.to_pyvista((9, 7))
    (u0, u1), (v0, v1) = fit.surface.domain
    want = fit.surface(np.linspace(u0, u1, 9), np.linspace(v0, v1, 7)).reshape(-1, 3)
    np.testing.assert_allclose(tm.vertices, want)
    np.testing.assert_allclose(pvm.points, want)
    assert len(tm.faces) == 2 * 8 * 6 and pvm.n_cells == 2 * 8 * 6
    assert fs.load_spline is fs.io.load_spline

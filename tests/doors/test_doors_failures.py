# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 6 at the doors: bad input gets a clear error, and nothing is lost.

CLI (subprocesses): bad input or usage exits 2 with exactly one line on stderr and no traceback; an
internal failure exits 1 with one line; ``--debug`` shows the traceback; an input is never
overwritten (same file, symlink, hard link), an existing output (mesh, --report, --png, --spline,
extra layer files) only with ``--overwrite``; no temporary files are left after a failure.
pymeshlab door: after a failed call the MeshSet has the same layers, ids, current layer and vertices.
Batch: a scan that is not a grid is reported and skipped; the others are fitted.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from fairspline import FairsplineError, io
from fairspline.doors import cli


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", "-q", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


def _one_line_error(r, code=2, *words):
    assert r.returncode == code, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])
    return lines[0]


def _no_temp_files(folder):
    left = [f for f in os.listdir(folder) if ".tmp." in f]
    assert left == [], left


@pytest.fixture(scope="module")
def scan(tmp_path_factory, make_samples):
    d = tmp_path_factory.mktemp("door_scans")
    return make_samples.make_sheet(str(d), nu=24, nv=16)["ply"]


@pytest.fixture()
def work(tmp_path, scan):
    src = tmp_path / "scan.ply"
    src.write_bytes(open(scan, "rb").read())
    return tmp_path, src


# ----------------------------------------------------------------------------- CLI: bad input, usage


def test_cli_bad_input_and_usage_exit_2_with_one_line(work, bunny_path):
    d, src = work
    garbage = d / "garbage.ply"
    garbage.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n" + os.urandom(100)
    )
    cases = [
        (("surface", d / "missing.ply", "-o", d / "o.ply"), ["no such file"]),
        (("surface", garbage, "-o", d / "o.ply"), ["truncated"]),
        (("surface", src, "-o", d / "o.ply", "--tolerance", "-1"), ["tolerance"]),
        (("surface", src, "-o", d / "o.ply", "--grid", "nonsense"), ["grid"]),
        (("surface", src, "-o", d / "o.ply", "--grid", "plane", "--max-memory", "0.0001"), ["MB", "max_memory"]),
        (("surface", bunny_path, "-o", d / "o.ply"), ["grid=cylinder"]),
        (("surface", src), ["-o"]),
        (("nonsense-command",), ["invalid choice"]),
    ]
    for args, words in cases:
        _one_line_error(_cli(*args), 2, *words)
    assert not (d / "o.ply").exists()
    _no_temp_files(d)


def test_cli_debug_shows_the_traceback(work):
    d, src = work
    r = _cli("--debug", "surface", src, "-o", d / "o.ply", "--tolerance", "-1")
    assert r.returncode != 0 and "Traceback" in r.stderr and "FairsplineError" in r.stderr


def test_cli_internal_failure_exits_1_with_one_line(work, monkeypatch, capsys):
    d, src = work

    def boom(*a, **k):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr("fairspline.app.pipeline.run_surface", boom)
    assert cli.main(["-q", "surface", str(src), "-o", str(d / "o.ply")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "--debug" in err and "Traceback" not in err
    with pytest.raises(RuntimeError):
        cli.main(["-q", "--debug", "surface", str(src), "-o", str(d / "o.ply")])
    assert not (d / "o.ply").exists()


# ----------------------------------------------------------------------------- CLI: nothing is lost


@pytest.mark.parametrize("how", ["same", "symlink", "hardlink"])
def test_cli_never_overwrites_the_input(work, how):
    d, src = work
    before = src.read_bytes()
    out = src
    if how == "symlink":
        out = d / "link.ply"
        os.symlink(src, out)
    elif how == "hardlink":
        out = d / "hard.ply"
        os.link(src, out)
    _one_line_error(_cli("surface", src, "-o", out, "--overwrite"), 2, "input")
    assert src.read_bytes() == before
    # the other outputs may not be the input either
    _one_line_error(_cli("surface", src, "-o", d / "o.ply", "--report", out, "--overwrite"), 2)
    assert src.read_bytes() == before and not (d / "o.ply").exists()
    _no_temp_files(d)


@pytest.mark.parametrize("which", ["mesh", "report", "png", "spline", "extra layer"])
def test_cli_existing_outputs_need_overwrite(work, which):
    d, src = work
    names = {
        "mesh": "o.ply",
        "report": "r.json",
        "png": "p.png",
        "spline": "s.npz",
        "extra layer": "o_inserted_points.ply",
    }
    existing = d / names[which]
    existing.write_bytes(b"keep me")
    args = [
        "surface",
        src,
        "-o",
        d / "o.ply",
        "--grid",
        "plane",
        "--inserted-layer",
        "--report",
        d / "r.json",
        "--spline",
        d / "s.npz",
    ]
    if which == "png":
        args += ["--png", d / "p.png"]
    _one_line_error(_cli(*args), 2, "already exists", "overwrite")
    assert existing.read_bytes() == b"keep me"
    assert sorted(os.listdir(d)) == sorted({"scan.ply", names[which]})  # nothing else was written
    if which == "extra layer":  # and --overwrite replaces them all
        r = _cli(*args, "--overwrite")
        assert r.returncode == 0, r.stderr
        assert existing.read_bytes() != b"keep me"
        assert io.read_scan(d / "o.ply")["faces"] is not None and (d / "r.json").exists()
        _no_temp_files(d)


def test_cli_unwritable_output_folders(work):
    d, src = work
    afile = d / "afile"
    afile.write_text("x")
    for out in (afile / "o.ply", "/proc/fairspline_test/o.ply", d / "no" / "such" / "o.ply"):
        _one_line_error(_cli("surface", src, "-o", out), 2)
    _one_line_error(_cli("surface", src, "-o", d / "o.ply", "--report", afile / "r.json"), 2)
    assert sorted(os.listdir(d)) == ["afile", "scan.ply"]


def test_unwritable_folder_fails_clearly_at_write_time(tmp_path):
    """/proc is a folder that exists but takes no new files: the atomic write must say so."""
    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    with pytest.raises(FairsplineError, match="cannot write|writing failed"):
        io.write_mesh("/proc/self/fairspline_out.ply", np.eye(3), np.array([[0, 1, 2]]))


# ----------------------------------------------------------------------------- pymeshlab door


@pytest.fixture()
def meshset(scan):
    pymeshlab = pytest.importorskip("pymeshlab")
    import fairspline.meshlab  # noqa: F401  (adds the methods)

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(scan)
    return ms


def _state(ms):
    cur = ms.current_mesh_id()
    return ms.mesh_number(), cur, np.array(ms.current_mesh().vertex_matrix()).copy(), ms.current_mesh().face_number()


def _same(ms, before):
    n, cur, v, nf = _state(ms)
    assert (n, cur, nf) == (before[0], before[1], before[3])
    np.testing.assert_array_equal(v, before[2])


CALLS = [
    ("tolerance=-1", dict(tolerance=-1)),
    ("grid=nonsense", dict(grid="nonsense")),
    ("energy=nonsense", dict(energy="nonsense")),
    ("curvature=nonsense", dict(curvature="nonsense")),
    ("alpha=beta=0", dict(grid="plane", alpha=0, beta=0)),
    ("tiny max_memory", dict(grid="plane", max_memory=1e-4)),
    ("too many segments", dict(grid="plane", segments_u=100000, segments_v=100000)),
    ("unknown keyword", dict(nonsense=1)),
    ("grid=camera without faces", dict(grid="camera")),
]


@pytest.mark.parametrize("case", CALLS, ids=[c[0] for c in CALLS])
def test_pymeshlab_failure_leaves_the_meshset_unchanged(meshset, case):
    before = _state(meshset)
    with pytest.raises(FairsplineError):
        meshset.generate_fair_bspline_surface(**case[1])
    _same(meshset, before)


def test_pymeshlab_on_a_closed_mesh(meshset, bunny_path):
    meshset.load_new_mesh(bunny_path)
    before = _state(meshset)
    assert before[0] == 2 and before[1] == 1
    with pytest.raises(FairsplineError, match="grid=cylinder"):
        meshset.generate_fair_bspline_surface()
    _same(meshset, before)
    with pytest.raises(FairsplineError):
        meshset.generate_scan_parameter_grid(grid="camera")
    _same(meshset, before)


def test_pymeshlab_empty_meshset():
    pymeshlab = pytest.importorskip("pymeshlab")
    import fairspline.meshlab  # noqa: F401

    ms = pymeshlab.MeshSet()
    with pytest.raises(FairsplineError, match="load one first"):
        ms.generate_fair_bspline_surface()
    assert ms.mesh_number() == 0


@pytest.fixture()
def python_door():
    """The Python door: it adds layers with MeshSet.add_mesh (the native plugin adds them in C++, all or
    nothing), which the next test makes fail."""
    import fairspline.meshlab as fm

    fm.install("python")
    yield
    fm.install()


def test_pymeshlab_failure_while_adding_layers_rolls_back(meshset, monkeypatch, python_door):
    import pymeshlab

    before = _state(meshset)
    real = pymeshlab.MeshSet.add_mesh
    calls = []

    def flaky(self, *a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("simulated failure adding the second layer")
        return real(self, *a, **k)

    monkeypatch.setattr(pymeshlab.MeshSet, "add_mesh", flaky)
    with pytest.raises(RuntimeError):
        meshset.generate_fair_bspline_surface(grid="plane", inserted_layer=True)
    monkeypatch.undo()
    _same(meshset, before)
    out = meshset.generate_fair_bspline_surface(grid="plane")  # and it still works afterwards
    assert meshset.mesh_number() == before[0] + 1 and np.isfinite(out["rms_error"])


# ----------------------------------------------------------------------------- batch


def test_batch_reports_and_skips_a_scan_that_is_not_a_grid(work, bunny_path):
    batch = pytest.importorskip("fairspline.doors.batch")
    d, src = work
    bunny = d / "bunny.obj"
    bunny.write_bytes(open(bunny_path, "rb").read())
    records = batch.run([str(src), str(bunny)], str(d / "out"), params={"grid": "auto"}, workers=1, progress=False)
    by = {os.path.basename(r["input"]): r for r in records}
    assert by["scan.ply"]["status"] == "ok" and os.path.exists(by["scan.ply"]["output"])
    assert by["bunny.obj"]["status"] == "failed"
    err = by["bunny.obj"]["error"]
    assert "\n" not in err and "grid=cylinder" in err and "Traceback" not in err
    _no_temp_files(d / "out")

# SPDX-License-Identifier: GPL-3.0-or-later
"""Bad CAD outputs: an unknown extension, the [cad] extra missing, an output that is the input, an existing
file; each a clear error with nothing written (the io/output.py policy), and the trims of synthetic footprints."""

import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

import fairspline as fs
from fairspline import FairsplineError
from fairspline.app import catalogue as filters

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HIDE = "import sys; sys.modules['OCP'] = sys.modules['OCP.BRepCheck'] = sys.modules['rhino3dm'] = None; "


def cli(*args, hide=False, cwd=None):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "plugin"))
    code = (HIDE if hide else "") + "import sys; from fairspline.doors.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=600
    )


@pytest.fixture(scope="module")
def sheet_fit(samples):
    scan = fs.io.read_scan(samples["sheet"]["ply"])
    from fairspline.app.pipeline import run_surface

    return run_surface(scan, tolerance=0.05)


def _digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def test_catalogue_formats_are_the_writers():
    from fairspline.io import cad

    assert filters.CAD_EXTENSIONS == tuple(cad.CAD_FORMATS)
    assert filters.CAD_UNITS == tuple(cad.CAD_UNITS)
    for filt in (filters.SURFACE, filters.CURVE):
        p = filt.param("cad")
        assert p.type == "path" and p.multiple and p.formats == filters.CAD_EXTENSIONS and p.default == ""
        assert p.check("") == () and p.check(["a.STEP", "b.3dm"]) == ("a.STEP", "b.3dm")
        with pytest.raises(FairsplineError, match=r"\.dwg.*\.step"):
            p.check("a.dwg")


@pytest.mark.parametrize("name", ["fair.dwg", "fair", "fair.step.txt"])
def test_unknown_extension_cli(samples, tmp_path, name):
    r = cli("surface", samples["sheet"]["ply"], "-o", tmp_path / "fair.ply", "--cad", tmp_path / name)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert ".step" in r.stderr and ".3dm" in r.stderr
    assert os.listdir(tmp_path) == []  # not even the mesh: checked before any work


def test_unknown_extension_api(sheet_fit, tmp_path):
    fit = sheet_fit["fit"]
    with pytest.raises(FairsplineError, match=r"\.dwg.*use one of \.step, \.stp, \.iges, \.igs, \.3dm"):
        fs.write_cad(tmp_path / "x.dwg", fit)
    with pytest.raises(FairsplineError, match="units='furlong'"):
        fs.write_cad(tmp_path / "x.step", fit, units="furlong")
    assert os.listdir(tmp_path) == []


def test_extra_missing_cli(samples, tmp_path):
    """With OCP and rhino3dm hidden (import fails), --cad says which extra to install and writes nothing."""
    for name in ("fair.step", "fair.3dm", "fair.igs"):
        r = cli("surface", samples["sheet"]["ply"], "-o", tmp_path / "fair.ply", "--cad", tmp_path / name, hide=True)
        assert r.returncode == 2, r.stderr
        assert "pip install fairspline[cad]" in r.stderr and r.stderr.count("\n") == 1
        assert os.listdir(tmp_path) == []
    # without --cad the surface filter does not need the extra
    r = cli("-q", "surface", samples["sheet"]["ply"], "-o", tmp_path / "fair.ply", hide=True)
    assert r.returncode == 0, r.stderr and os.listdir(tmp_path) == ["fair.ply"]


def test_extra_missing_api(sheet_fit, tmp_path, monkeypatch):
    for mod in ("OCP", "OCP.BRepCheck", "rhino3dm"):
        monkeypatch.setitem(sys.modules, mod, None)  # hidden: importing it raises ImportError
    fit = sheet_fit["fit"]
    for name in ("x.step", "x.igs", "x.3dm"):
        with pytest.raises(FairsplineError, match=r"pip install fairspline\[cad\]"):
            fs.write_cad(tmp_path / name, fit)
    with pytest.raises(FairsplineError, match=r"pip install fairspline\[cad\]"):
        fs.write_cad(tmp_path / "c.3dm", fs.interpolate_curve([[0, 0], [1, 1], [2, 0]]))
    assert os.listdir(tmp_path) == []


def test_output_equal_to_the_input(samples, tmp_path):
    """A CAD output that is the input scan (through a link) is refused before any work; the scan is untouched."""
    pytest.importorskip("OCP")
    src = tmp_path / "scan.ply"
    src.write_bytes(open(samples["sheet"]["ply"], "rb").read())
    before = _digest(src)
    (tmp_path / "scan.step").symlink_to(src)
    r = cli("surface", src, "-o", tmp_path / "fair.ply", "--cad", tmp_path / "scan.step", "--overwrite")
    assert r.returncode == 2 and "input" in r.stderr and r.stderr.count("\n") == 1
    assert _digest(src) == before and sorted(os.listdir(tmp_path)) == ["scan.ply", "scan.step"]
    from fairspline.io.cad import write_surface_cad

    with pytest.raises(FairsplineError, match="refusing to overwrite the input"):
        write_surface_cad(tmp_path / "scan.step", _plane(), input_paths=[src], overwrite=True)
    assert _digest(src) == before


def _plane(n=6):
    u, v = np.meshgrid(np.arange(n + 3.0), np.arange(n + 3.0), indexing="ij")
    return fs.UniformBSplineSurface(np.stack([u, v, 0.1 * u * v], -1), (3, 3))


def test_existing_output_needs_overwrite(sheet_fit, tmp_path):
    pytest.importorskip("OCP")
    pytest.importorskip("rhino3dm")
    fit = sheet_fit["fit"]
    out = tmp_path / "x.step"
    out.write_text("keep me")
    with pytest.raises(FairsplineError, match="already exists"):
        fs.write_cad([tmp_path / "new.3dm", out], fit)  # every path checked before the first is written
    assert out.read_text() == "keep me" and sorted(os.listdir(tmp_path)) == ["x.step"]
    fs.write_cad(out, fit, overwrite=True)
    assert out.read_text().startswith("ISO-10303-21;")
    assert sorted(os.listdir(tmp_path)) == ["x.step"]  # no temporary file left


def test_batch_refuses_one_cad_file_for_many_scans(samples, tmp_path):
    from fairspline.doors import batch

    with pytest.raises(FairsplineError, match="batch fits many scans"):
        batch.run([samples["sheet"]["ply"]], tmp_path / "out", params={"cad": str(tmp_path / "x.step")})
    assert not (tmp_path / "out").exists()


# --- trims of known footprints ----------------------------------------------------------------------------


def _states(shape, points):
    from OCP.BRepClass import BRepClass_FaceClassifier
    from OCP.gp import gp_Pnt2d

    from fairspline.io import cad

    out = []
    for u, v in points:
        states = {
            BRepClass_FaceClassifier(f, gp_Pnt2d(float(u), float(v)), 1e-9).State().name
            for f in cad.sub_shapes(shape, "face")
        }
        out.append("IN" if "TopAbs_IN" in states else "OUT")
    return out


def test_footprint_with_a_hole_and_two_pieces(tmp_path):
    """A ring (outer loop and a hole) and a separate square: two valid faces, the hole and the gap cut out."""
    pytest.importorskip("OCP")
    rhino3dm = pytest.importorskip("rhino3dm")
    from OCP.BRepCheck import BRepCheck_Analyzer

    from fairspline.io import cad

    n = 60
    surf = _plane(n - 1)  # 59 segments: grid cell k sits at parameter k
    params = (np.arange(n, dtype=float), np.arange(n, dtype=float))
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ring = (np.hypot(i - 20, j - 20) <= 15) & (np.hypot(i - 20, j - 20) > 6)
    square = (i >= 45) & (i <= 55) & (j >= 10) & (j <= 50)
    fp = ring | square
    loops = cad.trim_loops(fp, params)
    assert [len(f) for f in loops] == [2, 1]  # the ring first (more cells), its outer loop then its hole
    for face in loops:
        for k, c in enumerate(face):
            xy = c(np.linspace(0, c.segments, 2000))
            area = 0.5 * np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1])
            assert (area > 0) == (k == 0)  # outer counter-clockwise, holes clockwise in (u, v)
            assert np.linalg.norm(xy[0] - xy[-1]) < 1e-12  # closed
    out = cad.write_surface_cad([tmp_path / "r.step", tmp_path / "r.3dm"], surf, footprint=fp, parameters=params)
    shape = cad.read_cad(out[0])
    assert BRepCheck_Analyzer(shape).IsValid() and len(cad.sub_shapes(shape, "face")) == 2
    probes = [(20, 20), (20, 30), (20, 10), (50, 30), (40, 30), (58, 58), (50, 5)]
    assert _states(shape, probes) == ["OUT", "IN", "IN", "IN", "OUT", "OUT", "OUT"]
    model = cad.read_cad(out[1])
    trims = sorted(
        o.Attributes.GetUserString("fairspline.trim")
        for o in model.Objects
        if o.Attributes.GetUserString("fairspline.trim")
    )
    assert trims == ["face 0 inner loop 1", "face 0 outer loop 0", "face 1 outer loop 0"]
    assert sum(isinstance(o.Geometry, rhino3dm.NurbsSurface) for o in model.Objects) == 1


def test_trim_curve_follows_a_disc():
    """The fair closed curve around a disc of cells stays within a cell of the disc's edge."""
    from fairspline.io import cad

    n = 80
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    fp = np.hypot(i - 40, j - 40) <= 30
    (curves,) = cad.trim_loops(fp, (np.arange(n, dtype=float), np.arange(n, dtype=float)))
    (c,) = curves
    r = np.hypot(*(c(np.linspace(0, c.segments, 5000)) - 40).T)
    assert np.all(np.abs(r - 30.5) < 1.0)  # the cells' outer edges are at radius ~30.5
    k = c.curvature(np.linspace(0, c.segments, 5000))["curvature"]
    assert np.all(k > 0)  # convex: no wiggle from the staircase of cells

# SPDX-License-Identifier: GPL-3.0-or-later
"""The fair curve leaves for CAD: one B-spline edge (STEP, IGES) or a NurbsCurve (3dm), read back with the real
OpenCASCADE and rhino3dm, equal to fairspline's curve."""

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("OCP", reason="needs the [cad] extra (pip install fairspline[cad])")
rhino3dm = pytest.importorskip("rhino3dm", reason="needs the [cad] extra (pip install fairspline[cad])")

from OCP.BRep import BRep_Tool  # noqa: E402
from OCP.BRepCheck import BRepCheck_Analyzer  # noqa: E402

import fairspline as fs  # noqa: E402
from fairspline.io import cad  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _helix(n=80, seed=0):
    t = np.linspace(0, 4 * np.pi, n)
    rng = np.random.default_rng(seed)
    return np.c_[30 * np.cos(t), 30 * np.sin(t), 5 * t] + rng.normal(0, 0.05, (n, 3))


def _occ_curve(path, units="mm"):
    shape = cad.read_cad(path, units=units)
    assert BRepCheck_Analyzer(shape).IsValid()
    edges = cad.sub_shapes(shape, "edge")
    assert len(edges) == 1
    c = BRep_Tool.Curve_s(edges[0], 0.0, 0.0)
    c = c[0] if isinstance(c, tuple) else c
    assert c.DynamicType().Name() == "Geom_BSplineCurve"
    return c, BRep_Tool.Range_s(edges[0])


def _rhino_curve(path):
    model = cad.read_cad(path)
    curves = [o.Geometry for o in model.Objects]
    assert len(curves) == 1 and isinstance(curves[0], rhino3dm.NurbsCurve)
    return curves[0], model


@pytest.mark.parametrize("mode", ["interpolate", "approximate"])
def test_curve_round_trip(tmp_path, mode):
    pts = _helix()
    fit = fs.interpolate_curve(pts) if mode == "interpolate" else fs.approximate_curve(pts, tolerance=0.2)
    paths = [tmp_path / f"c.{e}" for e in ("step", "iges", "3dm")]
    assert fs.write_cad(paths, fit, tolerance=0.2) == [str(p) for p in paths]
    curve, L, p = fit.curve, fit.segments, fit.curve.degree
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    t = np.random.default_rng(3).uniform(0, L, 200)
    step = paths[0].read_text()
    entity = step[step.index("B_SPLINE_CURVE_WITH_KNOTS") :]
    entity = "".join(entity[: entity.index(";")].split())
    assert "),(" + ",".join(f"{k:.0f}." for k in np.arange(-p, L + p + 1)) + ")," in entity  # the knots, unclamped
    for path in paths[:2]:
        c, rng = _occ_curve(path)
        assert rng == (0.0, float(L)) and c.Degree() == p and not c.IsRational()
        # the files hold the curve itself, bounded to [0, L] (a STEP trimmed_curve, an IGES 126 with its own
        # range); OpenCASCADE's readers hand back that piece clamped: the same knots inside [0, L], the same curve
        knots = [c.Knot(i) for i in range(1, c.NbKnots() + 1)]
        assert [k for k in knots if 0 <= k <= L] == list(np.arange(0, L + 1.0))
        occ = np.array([[q.X(), q.Y(), q.Z()] for q in (c.Value(float(x)) for x in t)])
        np.testing.assert_allclose(occ, curve(t), rtol=0, atol=1e-9 * diag)
    c, model = _rhino_curve(paths[2])
    assert c.Order == p + 1 and (c.Domain.T0, c.Domain.T1) == (0.0, float(L))
    rh = np.array([[q.X, q.Y, q.Z] for q in (c.PointAt(float(x)) for x in t)])
    np.testing.assert_allclose(rh, curve(t), rtol=0, atol=1e-9 * diag)
    assert f"rms {fit.rms_error:.6g} mm" in model.ApplicationDetails


def test_planar_curve_gets_z_zero(tmp_path):
    fit = fs.interpolate_curve([[0, 0], [2, 0.5], [3, 6.5], [4, 7.6], [6, 8]])
    fs.write_cad(tmp_path / "p.stp", fit)
    c, _ = _occ_curve(tmp_path / "p.stp")
    t = np.linspace(0, fit.segments, 50)
    occ = np.array([[q.X(), q.Y(), q.Z()] for q in (c.Value(float(x)) for x in t)])
    np.testing.assert_allclose(occ, np.c_[fit.curve(t), np.zeros(len(t))], rtol=0, atol=1e-9)


def test_cli_curve_cad_matches_the_written_polyline(samples, tmp_path):
    """``fairspline curve --cad`` writes the same curve as the edge layer it writes (sampled at t = k / samples)."""
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "plugin"))
    out, step, m3 = tmp_path / "c.ply", tmp_path / "c.step", tmp_path / "c.3dm"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "fairspline.doors.cli",
            "-q",
            "curve",
            samples["profile"]["ply"],
            "-o",
            out,
            "--mode",
            "approximate",
            "--tolerance",
            "0.3",
            "--samples",
            "8",
            "--cad",
            step,
            "--cad",
            m3,
            "--cad-units",
            "cm",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    verts = fs.io.read_scan(out)["vertices"]
    c, (t0, t1) = _occ_curve(step, units="cm")  # read in the file's unit: the coordinates as they were written
    L = int(round(t1))
    t = np.linspace(0, L, 8 * L + 1)
    assert len(t) == len(verts)
    occ = np.array([[q.X(), q.Y(), q.Z()] for q in (c.Value(float(x)) for x in t)])
    np.testing.assert_allclose(occ, verts, rtol=0, atol=1e-6)  # the PLY holds float32 coordinates
    assert "SI_UNIT(.CENTI.,.METRE.)" in step.read_text().replace(" ", "")
    rc, model = _rhino_curve(m3)
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Centimeters and "units cm" in model.ApplicationDetails
    np.testing.assert_allclose([[q.X, q.Y, q.Z] for q in (rc.PointAt(float(x)) for x in t)], verts, rtol=0, atol=1e-6)

# SPDX-License-Identifier: GPL-3.0-or-later
"""face000's fair surface leaves for CAD: STEP, IGES and 3dm written by ``fairspline surface --cad`` and read back
with the real OpenCASCADE (cadquery-ocp) and rhino3dm, against the saved ``.npz`` spline and the mesh."""

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("OCP", reason="needs the [cad] extra (pip install fairspline[cad])")
pytest.importorskip("rhino3dm", reason="needs the [cad] extra (pip install fairspline[cad])")

from OCP.BRep import BRep_Tool  # noqa: E402
from OCP.BRepCheck import BRepCheck_Analyzer  # noqa: E402
from OCP.BRepClass import BRepClass_FaceClassifier  # noqa: E402
from OCP.BRepGProp import BRepGProp  # noqa: E402
from OCP.gp import gp_Pnt2d  # noqa: E402
from OCP.GProp import GProp_GProps  # noqa: E402
from OCP.TopAbs import TopAbs_IN, TopAbs_OUT  # noqa: E402

from fairspline import io  # noqa: E402
from fairspline.io import cad  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def written(face000_path, tmp_path_factory):
    """``fairspline surface face000.ply --cad f.step --cad f.igs --cad f.3dm --spline f.npz``, as a user runs it."""
    d = tmp_path_factory.mktemp("cad_face000")
    paths = {k: d / f"face000.{k}" for k in ("step", "igs", "3dm")}
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "plugin"))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "fairspline.doors.cli",
            "-q",
            "surface",
            face000_path,
            "-o",
            d / "fair.ply",
            "--tolerance",
            "0.5",
            # one sheet: the CAD trim follows the footprint's cells, which drop a shadow's cells but not
            # a step between two measured neighbours, so the trimmed mesh has steps the face does not
            "--steps",
            "bridge",
            "--spline",
            d / "fair.npz",
            "--report",
            d / "report.json",
            *sum((["--cad", p] for p in paths.values()), []),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""  # OpenCASCADE's translator statistics are not printed
    import json

    report = json.loads((d / "report.json").read_text())
    surf = io.load_spline(d / "fair.npz")
    mesh = io.read_scan(d / "fair.ply")
    return {"paths": paths, "surface": surf, "mesh": mesh, "report": report, "dir": d}


def _diag(written):
    v = written["mesh"]["vertices"]
    return float(np.linalg.norm(v.max(0) - v.min(0)))


def _random_uv(surface, n=200, seed=0):
    (u0, u1), (v0, v1) = surface.domain
    rng = np.random.default_rng(seed)
    return rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)


def _only_face(shape):
    faces = cad.sub_shapes(shape, "face")
    assert len(faces) == 1
    return faces[0]


@pytest.mark.parametrize("ext", ["step", "igs"])
def test_occ_reads_one_valid_bspline_face_equal_to_the_npz(written, ext):
    shape = cad.read_cad(written["paths"][ext])
    assert BRepCheck_Analyzer(shape).IsValid()
    face = _only_face(shape)
    geom = BRep_Tool.Surface_s(face)
    assert geom.DynamicType().Name() == "Geom_BSplineSurface"
    surf = written["surface"]
    (Lu, Lv), (pu, pv) = surf.segments, surf.degree
    # the same degree, knots (uniform, unclamped, each once) and control points
    assert (geom.UDegree(), geom.VDegree()) == (pu, pv)
    assert not geom.IsURational() and not geom.IsVRational()
    assert [geom.UKnot(i) for i in range(1, geom.NbUKnots() + 1)] == list(np.arange(-pu, Lu + pu + 1.0))
    assert [geom.VKnot(i) for i in range(1, geom.NbVKnots() + 1)] == list(np.arange(-pv, Lv + pv + 1.0))
    assert {geom.UMultiplicity(i) for i in range(1, geom.NbUKnots() + 1)} == {1}
    assert geom.Bounds() == (0.0, float(Lu), 0.0, float(Lv))
    C = surf.coefficients
    poles = np.array(
        [
            [
                [geom.Pole(i + 1, j + 1).X(), geom.Pole(i + 1, j + 1).Y(), geom.Pole(i + 1, j + 1).Z()]
                for j in range(C.shape[1])
            ]
            for i in range(C.shape[0])
        ]
    )
    np.testing.assert_allclose(poles, C, rtol=0, atol=1e-9 * _diag(written))
    # and OpenCASCADE's own evaluation at random (u, v) is fairspline's
    u, v = _random_uv(surf)
    occ = np.array([[p.X(), p.Y(), p.Z()] for p in (geom.Value(float(a), float(b)) for a, b in zip(u, v))])
    np.testing.assert_allclose(occ, surf.ev(u, v), rtol=0, atol=1e-9 * _diag(written))


@pytest.mark.parametrize("ext", ["step", "igs"])
def test_trimmed_area_matches_the_mesh(written, ext):
    face = _only_face(cad.read_cad(written["paths"][ext]))
    g = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, g, 1e-4)  # adaptive integration over the trimmed face
    v, f = written["mesh"]["vertices"], written["mesh"]["faces"]
    mesh_area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    untrimmed = GProp_GProps()
    BRepGProp.SurfaceProperties_s(cad.trimmed_faces(written["surface"]), untrimmed, 1e-4)
    assert abs(g.Mass() / mesh_area - 1) < 0.03
    assert g.Mass() < 0.8 * untrimmed.Mass()  # really trimmed: face000's footprint is ~2/3 of the grid


def test_trim_keeps_the_footprint_and_cuts_the_rest(written, face000_path):
    """Footprint cells 2+ cells inside are IN the STEP face read back; cells 2+ cells outside are OUT."""
    from scipy import ndimage

    from fairspline.app.pipeline import run_surface

    r = run_surface(io.read_scan(face000_path), tolerance=0.5, steps="bridge")
    assert r["fit"].segments == tuple(written["surface"].segments)
    fp, (pu, pv) = r["footprint"], r["fit"].parameters
    face = _only_face(cad.read_cad(written["paths"]["step"]))
    inside = ndimage.distance_transform_edt(fp) >= 2.5
    outside = ndimage.distance_transform_edt(~fp) >= 2.5
    rng = np.random.default_rng(1)
    for cells, state in ((inside, TopAbs_IN), (outside, TopAbs_OUT)):
        ij = np.argwhere(cells)
        assert len(ij) > 100
        for i, j in ij[rng.choice(len(ij), 150, replace=False)]:
            assert BRepClass_FaceClassifier(face, gp_Pnt2d(float(pu[i]), float(pv[j])), 1e-9).State() == state


def test_edges_are_the_images_of_the_uv_trim_curves(written):
    face = _only_face(cad.read_cad(written["paths"]["step"]))
    surf = written["surface"]
    edges = cad.sub_shapes(face, "edge")
    assert len(edges) == 1  # face000's footprint: one outer loop, no hole
    for e in edges:
        c3 = BRep_Tool.Curve_s(e, 0.0, 0.0)
        c3 = c3[0] if isinstance(c3, tuple) else c3
        c2 = BRep_Tool.CurveOnSurface_s(e, face, 0.0, 0.0)
        c2 = c2[0] if isinstance(c2, tuple) else c2
        t0, t1 = BRep_Tool.Range_s(e)
        ts = np.linspace(t0, t1, 400)
        uv = np.array([[p.X(), p.Y()] for p in (c2.Value(float(t)) for t in ts)])
        xyz = np.array([[p.X(), p.Y(), p.Z()] for p in (c3.Value(float(t)) for t in ts)])
        (u0, u1), (v0, v1) = surf.domain
        assert uv[:, 0].min() >= u0 - 1e-9 and uv[:, 0].max() <= u1 + 1e-9
        assert uv[:, 1].min() >= v0 - 1e-9 and uv[:, 1].max() <= v1 + 1e-9
        # within 1e-8 of the size (OpenCASCADE's default approximation was 0.017 mm off, 6e-5 of it)
        np.testing.assert_allclose(xyz, surf.ev(uv[:, 0], uv[:, 1]), rtol=0, atol=2e-8 * _diag(written))
        assert np.linalg.norm(xyz[0] - xyz[-1]) < 1e-6  # a closed loop


def test_rhino_reads_the_exact_surface_and_its_trim_curves(written):
    model = cad.read_cad(written["paths"]["3dm"])
    import rhino3dm

    objs = list(model.Objects)
    surfaces = [o.Geometry for o in objs if isinstance(o.Geometry, rhino3dm.NurbsSurface)]
    assert len(surfaces) == 1
    s, surf = surfaces[0], written["surface"]
    (Lu, Lv), (pu, pv) = surf.segments, surf.degree
    assert (s.OrderU, s.OrderV) == (pu + 1, pv + 1) and not s.IsRational
    assert (s.Domain(0).T0, s.Domain(0).T1, s.Domain(1).T0, s.Domain(1).T1) == (0.0, Lu, 0.0, Lv)
    assert list(s.KnotsU.ToList()) == list(np.arange(-pu + 1, Lu + pu, dtype=float))
    u, v = _random_uv(surf, seed=2)
    rh = np.array([[p.X, p.Y, p.Z] for p in (s.PointAt(float(a), float(b)) for a, b in zip(u, v))])
    np.testing.assert_allclose(rh, surf.ev(u, v), rtol=0, atol=1e-9 * _diag(written))
    # the trim: a 2-D (u, v) curve on a hidden layer, and its 3-D image (the STEP edge) on a visible one
    layers = {layer.Index: layer for layer in model.Layers}
    uv = [o for o in objs if o.Attributes.GetUserString("fairspline.trim")]
    edges = [o for o in objs if layers[o.Attributes.LayerIndex].Name == "trim edges"]
    assert len(uv) == 1 and len(edges) == 1
    assert uv[0].Attributes.GetUserString("fairspline.trim") == "face 0 outer loop 0"
    assert not layers[uv[0].Attributes.LayerIndex].Visible and layers[edges[0].Attributes.LayerIndex].Visible
    c2, c3 = uv[0].Geometry, edges[0].Geometry
    assert c2.Dimension == 2 and c2.IsClosed and c3.IsClosed
    t = np.linspace(c2.Domain.T0, c2.Domain.T1, 300)
    p2 = np.array([[q.X, q.Y] for q in (c2.PointAt(float(x)) for x in t)])
    p3 = np.array([[q.X, q.Y, q.Z] for q in (c3.PointAt(float(x)) for x in t)])
    np.testing.assert_allclose(p3, surf.ev(p2[:, 0], p2[:, 1]), rtol=0, atol=1e-3)


def test_units_and_metadata(written):
    rep = written["report"]
    rms = rep["measures"]["rms_error"]
    assert rep["measures"]["cad"] == [str(p) for p in written["paths"].values()]
    step = written["paths"]["step"].read_text()
    header = step[: step.index("ENDSEC;")]
    flat = " ".join(header.replace("'\n'", "").split())
    from fairspline import __version__

    for text in (f"fairspline {__version__}", "tolerance 0.5 mm", f"rms {rms:.6g} mm", "units mm"):
        assert text in flat
    assert "SI_UNIT(.MILLI.,.METRE.)" in step.replace(" ", "")
    igs = written["paths"]["igs"].read_text().splitlines()
    start = "".join(line[:72] for line in igs if line[72:73] == "S")
    assert f"fairspline {__version__}" in start and "tolerance 0.5 mm" in start
    glob = "".join(line[:72] for line in igs if line[72:73] == "G")
    assert ",2,2HMM," in glob  # IGES unit flag 2: millimetres
    import rhino3dm

    model = cad.read_cad(written["paths"]["3dm"])
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Millimeters
    assert "tolerance 0.5 mm" in model.ApplicationDetails
    obj = next(o for o in model.Objects if isinstance(o.Geometry, rhino3dm.NurbsSurface))
    assert float(obj.Attributes.GetUserString("fairspline.rms_error")) == pytest.approx(rms, rel=1e-12)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The CAD writers' OpenCASCADE side (``cadquery-ocp``): the spline as ``Geom_BSplineSurface`` and
``Geom_BSplineCurve``, the trimmed faces checked by ``BRepCheck_Analyzer``, STEP and IGES written and
read.  The shared entry, the formats and the units are :mod:`fairspline.io.cad`'s; every OCP import is
inside the function that needs it, so importing this module needs no OCP.
"""

from __future__ import annotations

import os

import numpy as np

from ..core.errors import FairsplineError

__all__ = [
    "curve_edge",
    "curve_to_occ",
    "occ_triangulation",
    "read_occ",
    "sub_shapes",
    "surface_to_occ",
    "trimmed_faces",
]


def _occ_array(kind):
    """OpenCASCADE's array classes: ``OCP.collections`` from OCCT 8, ``TColgp``/``TColStd`` before."""
    try:
        from OCP import collections as c

        return {
            "pnt2": c.Array2_gp_Pnt,
            "pnt": c.Array1_gp_Pnt,
            "pnt2d": c.Array1_gp_Pnt2d,
            "real": c.Array1_double,
            "int": c.Array1_int,
        }[kind]
    except ImportError:
        from OCP import TColgp, TColStd

        return {
            "pnt2": TColgp.TColgp_Array2OfPnt,
            "pnt": TColgp.TColgp_Array1OfPnt,
            "pnt2d": TColgp.TColgp_Array1OfPnt2d,
            "real": TColStd.TColStd_Array1OfReal,
            "int": TColStd.TColStd_Array1OfInteger,
        }[kind]


def _occ_knots(segments, degree):
    n = segments + 2 * degree + 1
    knots, mults = _occ_array("real")(1, n), _occ_array("int")(1, n)
    for i in range(n):
        knots.SetValue(i + 1, float(i - degree))
        mults.SetValue(i + 1, 1)
    return knots, mults


def surface_to_occ(surface):
    """The surface as an OpenCASCADE ``Geom_BSplineSurface``: same degree, knots and control points.

    Parameters
    ----------
    surface : UniformBSplineSurface

    Returns
    -------
    OCP.Geom.Geom_BSplineSurface
    """
    from OCP.Geom import Geom_BSplineSurface
    from OCP.gp import gp_Pnt

    C = np.asarray(surface.coefficients, float)
    if C.ndim != 3 or C.shape[2] != 3:
        raise FairsplineError(f"a CAD surface needs 3-D control points, got shape {C.shape}")
    (Lu, Lv), (pu, pv) = surface.segments, surface.degree
    poles = _occ_array("pnt2")(1, C.shape[0], 1, C.shape[1])
    for i in range(C.shape[0]):
        for j in range(C.shape[1]):
            poles.SetValue(i + 1, j + 1, gp_Pnt(*C[i, j]))
    ku, mu = _occ_knots(Lu, pu)
    kv, mv = _occ_knots(Lv, pv)
    return Geom_BSplineSurface(poles, ku, kv, mu, mv, pu, pv, False, False)


def _curve_points(curve, dim):
    C = np.asarray(curve.coefficients, float)
    if C.ndim == 1:
        C = C[:, None]
    if C.shape[1] > dim:
        raise FairsplineError(f"a CAD curve has at most {dim} coordinates, got {C.shape[1]}")
    return np.pad(C, ((0, 0), (0, dim - C.shape[1])))


def curve_to_occ(curve, dim=3):
    """The curve as an OpenCASCADE B-spline curve: same degree, knots and control points.

    Parameters
    ----------
    curve : UniformBSpline
        Of dimension 1 to 3.
    dim : {3, 2}
        3: a ``Geom_BSplineCurve`` (1-D and 2-D points get z = 0); 2: a ``Geom2d_BSplineCurve`` (a trim
        curve in (u, v)).

    Returns
    -------
    OCP.Geom.Geom_BSplineCurve or OCP.Geom2d.Geom2d_BSplineCurve
    """
    C = _curve_points(curve, dim)
    knots, mults = _occ_knots(curve.segments, curve.degree)
    if dim == 2:
        from OCP.Geom2d import Geom2d_BSplineCurve
        from OCP.gp import gp_Pnt2d

        poles = _occ_array("pnt2d")(1, len(C))
        for i, q in enumerate(C):
            poles.SetValue(i + 1, gp_Pnt2d(*q))
        return Geom2d_BSplineCurve(poles, knots, mults, curve.degree, False)
    from OCP.Geom import Geom_BSplineCurve
    from OCP.gp import gp_Pnt

    poles = _occ_array("pnt")(1, len(C))
    for i, q in enumerate(C):
        poles.SetValue(i + 1, gp_Pnt(*q))
    return Geom_BSplineCurve(poles, knots, mults, curve.degree, False)


def _valid(shape):
    from OCP.BRepCheck import BRepCheck_Analyzer

    return BRepCheck_Analyzer(shape).IsValid()


def trimmed_faces(surface, loops=None):
    """OpenCASCADE faces of ``surface`` bounded by ``loops``.

    Parameters
    ----------
    surface : UniformBSplineSurface
    loops : list of list of UniformBSpline, optional
        Per face its closed (u, v) trim curves, outer loop first (:func:`trim_loops`); None: the whole
        domain, untrimmed.

    Returns
    -------
    TopoDS_Face or TopoDS_Compound
        One face, or a compound of faces; every face passes ``BRepCheck_Analyzer``, and its 3-D edges lie
        within their stated tolerance of the surface.
    """
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import (
        BRepBuilderAPI_MakeEdge,
        BRepBuilderAPI_MakeFace,
        BRepBuilderAPI_MakeWire,
    )
    from OCP.BRepLib import BRepLib
    from OCP.GeomAbs import GeomAbs_C2
    from OCP.TopoDS import TopoDS_Compound

    geom = surface_to_occ(surface)
    C = np.asarray(surface.coefficients).reshape(-1, surface.coefficients.shape[-1])
    size = max(float(np.linalg.norm(C.max(0) - C.min(0))), 1e-300)
    if loops is None:
        (u0, u1), (v0, v1) = surface.domain
        faces = [BRepBuilderAPI_MakeFace(geom, u0, u1, v0, v1, 1e-7).Face()]
    else:
        faces = []
        for k, face_loops in enumerate(loops):
            wires = []
            for c in face_loops:
                pc = curve_to_occ(c, dim=2)
                edge = BRepBuilderAPI_MakeEdge(pc, geom, *map(float, c.domain))
                if not edge.IsDone():
                    raise FairsplineError(
                        f"face {k}: OpenCASCADE could not make an edge of a trim curve "
                        f"(error {edge.Error()}); this is a fairspline bug, please report it"
                    )
                w = BRepBuilderAPI_MakeWire(edge.Edge())
                wires.append(w.Wire())
            mf = BRepBuilderAPI_MakeFace(geom, wires[0], True)
            for w in wires[1:]:
                mf.Add(w)
            if not mf.IsDone():
                raise FairsplineError(f"face {k}: OpenCASCADE could not make the trimmed face (error {mf.Error()})")
            face = mf.Face()
            # The 3-D edges: images of the (u, v) curves on the surface, approximated within 1e-8 of the
            # surface's size.  OpenCASCADE's default of at most a few segments left face000's edge 0.017 mm
            # from the surface under a stated tolerance of 1e-5; one segment per trim-curve segment and a
            # few more holds it.
            segments = sum(c.segments for c in face_loops)
            BRepLib.BuildCurves3d_s(face, 1e-8 * size, GeomAbs_C2, 8, 4 * segments + 64)
            faces.append(face)
    for k, f in enumerate(faces):
        if not _valid(f):
            raise FairsplineError(
                f"face {k} of the trimmed surface fails OpenCASCADE's BRepCheck_Analyzer (its "
                "trim curves touch or cross?); try a larger min_island or report it"
            )
    if len(faces) == 1:
        return faces[0]
    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    for f in faces:
        b.Add(comp, f)
    return comp


def _occ_bspline_curve_data(edge):
    """(poles (n, 3), flat knots, degree, rational) of an edge's 3-D curve, as a B-spline."""
    from OCP.BRep import BRep_Tool
    from OCP.Geom import Geom_TrimmedCurve
    from OCP.GeomConvert import GeomConvert

    curve = BRep_Tool.Curve_s(edge, 0.0, 0.0)
    curve = curve[0] if isinstance(curve, tuple) else curve
    first, last = BRep_Tool.Range_s(edge)
    bs = GeomConvert.CurveToBSplineCurve_s(Geom_TrimmedCurve(curve, first, last))
    n = bs.NbPoles()
    poles = np.array([[bs.Pole(i).X(), bs.Pole(i).Y(), bs.Pole(i).Z()] for i in range(1, n + 1)])
    weights = np.array([bs.Weight(i) for i in range(1, n + 1)])
    flat = []
    for i in range(1, bs.NbKnots() + 1):
        flat += [bs.Knot(i)] * bs.Multiplicity(i)
    return poles, weights, np.array(flat), bs.Degree(), bs.IsRational()


def sub_shapes(shape, kind):
    """The faces or edges of an OpenCASCADE shape.

    Parameters
    ----------
    shape : TopoDS_Shape
    kind : {"face", "edge"}

    Returns
    -------
    list of TopoDS_Face or TopoDS_Edge
    """
    from OCP import TopAbs
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    name = kind.capitalize()
    cast = getattr(TopoDS, name + "_s", None) or getattr(TopoDS, name)  # OCP 7 / OCP 8
    out = []
    ex = TopExp_Explorer(shape, getattr(TopAbs, f"TopAbs_{kind.upper()}"))
    while ex.More():
        out.append(cast(ex.Current()))
        ex.Next()
    return out


def curve_edge(curve):
    """The curve as one OpenCASCADE edge that passes ``BRepCheck_Analyzer``.

    Parameters
    ----------
    curve : UniformBSpline
        Of dimension 1 to 3 (z = 0 added).

    Returns
    -------
    TopoDS_Edge
    """
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge

    _curve_points(curve, 3)
    edge = BRepBuilderAPI_MakeEdge(curve_to_occ(curve), *curve.domain)
    if not edge.IsDone():
        raise FairsplineError(f"OpenCASCADE could not make an edge of the curve (error {edge.Error()})")
    shape = edge.Edge()
    if not _valid(shape):
        raise FairsplineError("the curve's edge fails OpenCASCADE's BRepCheck_Analyzer; please report it")
    return shape


def _quiet():
    """OpenCASCADE's translators print statistics on stdout; keep only failures."""
    from OCP.Message import Message, Message_Gravity

    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)


def _set_units(code):
    from OCP.Interface import Interface_Static

    # coordinates are written as they are: the session's unit and the file's are the same
    for key in ("xstep.cascade.unit", "write.step.unit", "write.iges.unit"):
        Interface_Static.SetCVal_s(key, code)


def _write_step(tmp, shape, meta, name, unit_code, description):
    from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.TCollection import TCollection_HAsciiString

    _quiet()
    w = STEPControl_Writer()  # before the settings: making the first writer initialises them
    _set_units(unit_code)
    Interface_Static.SetCVal_s("write.step.product.name", name)
    if w.Transfer(shape, STEPControl_AsIs) != IFSelect_RetDone:
        raise FairsplineError(f"{name}: OpenCASCADE could not translate the shape to STEP")
    hdr = APIHeaderSection_MakeHeader(w.Model())
    hdr.SetName(TCollection_HAsciiString(name))
    hdr.SetOriginatingSystem(TCollection_HAsciiString(f"fairspline {meta['fairspline']}"))
    hdr.SetAuthorValue(1, TCollection_HAsciiString("fairspline"))
    hdr.SetDescriptionValue(1, TCollection_HAsciiString(description))
    if w.Write(tmp) != IFSelect_RetDone:
        raise FairsplineError(f"{name}: OpenCASCADE could not write the STEP file")


def _write_iges(tmp, shape, meta, name, final, unit_code, description):
    from OCP.IGESControl import IGESControl_Writer
    from OCP.Interface import Interface_Static
    from OCP.TCollection import TCollection_HAsciiString

    _quiet()
    IGESControl_Writer()  # before the settings: making the first writer initialises them
    _set_units(unit_code)
    Interface_Static.SetCVal_s("write.iges.header.product", name)
    Interface_Static.SetCVal_s("write.iges.header.author", "fairspline")
    Interface_Static.SetCVal_s("write.iges.header.company", f"fairspline {meta['fairspline']}")
    w = IGESControl_Writer(unit_code, 0)  # 0: trimmed surfaces (entity 144), the most portable
    if not w.AddShape(shape):
        raise FairsplineError(f"{name}: OpenCASCADE could not translate the shape to IGES")
    w.ComputeModel()
    gs = w.Model().GlobalSection()
    gs.SetSendName(TCollection_HAsciiString(name))  # the product id of the sender
    gs.SetFileName(TCollection_HAsciiString(os.path.basename(final)))
    gs.SetSystemId(TCollection_HAsciiString(f"fairspline {meta['fairspline']}"))
    gs.SetAuthorName(TCollection_HAsciiString("fairspline"))
    w.Model().SetGlobalSection(gs)
    text = description
    for k in range(0, len(text), 72):  # the start section holds 72 columns a line
        w.Model().AddStartLine(text[k : k + 72])
    if not w.Write(tmp):
        raise FairsplineError(f"{name}: OpenCASCADE could not write the IGES file")


def occ_triangulation(shape, deflection):
    """OpenCASCADE's own tessellation of a shape's faces (``BRepMesh_IncrementalMesh``), for pictures and
    area checks.

    Parameters
    ----------
    shape : TopoDS_Shape
    deflection : float
        The chordal deflection, in the shape's units.

    Returns
    -------
    (n, 3) float array, (k, 3) int array
        Vertices and triangles.
    """
    from OCP.BRep import BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopLoc import TopLoc_Location

    BRepMesh_IncrementalMesh(shape, float(deflection), False, 0.5, True)
    verts, tris, base = [], [], 0
    for face in sub_shapes(shape, "face"):
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None:
            continue
        trsf = loc.Transformation()
        v = np.array(
            [[q.X(), q.Y(), q.Z()] for q in (tri.Node(i).Transformed(trsf) for i in range(1, tri.NbNodes() + 1))]
        )
        t = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)], np.int64) - 1
        if face.Orientation().name.endswith("REVERSED"):
            t = t[:, ::-1]
        verts.append(v)
        tris.append(t + base)
        base += len(v)
    if not verts:
        raise FairsplineError("OpenCASCADE made no triangles of the shape")
    return np.concatenate(verts), np.concatenate(tris)


def read_occ(path, fmt, unit_code):
    """Read a STEP or IGES file with OpenCASCADE (for tests and checks).

    Parameters
    ----------
    path : str
    fmt : {"STEP", "IGES"}
    unit_code : str
        OpenCASCADE's name of the unit to read coordinates in (``CAD_UNITS``' first column).

    Returns
    -------
    TopoDS_Shape
    """
    from OCP.IFSelect import IFSelect_RetDone

    _quiet()
    if fmt == "STEP":
        from OCP.STEPControl import STEPControl_Reader

        reader = STEPControl_Reader()
    else:
        from OCP.IGESControl import IGESControl_Reader

        reader = IGESControl_Reader()
    _set_units(unit_code)
    if reader.ReadFile(path) != IFSelect_RetDone:
        raise FairsplineError(f"{path}: OpenCASCADE could not read it as {fmt}")
    reader.TransferRoots()
    return reader.OneShape()

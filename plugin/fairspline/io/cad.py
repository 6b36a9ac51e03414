# SPDX-License-Identifier: GPL-3.0-or-later
r"""CAD files: the fair surface as a trimmed B-spline face (STEP, IGES, 3dm), the fair curve as a B-spline curve.

The spline leaves exactly as it is: the same degree, the same uniform unclamped knots on unit spacing
(:math:`-p, \dots, L + p`, every multiplicity 1) and the same control points, so the point at (u, v)
is the same point in fairspline, OpenCASCADE and Rhino.  Both hold unclamped non-rational B-splines
as they are; their domain is that of :class:`~fairspline.core.bspline.UniformBSplineSurface`,
:math:`[0, L_u] \times [0, L_v]` (openNURBS omits the two superfluous end knots).

**Trim.**  The face is trimmed to a footprint of grid cells (the scan's, :mod:`fairspline.scan.footprint`).
Each 4-connected piece of it becomes one face.  Its boundary polygons are the 0.5 contour of the
cell mask (marching squares: simple polygons along the outer edges of the boundary cells, corners
cut), mapped to (u, v) by the grid rows' and columns' parameters as the tessellation maps them.  Each
polygon is then replaced by a fair closed B-spline curve in (u, v) (:func:`fair_closed_curve`); the
largest loop of a piece is its outer loop (counter-clockwise in (u, v)), the others are its holes
(clockwise).  The 3-D edges are OpenCASCADE's images of these curves on the surface
(``BRepLib::BuildCurves3d``), and every shape written passes ``BRepCheck_Analyzer``.

**Formats.**  STEP (AP214, ``.step``/``.stp``) and IGES (5.3, trimmed surface entity 144,
``.iges``/``.igs``) are written by OpenCASCADE (``cadquery-ocp``), 3dm by ``rhino3dm``; both are the
optional extra ``pip install fairspline[cad]``.  rhino3dm (openNURBS) has no API to build a trimmed
Brep face, so a 3dm file holds the exact ``NurbsSurface`` with its trim curves: the (u, v) loops as
2-D ``NurbsCurve`` objects on a hidden layer and their 3-D images (the STEP file's edges) on a
visible one, ready for Rhino's *Split* or *Trim*.  Curves leave as one B-spline edge (STEP, IGES) or
a ``NurbsCurve`` (3dm).

**Units and metadata.**  The length unit (millimetres unless told) is the file's unit: coordinates are
written as they are, never scaled.  fairspline's version, the fit's tolerance and RMS error go in
the STEP header's file description and name, the IGES start section and product name, and the 3dm
application details, object names and user strings.
"""

from __future__ import annotations

import os

import numpy as np

from ..core.bspline import UniformBSpline, UniformBSplineSurface
from ..core.errors import FairsplineError
from ..core.triangulate import signed_area
from ..core.trim import fair_closed_curve
from .output import atomic_path, check_output

__all__ = [
    "CAD_FORMATS",
    "CAD_UNITS",
    "check_cad_output",
    "curve_to_occ",
    "curve_to_rhino",
    "fair_closed_curve",
    "occ_triangulation",
    "read_cad",
    "sub_shapes",
    "surface_to_occ",
    "surface_to_rhino",
    "trim_loops",
    "trimmed_faces",
    "write_curve_cad",
    "write_surface_cad",
]

#: extension -> (format, library that writes it)
CAD_FORMATS = {
    ".step": ("STEP", "OCP"),
    ".stp": ("STEP", "OCP"),
    ".iges": ("IGES", "OCP"),
    ".igs": ("IGES", "OCP"),
    ".3dm": ("3dm", "rhino3dm"),
}
#: unit name -> (OpenCASCADE / STEP / IGES name, rhino3dm UnitSystem name)
CAD_UNITS = {
    "mm": ("MM", "Millimeters"),
    "cm": ("CM", "Centimeters"),
    "m": ("M", "Meters"),
    "um": ("UM", "Microns"),
    "in": ("INCH", "Inches"),
    "ft": ("FT", "Feet"),
}
_HINT = "pip install fairspline[cad]"
_PACKAGES = {"OCP": "cadquery-ocp", "rhino3dm": "rhino3dm"}
MIN_PIECE_CELLS = 16  # footprint pieces smaller than this get no face (the tessellation drops them too)


def _library(name, why):
    """Import OCP or rhino3dm, or say which extra to install."""
    try:
        if name == "OCP":
            import OCP as mod
            import OCP.BRepCheck  # noqa: F401  (the package itself imports even when broken)
        else:
            import rhino3dm as mod
    except ImportError as e:
        raise FairsplineError(
            f"{why} needs {_PACKAGES[name]} ({name}), which is not installed ({e}); install the CAD extra: {_HINT}"
        ) from None
    return mod


def check_cad_output(path, *, overwrite=False, input_paths=()):
    """Refuse a CAD output before any work: unknown extension, an input, an existing file without
    ``overwrite``, a missing folder, or the library for the format not installed.

    Parameters
    ----------
    path : str or PathLike
        The CAD file to write.
    overwrite, input_paths
        The output policy of :func:`fairspline.io.check_output`.

    Returns
    -------
    (str, str)
        The path and its extension (lower case, with the dot).
    """
    path, ext, _ = check_output(path, overwrite=overwrite, input_paths=input_paths, formats=tuple(CAD_FORMATS))
    fmt, lib = CAD_FORMATS[ext]
    _library("OCP", f"{path}: writing {fmt}")  # 3dm too: the trimmed face is built and checked by OpenCASCADE
    _library(lib, f"{path}: writing {fmt}")
    return path, ext


def _units(units):
    key = str(units).strip().lower()
    if key not in CAD_UNITS:
        raise FairsplineError(f"units={units!r}: choose one of {', '.join(CAD_UNITS)} (the scan's length unit)")
    return key


# --- the trim: footprint -> fair closed curves in (u, v) ----------------------------------------------------


def trim_loops(footprint, params, *, degree=3, min_cells=MIN_PIECE_CELLS, level=0.5):
    """The trim curves of a footprint of grid cells, in the surface's (u, v).

    Parameters
    ----------
    footprint : (nu, nv) bool
        The cells to keep (True), one per grid cell whose parameters are ``params``.
    params : (u, v)
        The parameter of each grid row and column (``SurfaceFit.parameters``).
    degree : int
        Degree of the trim curves.
    min_cells : int
        4-connected pieces of fewer cells get no face.

    Returns
    -------
    list of list of UniformBSpline
        One list per face, its outer loop first (counter-clockwise in (u, v)), then its holes (clockwise).
    """
    import contourpy
    from scipy import ndimage

    fp = np.asarray(footprint, bool)
    pu, pv = (np.asarray(q, float) for q in params)
    if fp.ndim != 2 or fp.shape != (len(pu), len(pv)):
        raise FairsplineError(
            f"footprint has shape {fp.shape} but the fit has {len(pu)} x {len(pv)} grid "
            "parameters; give one bool per grid cell"
        )
    lab, n = ndimage.label(fp)
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    du = float(np.median(np.diff(pu))) if len(pu) > 1 else 1.0
    dv = float(np.median(np.diff(pv))) if len(pv) > 1 else 1.0
    boxes = ndimage.find_objects(lab)
    faces = []
    for k in np.argsort(-sizes[1:], kind="stable") + 1:
        if sizes[k] < min_cells:
            break
        sl = boxes[k - 1]
        sub = np.pad(lab[sl] == k, 1).astype(float)  # padded, so every contour closes
        gen = contourpy.contour_generator(z=sub, line_type=contourpy.LineType.Separate)
        loops = []
        for line in gen.lines(level):
            ij = line[:, ::-1] - 1 + np.array([sl[0].start, sl[1].start])  # contourpy gives (x=column, y=row)
            ij[:, 0] = np.clip(ij[:, 0], 0, len(pu) - 1)  # the grid's border cells end at their centres
            ij[:, 1] = np.clip(ij[:, 1], 0, len(pv) - 1)
            uv = np.c_[np.interp(ij[:, 0], np.arange(len(pu)), pu), np.interp(ij[:, 1], np.arange(len(pv)), pv)]
            if len(np.unique(np.round(uv, 12), axis=0)) >= 3:
                loops.append(uv)
        if not loops:
            continue
        loops.sort(key=lambda xy: -abs(signed_area(xy)))
        curves = []
        for i, uv in enumerate(loops):
            if (signed_area(uv) > 0) != (i == 0):  # outer counter-clockwise, holes clockwise
                uv = uv[::-1]
            # fit in cell units (u / du, v / dv), where the staircase is isotropic; scaling commutes with the spline
            c = fair_closed_curve(uv / [du, dv], tolerance=1.0, degree=degree)
            C = c.coefficients * [du, dv]
            # the curve stays in its control points' convex hull: clamped to the domain, so is the curve
            C[:, 0] = np.clip(C[:, 0], pu[0], pu[-1])
            C[:, 1] = np.clip(C[:, 1], pv[0], pv[-1])
            curves.append(UniformBSpline(C, c.degree))
        faces.append(curves)
    if not faces:
        raise FairsplineError(f"the footprint has no piece of at least {min_cells} cells; there is no face to trim")
    return faces


# --- OpenCASCADE -------------------------------------------------------------------------------------------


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


# --- writers --------------------------------------------------------------------------------------------


def _describe(meta):
    """One line of metadata for the files' description fields."""
    parts = [f"fairspline {meta['fairspline']}", meta["what"]]
    for key in ("tolerance", "rms_error"):
        if meta.get(key) is not None:
            parts.append(f"{key.replace('_error', '')} {meta[key]:.6g} {meta['units']}")
    parts.append(f"units {meta['units']}")
    return "; ".join(parts)


def _metadata(spline, kind, units, tolerance, rms_error, faces=None):
    from ..core import __version__

    segs = spline.segments
    what = (
        f"fair B-spline {kind}, degree {spline.degree if kind == 'curve' else tuple(spline.degree)}, "
        f"{segs if kind == 'curve' else ' x '.join(map(str, segs))} uniform segments"
    )
    if faces is not None:
        what += f", trimmed to the scan's footprint ({faces} face{'s' if faces != 1 else ''})"
    return {
        "fairspline": __version__,
        "what": what,
        "units": units,
        "tolerance": None if tolerance is None else float(tolerance),
        "rms_error": None if rms_error is None else float(rms_error),
    }


def _quiet():
    """OpenCASCADE's translators print statistics on stdout; keep only failures."""
    from OCP.Message import Message, Message_Gravity

    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)


def _set_units(unit):
    from OCP.Interface import Interface_Static

    code = CAD_UNITS[unit][0]
    # coordinates are written as they are: the session's unit and the file's are the same
    for key in ("xstep.cascade.unit", "write.step.unit", "write.iges.unit"):
        Interface_Static.SetCVal_s(key, code)


def _write_step(tmp, shape, meta, name):
    from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.TCollection import TCollection_HAsciiString

    _quiet()
    w = STEPControl_Writer()  # before the settings: making the first writer initialises them
    _set_units(meta["units"])
    Interface_Static.SetCVal_s("write.step.product.name", name)
    if w.Transfer(shape, STEPControl_AsIs) != IFSelect_RetDone:
        raise FairsplineError(f"{name}: OpenCASCADE could not translate the shape to STEP")
    hdr = APIHeaderSection_MakeHeader(w.Model())
    hdr.SetName(TCollection_HAsciiString(name))
    hdr.SetOriginatingSystem(TCollection_HAsciiString(f"fairspline {meta['fairspline']}"))
    hdr.SetAuthorValue(1, TCollection_HAsciiString("fairspline"))
    hdr.SetDescriptionValue(1, TCollection_HAsciiString(_describe(meta)))
    if w.Write(tmp) != IFSelect_RetDone:
        raise FairsplineError(f"{name}: OpenCASCADE could not write the STEP file")


def _write_iges(tmp, shape, meta, name, final):
    from OCP.IGESControl import IGESControl_Writer
    from OCP.Interface import Interface_Static
    from OCP.TCollection import TCollection_HAsciiString

    _quiet()
    IGESControl_Writer()  # before the settings: making the first writer initialises them
    _set_units(meta["units"])
    Interface_Static.SetCVal_s("write.iges.header.product", name)
    Interface_Static.SetCVal_s("write.iges.header.author", "fairspline")
    Interface_Static.SetCVal_s("write.iges.header.company", f"fairspline {meta['fairspline']}")
    w = IGESControl_Writer(CAD_UNITS[meta["units"]][0], 0)  # 0: trimmed surfaces (entity 144), the most portable
    if not w.AddShape(shape):
        raise FairsplineError(f"{name}: OpenCASCADE could not translate the shape to IGES")
    w.ComputeModel()
    gs = w.Model().GlobalSection()
    gs.SetSendName(TCollection_HAsciiString(name))  # the product id of the sender
    gs.SetFileName(TCollection_HAsciiString(os.path.basename(final)))
    gs.SetSystemId(TCollection_HAsciiString(f"fairspline {meta['fairspline']}"))
    gs.SetAuthorName(TCollection_HAsciiString("fairspline"))
    w.Model().SetGlobalSection(gs)
    text = _describe(meta)
    for k in range(0, len(text), 72):  # the start section holds 72 columns a line
        w.Model().AddStartLine(text[k : k + 72])
    if not w.Write(tmp):
        raise FairsplineError(f"{name}: OpenCASCADE could not write the IGES file")


def _rhino_curve(points, flat_knots, degree, weights=None):
    """A rhino3dm NurbsCurve from poles and an OpenCASCADE-style flat knot vector (openNURBS drops its ends)."""
    import rhino3dm

    P = np.asarray(points, float)
    dim = P.shape[1]
    rational = weights is not None and not np.allclose(weights, 1.0)
    c = rhino3dm.NurbsCurve(dim, bool(rational), int(degree) + 1, len(P))
    for i, q in enumerate(P):
        w = float(weights[i]) if rational else 1.0
        x, y, z = (list(q) + [0.0, 0.0])[:3]
        c.Points[i] = rhino3dm.Point4d(x * w, y * w, z * w, w) if rational else rhino3dm.Point4d(x, y, z, 1.0)
    for i, k in enumerate(np.asarray(flat_knots, float)[1:-1]):
        c.Knots[i] = float(k)
    return c


def curve_to_rhino(curve, dim=3):
    """The curve as a ``rhino3dm.NurbsCurve``: same degree, knots and control points.

    Parameters
    ----------
    curve : UniformBSpline
    dim : {3, 2}
        The points' dimension in the file (missing coordinates are 0).

    Returns
    -------
    rhino3dm.NurbsCurve
    """
    C = _curve_points(curve, dim)
    return _rhino_curve(C, curve.knots, curve.degree)


def surface_to_rhino(surface):
    """The surface as a ``rhino3dm.NurbsSurface``: same degree, knots and control points.

    Parameters
    ----------
    surface : UniformBSplineSurface

    Returns
    -------
    rhino3dm.NurbsSurface
    """
    import rhino3dm

    C = np.asarray(surface.coefficients, float)
    (Lu, Lv), (pu, pv) = surface.segments, surface.degree
    s = rhino3dm.NurbsSurface.Create(3, False, pu + 1, pv + 1, C.shape[0], C.shape[1])
    for i in range(C.shape[0]):
        for j in range(C.shape[1]):
            s.Points[i, j] = rhino3dm.Point4d(*C[i, j], 1.0)
    for knots, L, p in ((s.KnotsU, Lu, pu), (s.KnotsV, Lv, pv)):
        for i, k in enumerate(range(-p + 1, L + p)):
            knots[i] = float(k)
    return s


def _rhino_model(meta, name):
    import rhino3dm

    model = rhino3dm.File3dm()
    model.Settings.ModelUnitSystem = getattr(rhino3dm.UnitSystem, CAD_UNITS[meta["units"]][1])
    model.ApplicationName = f"fairspline {meta['fairspline']}"
    model.ApplicationDetails = _describe(meta)
    return model


def _rhino_attributes(model, layer_name, name, meta, visible=True):
    import rhino3dm

    layer = rhino3dm.Layer()
    layer.Name = layer_name
    layer.Visible = visible
    index = model.Layers.Add(layer)
    attrs = rhino3dm.ObjectAttributes()
    attrs.LayerIndex = index
    attrs.Name = name
    for k, v in meta.items():
        attrs.SetUserString(f"fairspline.{k}", "" if v is None else str(v))
    return attrs


def _write_3dm_surface(tmp, surface, loops, shape, meta, name):
    model = _rhino_model(meta, name)
    srf = surface_to_rhino(surface)
    model.Objects.AddSurface(srf, _rhino_attributes(model, "fair B-spline surface", name, meta))
    if loops is not None:
        uv_attrs = _rhino_attributes(model, "trim curves (u, v)", f"{name} trim (u, v)", meta, visible=False)
        for k, face in enumerate(loops):
            for i, c in enumerate(face):
                uv_attrs.SetUserString("fairspline.trim", f"face {k} {'outer' if i == 0 else 'inner'} loop {i}")
                model.Objects.AddCurve(curve_to_rhino(c, dim=2), uv_attrs)
        edge_attrs = _rhino_attributes(model, "trim edges", f"{name} trim edge", meta)
        for e in sub_shapes(shape, "edge"):
            poles, weights, flat, degree, rational = _occ_bspline_curve_data(e)
            model.Objects.AddCurve(_rhino_curve(poles, flat, degree, weights if rational else None), edge_attrs)
    if not model.Write(tmp, 8):
        raise FairsplineError(f"{name}: rhino3dm could not write the 3dm file")


def _write_3dm_curve(tmp, curve, meta, name):
    model = _rhino_model(meta, name)
    model.Objects.AddCurve(curve_to_rhino(curve), _rhino_attributes(model, "fair B-spline curve", name, meta))
    if not model.Write(tmp, 8):
        raise FairsplineError(f"{name}: rhino3dm could not write the 3dm file")


def _paths(paths):
    if isinstance(paths, (str, bytes, os.PathLike)):
        return [os.fspath(paths)]
    return [os.fspath(p) for p in paths]


def write_surface_cad(
    paths,
    surface,
    *,
    footprint=None,
    parameters=None,
    units="mm",
    tolerance=None,
    rms_error=None,
    overwrite=False,
    input_paths=(),
    into=None,
):
    """Write a surface as a trimmed B-spline face: STEP, IGES or 3dm by each path's extension.

    Parameters
    ----------
    paths : path or list of paths
        ``.step``/``.stp``, ``.iges``/``.igs``, ``.3dm``.  Every path is checked before any work.
    surface : UniformBSplineSurface
        Written exactly: same degree, knots and control points.
    footprint : (nu, nv) bool, optional
        Grid cells to keep (``ScanGrid.footprint``); the face is trimmed to it (:func:`trim_loops`).
        None: the whole domain, untrimmed.
    parameters : (u, v)
        The parameters of the grid rows and columns (``SurfaceFit.parameters``); needed with ``footprint``.
    units : str
        The length unit of the coordinates: mm (default), cm, m, um, in, ft.  Nothing is scaled.
    tolerance, rms_error : float, optional
        The fit's tolerance and RMS error, written into the files' metadata.
    overwrite, input_paths
        The output policy of :func:`fairspline.io.check_output`.
    into : list of str, optional
        Temporary files to write instead, one per path and in order (a caller staging several outputs
        with :func:`fairspline.io.staged_outputs`); the names inside the files still come from ``paths``.

    Returns
    -------
    list of str
        The paths written.
    """
    units = _units(units)
    checked = [check_cad_output(p, overwrite=overwrite, input_paths=input_paths) for p in _paths(paths)]
    if footprint is not None and parameters is None:
        raise FairsplineError("a footprint needs the parameters of its grid rows and columns (SurfaceFit.parameters)")
    if not isinstance(surface, UniformBSplineSurface):
        raise FairsplineError(f"write_surface_cad takes a UniformBSplineSurface, not {type(surface).__name__}")
    loops = None if footprint is None else trim_loops(footprint, parameters, degree=max(surface.degree))
    shape = trimmed_faces(surface, loops)
    meta = _metadata(surface, "surface", units, tolerance, rms_error, None if loops is None else len(loops))
    return _write_all(
        checked, into, shape, meta, lambda tmp, name: _write_3dm_surface(tmp, surface, loops, shape, meta, name)
    )


def write_curve_cad(
    paths, curve, *, units="mm", tolerance=None, rms_error=None, overwrite=False, input_paths=(), into=None
):
    """Write a curve as one B-spline edge (STEP, IGES) or ``NurbsCurve`` (3dm), by each path's extension.

    Parameters
    ----------
    paths : path or list of paths
        ``.step``/``.stp``, ``.iges``/``.igs``, ``.3dm``.  Every path is checked before any work.
    curve : UniformBSpline
        Of dimension 1 to 3 (z = 0 added).
    units, tolerance, rms_error, overwrite, input_paths, into
        As :func:`write_surface_cad`.

    Returns
    -------
    list of str
        The paths written.
    """
    units = _units(units)
    checked = [check_cad_output(p, overwrite=overwrite, input_paths=input_paths) for p in _paths(paths)]
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge

    if not isinstance(curve, UniformBSpline):
        raise FairsplineError(f"write_curve_cad takes a UniformBSpline, not {type(curve).__name__}")
    _curve_points(curve, 3)
    edge = BRepBuilderAPI_MakeEdge(curve_to_occ(curve), *curve.domain)
    if not edge.IsDone():
        raise FairsplineError(f"OpenCASCADE could not make an edge of the curve (error {edge.Error()})")
    shape = edge.Edge()
    if not _valid(shape):
        raise FairsplineError("the curve's edge fails OpenCASCADE's BRepCheck_Analyzer; please report it")
    meta = _metadata(curve, "curve", units, tolerance, rms_error)
    return _write_all(checked, into, shape, meta, lambda tmp, name: _write_3dm_curve(tmp, curve, meta, name))


def write_cad(paths, fit, *, footprint=None, units="mm", tolerance=None, overwrite=False, input_paths=()):
    """Write a fit for CAD, by each path's extension: a surface fit as a B-spline face, a curve fit as a
    B-spline curve (``pip install fairspline[cad]``).

    Parameters
    ----------
    paths : path or list of paths
        ``.step``/``.stp``, ``.iges``/``.igs``, ``.3dm``.  Every path is checked before any work.
    fit : SurfaceFit, CurveFit, UniformBSplineSurface or UniformBSpline
        What to write; a fit's RMS error goes into the files' metadata.
    footprint : (nu, nv) bool, optional
        Surfaces: the grid cells to keep (e.g. ``ScanGrid.footprint``); the face is trimmed to them by
        fair closed B-spline curves in (u, v).  None: the whole domain, untrimmed.
    units : str
        The length unit of the coordinates (mm, cm, m, um, in, ft), written into the files; nothing is
        scaled.
    tolerance : float, optional
        The tolerance the fit was asked for, written into the metadata (default: the fit's own).
    overwrite, input_paths
        The output policy of :func:`fairspline.io.check_output`.

    Returns
    -------
    list of str
        The paths written.

    Raises
    ------
    FairsplineError
        An unknown extension or unit, an existing file without ``overwrite``, or the ``cad`` extra not
        installed; nothing is written.

    Examples
    --------
    >>> sfit = fs.approximate_surface(grid, mask=mask, tolerance=0.5)      # doctest: +SKIP
    >>> fs.write_cad(["face.step", "face.3dm"], sfit, footprint=mask)      # doctest: +SKIP
    """
    surface = getattr(fit, "surface", None)
    curve = getattr(fit, "curve", None)
    spline = surface if surface is not None else curve if curve is not None else fit
    rms = getattr(fit, "rms_error", None)
    tolerance = getattr(fit, "tolerance", None) if tolerance is None else tolerance
    kw = dict(units=units, tolerance=tolerance, rms_error=rms, overwrite=overwrite, input_paths=input_paths)
    if isinstance(spline, UniformBSplineSurface):
        return write_surface_cad(
            paths,
            spline,
            footprint=footprint,
            parameters=getattr(fit, "parameters", None) if footprint is not None else None,
            **kw,
        )
    if footprint is not None:
        raise FairsplineError("footprint trims a surface; a curve has none")
    return write_curve_cad(paths, spline, **kw)


def _write_all(checked, into, shape, meta, write_3dm):
    if into is not None and len(into) != len(checked):
        raise ValueError(f"into names {len(into)} files for {len(checked)} paths")
    for k, (path, ext) in enumerate(checked):
        if into is None:
            with atomic_path(path) as tmp:
                _write_one(tmp, path, ext, shape, meta, write_3dm)
        else:
            _write_one(os.fspath(into[k]), path, ext, shape, meta, write_3dm)
    return [path for path, _ in checked]


def _write_one(tmp, path, ext, shape, meta, write_3dm):
    name = os.path.splitext(os.path.basename(path))[0]
    fmt = CAD_FORMATS[ext][0]
    if fmt == "STEP":
        _write_step(tmp, shape, meta, name)
    elif fmt == "IGES":
        _write_iges(tmp, shape, meta, name, path)
    else:
        write_3dm(tmp, name)


# --- readers (for tests and checks) ----------------------------------------------------------------------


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


def read_cad(path, *, units="mm"):
    """Read a CAD file written here (for tests and checks).

    Parameters
    ----------
    path : str or PathLike
        A ``.step``/``.stp``, ``.iges``/``.igs`` or ``.3dm`` file.
    units : str
        STEP, IGES: the unit to read coordinates in (unscaled when it is the file's unit).

    Returns
    -------
    TopoDS_Shape or rhino3dm.File3dm
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in CAD_FORMATS:
        raise FairsplineError(f"{path}: not a CAD file; use one of {', '.join(CAD_FORMATS)}")
    if not os.path.isfile(path):
        raise FairsplineError(f"{path}: no such file")
    fmt, lib = CAD_FORMATS[ext]
    _library(lib, f"{path}: reading {fmt}")
    if fmt == "3dm":
        import rhino3dm

        model = rhino3dm.File3dm.Read(path)
        if model is None:
            raise FairsplineError(f"{path}: rhino3dm could not read it")
        return model
    from OCP.IFSelect import IFSelect_RetDone

    _quiet()
    if fmt == "STEP":
        from OCP.STEPControl import STEPControl_Reader

        reader = STEPControl_Reader()
    else:
        from OCP.IGESControl import IGESControl_Reader

        reader = IGESControl_Reader()
    _set_units(_units(units))
    if reader.ReadFile(path) != IFSelect_RetDone:
        raise FairsplineError(f"{path}: OpenCASCADE could not read it as {fmt}")
    reader.TransferRoots()
    return reader.OneShape()

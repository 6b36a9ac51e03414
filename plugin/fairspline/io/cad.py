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

**Formats.**  This module is the shared entry (the formats, units and output checks, the trim, the
dispatch by extension); the writers live by library, :mod:`fairspline.io.cad_ocp` and
:mod:`fairspline.io.cad_rhino`.  STEP (AP214, ``.step``/``.stp``) and IGES (5.3, trimmed surface entity 144,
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
from .cad_ocp import (
    _write_iges,
    _write_step,
    curve_edge,
    curve_to_occ,
    occ_triangulation,
    read_occ,
    sub_shapes,
    surface_to_occ,
    trimmed_faces,
)
from .cad_rhino import _write_3dm_curve, _write_3dm_surface, curve_to_rhino, read_3dm, surface_to_rhino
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


# --- writers: the shared entry, dispatched by extension -------------------------------------------------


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
        checked,
        into,
        shape,
        meta,
        lambda tmp, name: _write_3dm_surface(
            tmp, surface, loops, shape, meta, name, CAD_UNITS[units][1], _describe(meta)
        ),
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
    if not isinstance(curve, UniformBSpline):
        raise FairsplineError(f"write_curve_cad takes a UniformBSpline, not {type(curve).__name__}")
    shape = curve_edge(curve)
    meta = _metadata(curve, "curve", units, tolerance, rms_error)
    return _write_all(
        checked,
        into,
        shape,
        meta,
        lambda tmp, name: _write_3dm_curve(tmp, curve, meta, name, CAD_UNITS[units][1], _describe(meta)),
    )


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
    code = CAD_UNITS[meta["units"]][0]
    if fmt == "STEP":
        _write_step(tmp, shape, meta, name, code, _describe(meta))
    elif fmt == "IGES":
        _write_iges(tmp, shape, meta, name, path, code, _describe(meta))
    else:
        write_3dm(tmp, name)


# --- readers (for tests and checks) ----------------------------------------------------------------------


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
        return read_3dm(path)
    return read_occ(path, fmt, CAD_UNITS[_units(units)][0])

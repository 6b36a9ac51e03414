# SPDX-License-Identifier: GPL-3.0-or-later
"""The CAD writers' rhino3dm side (openNURBS): the spline as ``NurbsSurface`` and ``NurbsCurve``, 3dm
files written and read.  rhino3dm builds no trimmed Brep face, so the trim edges written beside the
surface are OpenCASCADE's (:mod:`fairspline.io.cad_ocp`).  The shared entry, the formats and the units
are :mod:`fairspline.io.cad`'s; rhino3dm is imported inside the functions that need it.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .cad_ocp import _curve_points, _occ_bspline_curve_data, sub_shapes

__all__ = ["curve_to_rhino", "read_3dm", "surface_to_rhino"]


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


def _rhino_model(meta, name, unit_system, description):
    import rhino3dm

    model = rhino3dm.File3dm()
    model.Settings.ModelUnitSystem = getattr(rhino3dm.UnitSystem, unit_system)
    model.ApplicationName = f"fairspline {meta['fairspline']}"
    model.ApplicationDetails = description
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


def _write_3dm_surface(tmp, surface, loops, shape, meta, name, unit_system, description):
    model = _rhino_model(meta, name, unit_system, description)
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


def _write_3dm_curve(tmp, curve, meta, name, unit_system, description):
    model = _rhino_model(meta, name, unit_system, description)
    model.Objects.AddCurve(curve_to_rhino(curve), _rhino_attributes(model, "fair B-spline curve", name, meta))
    if not model.Write(tmp, 8):
        raise FairsplineError(f"{name}: rhino3dm could not write the 3dm file")


def read_3dm(path):
    """Read a 3dm file with rhino3dm (for tests and checks).

    Parameters
    ----------
    path : str

    Returns
    -------
    rhino3dm.File3dm
    """
    import rhino3dm

    model = rhino3dm.File3dm.Read(path)
    if model is None:
        raise FairsplineError(f"{path}: rhino3dm could not read it")
    return model

# SPDX-License-Identifier: GPL-3.0-or-later
"""The gridding entry points: a scan's strategy chosen (``auto``) and handed to its gridder.

The strategies and the grid's conventions are described in :mod:`fairspline.scan`; each gridder lives
in its own module (:mod:`~fairspline.scan.camera`, :mod:`~fairspline.scan.order`,
:mod:`~fairspline.scan.plane`, :mod:`~fairspline.scan.cylinder`, :mod:`~fairspline.scan.heightfield`).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .camera import _camera_projection, _grid_camera, _lattice_frame
from .cylinder import _grid_cylinder
from .heightfield import grid_from_heightfield
from .order import _grid_order
from .plane import _grid_plane
from .shared import _as_faces, _as_vertices, _pca, _unique_edges

__all__ = ["GRIDDERS", "STRATEGIES", "grid_from_points", "grid_from_scan"]


#: strategy -> the function that grids a scan with it, from the vertices, faces and the options of
#: :func:`grid_from_points`.  The filter catalogue offers ``auto`` and these names, in this order.
GRIDDERS = {
    "camera": lambda v, f, o: _grid_camera(v, f, o["camera"], o["min_island"]),
    "order": lambda v, f, o: _grid_order(v, o["width"], o["shape"], o["zero_is_missing"], o["min_island"]),
    "plane": lambda v, f, o: _grid_plane(v, f, o["camera"], o["cell_size"], o["min_island"]),
    "cylinder": lambda v, f, o: _grid_cylinder(v, f, o["axis"], o["cell_size"], o["min_island"]),
}
STRATEGIES = ("auto", *GRIDDERS)


def grid_from_points(
    vertices,
    faces=None,
    *,
    strategy="auto",
    width=0,
    cell_size=0.0,
    camera=None,
    shape=None,
    axis=None,
    zero_is_missing=False,
    min_island=200,
):
    """Resample scan vertices on a rectangular parameter grid (the grid the surface fit needs).

    The paper's surfaces (section 3) start from data points on a rectangular grid with a common
    parameterization along each direction; a scan becomes one here, with unmeasured cells in the mask
    for the fit to treat as unknowns.

    Parameters
    ----------
    vertices : (n, 3) array_like
        The scan's points; NaN rows are missing samples (``order`` only).
    faces : (k, 3) int array_like, optional
        Triangles; ``camera`` reads the pixel lattice from their edges, and every strategy orients the
        grid along their normals.
    strategy : {"auto", "camera", "order", "plane", "cylinder"}
        One of :data:`STRATEGIES` (see :mod:`fairspline.scan`).
    width : int
        Columns per row for ``order``.
    cell_size : float
        Bin size for ``plane`` and ``cylinder`` (0: the median nearest-neighbour spacing).
    camera : dict, optional
        ``position`` (3,), ``rotation`` (3, 3) (rows = camera x, y, z axes in world coordinates),
        ``focal``, ``pixel_size`` (2,), ``center`` (2,), as read by :func:`fairspline.io.read_scan`.
    shape : (int, int), optional
        ``(rows, cols)`` for ``order`` (overrides ``width``).
    axis : (3,) array_like, optional
        Cylinder axis direction (default: the largest principal direction).
    zero_is_missing : bool
        For ``order``, exact (0, 0, 0) vertices are missing (the PTX convention).
    min_island : int
        Pieces of measured cells smaller than this are dropped (0 keeps all).

    Returns
    -------
    ScanGrid
        The grid, its mask, the cell of every vertex and the footprint to output.

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, section "Fair B-spline surfaces" (data on a rectangular grid, eq. 17-19).
    """
    v = _as_vertices(vertices)
    strategy = str(strategy).strip().lower()
    if strategy not in STRATEGIES:
        raise FairsplineError(f"unknown grid strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")
    if not np.all(np.isfinite(v)) and strategy != "order" and not (strategy == "auto" and (width or shape)):
        raise FairsplineError(
            "the scan has NaN or infinite vertex coordinates; only grid=order accepts "
            "missing (NaN) vertices; remove them or use grid=order with width"
        )
    f = _as_faces(faces, len(v))
    min_island = int(min_island)
    if strategy == "auto":
        if camera is not None and _camera_projection(v, camera) is not None:
            strategy = "camera"
        elif width or shape is not None:
            strategy = "order"
        elif f is not None and len(v) >= 16:
            c, axes3, _ = _pca(v)
            q = (v - c) @ axes3[:2].T
            fr = _lattice_frame(q, _unique_edges(f, len(v)))
            strategy = "camera" if fr is not None and fr[2] >= 0.85 else "plane"
        else:
            strategy = "plane"
        auto = True
    else:
        auto = False
    out = GRIDDERS[strategy](
        v,
        f,
        dict(
            camera=camera,
            width=width,
            shape=shape,
            cell_size=cell_size,
            axis=axis,
            zero_is_missing=zero_is_missing,
            min_island=min_island,
        ),
    )
    out.info["auto"] = auto
    return out


def grid_from_scan(scan, *, strategy="auto", width=0, cell_size=0.0, shape=None, axis=None, min_island=200):
    """Grid a scan dict from :func:`fairspline.io.read_scan`, using what the file told about itself.

    A height field (``.npy``, ``.npz``, ``.asc``) is already a grid; an organised scan's ``shape`` (PTX,
    organised PLY) selects ``order`` under ``auto``; the PLY camera element goes to ``camera``.

    Parameters
    ----------
    scan : dict
        As read by :func:`fairspline.io.read_scan` (``vertices``, ``faces``, ``camera``, ``shape``,
        ``heightfield``, ``zero_is_missing``).
    strategy, width, cell_size, shape, axis, min_island
        As for :func:`grid_from_points`; ``width`` overrides the file's shape.

    Returns
    -------
    ScanGrid
    """
    hf = scan.get("heightfield")
    if hf is not None and strategy in ("auto", "heightfield", "order"):
        return grid_from_heightfield(
            hf["z"], hf.get("spacing", 1.0), hf.get("origin", (0.0, 0.0)), hf.get("nodata"), min_island=min_island
        )
    shp = shape if shape is not None else (scan.get("shape") if not width else None)
    if strategy == "auto" and shp is not None:
        strategy = "order"
    return grid_from_points(
        scan["vertices"],
        scan.get("faces"),
        strategy=strategy,
        width=width,
        cell_size=cell_size,
        camera=scan.get("camera"),
        shape=shp if strategy == "order" else None,
        axis=axis,
        zero_is_missing=bool(scan.get("zero_is_missing", False)),
        min_island=min_island,
    )

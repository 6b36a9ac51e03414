# SPDX-License-Identifier: GPL-3.0-or-later
"""Scan -> rectangular parameter grid + mask: the first stage of the pipeline.

A scan (vertices, optional faces, optional camera) becomes a :class:`ScanGrid`: a ``(nu, nv, 3)``
array of points on a rectangular parameter lattice, a ``(nu, nv)`` mask (True = measured) and the
cell of every input vertex.  The fairing stage treats unmeasured cells as unknown data points.

Strategies (``grid_from_points(..., strategy=...)``)
----------------------------------------------------
``camera``
    Range maps whose vertices lie on a camera (pixel) lattice.  The vertices are projected with the
    camera if one is given and usable (a dict as read by :func:`fairspline.io.read_scan`); otherwise
    onto the best-fit (PCA) plane, and the lattice is recovered from the mesh itself: range-map faces
    are grid quads split into triangles, so the edge directions cluster on two lattice axes with a
    common step.  With a camera, every vertex is snapped to the lattice by rounding; without one,
    integer steps are integrated along the mesh edges (so perspective drift cannot accumulate).  Either
    way a pinhole projection (the camera's 3 x 4 matrix) is then fitted to the scan's own vertices and
    every vertex is rounded onto it, so the cells are the same whether or not the camera came with
    the scan; lattices that are not a projection keep the rounding (camera) or place separate pieces
    by a cubic map fitted on the largest piece (mesh).
``order``
    Organised scans: vertex ``k`` is cell ``(k // width, k % width)`` (row-major), or
    ``vertices.reshape(shape + (3,))``.  NaN vertices (and, with ``zero_is_missing``, exact
    ``(0, 0, 0)`` vertices, the PTX convention) are missing.
``plane``
    Unorganised single-sheet scans: project on the PCA plane and bin at ``cell_size`` (0: the median
    nearest-neighbour spacing); a cell's point is the mean of its vertices.
``cylinder``
    360 degree scans: bin by (height along the axis, arc length = angle x mean radius).  The axis is
    the largest principal direction unless ``axis`` is given; its position is a least-squares circle
    fit.  The angular direction ``v`` wraps: ``info["periodic"] == "v"``.
``auto``
    ``camera`` if a camera is given, else ``order`` if ``width`` or ``shape`` is given, else
    ``camera`` (lattice from the mesh) if the faces form a quad-like lattice (at least 90 % of edges
    are unit lattice steps), else ``plane``.

Height fields (DEMs) go through :func:`grid_from_heightfield`.  The choice of strategy and the
dispatch to its gridder are :mod:`fairspline.scan.dispatch`'s; this package re-exports them.

Conventions
-----------
* ``grid[i, j]``: ``i`` runs along ``u`` (first axis), ``j`` along ``v``.  On a camera lattice ``u`` is
  the lattice axis nearer to the world x axis, running towards +x, whatever the lattice came from.
  Every strategy orients the
  grid so that ``dS/du x dS/dv`` points *outwards*: along the mesh's face normals when faces are given,
  towards the camera for range maps without faces, away from the axis for cylinders, and ``+z`` for
  height fields.  Mean-curvature signs downstream depend on this.
* ``mask`` is authoritative; ``grid`` is NaN where the mask is False.
* Floating islands (8-connected pieces of measured cells smaller than ``min_island``) are removed from
  ``mask`` and their vertices get ``vertex_cell == -1``; ``footprint`` holds the cells to output (see
  :func:`footprint`).
* ``info["collisions"]`` counts vertices that landed in an already occupied cell (vertices minus
  occupied cells); colliding vertices are averaged.
"""

from __future__ import annotations

from .dispatch import GRIDDERS, STRATEGIES, grid_from_points, grid_from_scan
from .footprint import footprint, step_cuts, step_edges
from .heightfield import grid_from_heightfield
from .shared import ScanGrid

__all__ = [
    "ScanGrid",
    "grid_from_points",
    "grid_from_heightfield",
    "grid_from_scan",
    "footprint",
    "step_cuts",
    "step_edges",
    "STRATEGIES",
    "GRIDDERS",
]

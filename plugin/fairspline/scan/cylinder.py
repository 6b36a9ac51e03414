# SPDX-License-Identifier: GPL-3.0-or-later
"""grid=cylinder: 360 degree scans binned by height along the axis and arc length (v wraps)."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .shared import _MAX_CELLS, _bin, _finish, _layer_fraction, _nn_spacing, _pca, _phase


def _circle_fit(p):
    A = np.column_stack([2 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(A, (p**2).sum(axis=1), rcond=None)
    ctr = sol[:2]
    r2 = sol[2] + ctr @ ctr
    return ctr, (np.sqrt(r2) if r2 > 0 else np.nan)


def _grid_cylinder(v, faces, axis, cell_size, min_island):
    c, axes, _ = _pca(v)
    if axis is not None:
        a = np.asarray(axis, dtype=float).reshape(3)
        if not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
            raise FairsplineError(f"grid=cylinder: axis must be a non-zero 3-vector, got {axis!r}")
        a = a / np.linalg.norm(a)
    else:
        a = axes[0]
    e1 = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    d = v - c
    p = np.stack([d @ e1, d @ e2], axis=1)
    ctr, R = _circle_fit(p)
    ext = np.ptp(p, axis=0).max()
    if not np.isfinite(R) or R > 10 * ext or R <= 0:
        ctr = p.mean(axis=0)
    p = p - ctr
    rad = np.hypot(p[:, 0], p[:, 1])
    R = float(rad.mean())
    if R <= 0:
        raise FairsplineError("grid=cylinder: every vertex lies on the axis; use grid=plane")
    h = d @ a
    theta = np.arctan2(-p[:, 1], p[:, 0])  # decreasing polar angle: dS/du x dS/dv points outwards
    cs = float(cell_size) if cell_size and cell_size > 0 else _nn_spacing(v)
    nang = max(3, int(round(2 * np.pi * R / cs)))
    t = theta / (2 * np.pi) * nang
    j = np.round(t - _phase(t)).astype(np.int64) % nang  # bins centred on scan lines, if any
    hh = h / cs
    i = np.round(hh - _phase(hh)).astype(np.int64)
    i -= i.min()
    shape = (int(i.max()) + 1, nang)
    if shape[0] * shape[1] > _MAX_CELLS:
        raise FairsplineError(
            f"grid=cylinder: cell_size {cs:g} gives {shape[0]} x {shape[1]} cells; use a larger cell_size"
        )
    info = {
        "spacing": cs,
        "radius": R,
        "axis": tuple(float(x) for x in a),
        "center": tuple(float(x) for x in c + ctr[0] * e1 + ctr[1] * e2),
        "angular_cells": nang,
    }
    layered = _layer_fraction(i * nang + j, rad, 4 * cs)
    info["layered_cells"] = layered
    if layered > 0.05:
        raise FairsplineError(
            f"grid=cylinder: {100 * layered:.0f}% of shared cells hold points more than 4 cells apart in radius: "
            "the scan has several layers around the axis (folds, overhangs, or a closed or branching shape); "
            "clean or crop the scan to one sheet around its axis, or use grid=plane for a single sheet"
        )
    cells = np.stack([i, j], axis=1)
    grid, occ, vc, coll = _bin(v, cells, shape)
    info["collisions"] = coll
    return _finish(v, grid, occ, vc, "cylinder", info, min_island, periodic="v")

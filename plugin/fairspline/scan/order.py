# SPDX-License-Identifier: GPL-3.0-or-later
"""grid=order: organised scans (PTX, organised point clouds), vertex k is cell (k // width, k % width)."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .shared import _finish


def _grid_order(v, width, shape, zero_is_missing, min_island):
    n = len(v)
    if shape is not None:
        try:
            rows, cols = (int(s) for s in shape)
        except (TypeError, ValueError):
            raise FairsplineError(f"shape must be (rows, cols), got {shape!r}") from None
    else:
        cols = int(width)
        if cols <= 0:
            raise FairsplineError(
                "grid=order needs width (columns per row) or shape=(rows, cols); read the "
                "file's header for it (PTX gives it) or use grid=plane"
            )
        if n % cols:
            raise FairsplineError(
                f"grid=order: {n} vertices do not split into rows of width {cols} "
                f"({n} = {n // cols} x {cols} + {n % cols}); check width, or use grid=plane"
            )
        rows = n // cols
    if rows <= 0 or cols <= 0 or rows * cols != n:
        raise FairsplineError(
            f"grid=order: shape {rows} x {cols} = {rows * cols} cells but the scan has {n} "
            "vertices; check the header or width, or use grid=plane"
        )
    grid = v.reshape(rows, cols, 3).copy()
    meas = np.all(np.isfinite(grid), axis=2)
    if zero_is_missing:
        meas &= np.any(grid != 0, axis=2)
    grid[~meas] = np.nan
    vc = np.stack(np.divmod(np.arange(n), cols), axis=1)
    vc[~meas.ravel()] = -1
    info = {"collisions": 0, "missing_vertices": int((~meas).sum())}
    return _finish(v, grid, meas, vc, "order", info, min_island, crop=False)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Height fields and DEMs: a (ny, nx) array of heights as a grid oriented to +z."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .shared import _finish

__all__ = ["grid_from_heightfield"]


def grid_from_heightfield(z, spacing=1.0, origin=(0.0, 0.0), nodata=None, *, min_island=0):
    """A height field / DEM ``z`` of shape (ny, nx) as a scan grid.

    Sample ``z[r, c]`` sits at ``x = origin[0] + c * sx``, ``y = origin[1] + r * sy`` (rows run along y,
    as with ``numpy.meshgrid(x, y)``).  NaN and ``nodata`` samples are missing.  The grid is indexed
    ``grid[i, j] = (x_i, y_j, z[j, i])``, shape (nx, ny, 3), so that ``dS/du x dS/dv`` points to ``+z``;
    ``vertex_cell`` refers to the samples in ``z.ravel()`` order.

    Parameters
    ----------
    z : (ny, nx) array_like
        Heights.
    spacing : float or (float, float)
        ``s`` or ``(sx, sy)``, > 0.
    origin : (float, float)
        ``(x0, y0)``, the position of ``z[0, 0]``.
    nodata : float, optional
        The value that marks a missing sample.
    min_island : int
        Pieces of measured cells smaller than this are dropped (0, the default, keeps all).

    Returns
    -------
    ScanGrid
    """
    zz = np.asarray(z, dtype=np.float64)
    if zz.ndim != 2 or min(zz.shape) < 1:
        raise FairsplineError(f"a height field must be a 2-D array (ny, nx), got shape {zz.shape}")
    sp = np.broadcast_to(np.asarray(spacing, dtype=float).reshape(-1), (2,)) if np.size(spacing) in (1, 2) else None
    if sp is None or not np.all(np.isfinite(sp)) or np.any(sp <= 0):
        raise FairsplineError(f"height field spacing must be a positive number or (sx, sy), got {spacing!r}")
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.size != 2 or not np.all(np.isfinite(o)):
        raise FairsplineError(f"height field origin must be (x0, y0), got {origin!r}")
    ny, nx = zz.shape
    meas = np.isfinite(zz)
    if nodata is not None:
        meas &= zz != float(nodata)
    if not meas.any():
        raise FairsplineError("the height field has no valid samples (all NaN or nodata); check nodata")
    x = o[0] + np.arange(nx) * sp[0]
    y = o[1] + np.arange(ny) * sp[1]
    grid = np.empty((nx, ny, 3))
    grid[..., 0] = x[:, None]
    grid[..., 1] = y[None, :]
    grid[..., 2] = np.where(meas, zz, np.nan).T
    mask = meas.T.copy()
    grid[~mask] = np.nan
    r, cidx = np.divmod(np.arange(nx * ny), nx)
    vc = np.stack([cidx, r], axis=1)
    vc[~meas.ravel()] = -1
    info = {"collisions": 0, "spacing": (float(sp[0]), float(sp[1])), "origin": (float(o[0]), float(o[1]))}
    return _finish(None, grid, mask, vc, "heightfield", info, min_island, crop=False)

# SPDX-License-Identifier: GPL-3.0-or-later
"""grid=plane: unorganised single-sheet scans binned on their best-fit (PCA) plane."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError
from .shared import _MAX_CELLS, _bin, _face_normal_sum, _finish, _layer_fraction, _pca, _phase


def _grid_plane(v, faces, camera, cell_size, min_island):
    from scipy.spatial import cKDTree

    c, axes, _ = _pca(v)
    nrm = axes[2]
    fn = _face_normal_sum(v, faces)
    if fn is not None:
        if fn.sum(axis=0) @ nrm < 0:
            nrm = -nrm
    elif isinstance(camera, dict) and camera.get("position") is not None:
        if (np.asarray(camera["position"], float) - c) @ nrm < 0:
            nrm = -nrm
    elif nrm[np.argmax(np.abs(nrm))] < 0:
        nrm = -nrm
    e1 = axes[0]
    e2 = np.cross(nrm, e1)
    d = v - c
    a, b, h = d @ e1, d @ e2, d @ nrm
    # Scan-line lattices (organised scans saved as point clouds): align the bins with the dominant
    # neighbour directions and centre them on the points, so that one point lands in one cell.
    q = np.stack([a, b], axis=1)
    sub = q[:: max(1, len(q) // 20000)]
    dist, nb = cKDTree(q).query(sub, k=5)
    nn = dist[:, 1][np.isfinite(dist[:, 1]) & (dist[:, 1] > 0)]
    if len(nn) == 0:
        raise FairsplineError("grid=plane: all vertices coincide in the best-fit plane; the scan has no extent")
    spacing2d = float(np.median(nn))
    if cell_size and cell_size > 0:
        cs = float(cell_size)
    else:  # 3-D spacing: a second sheet behind the first must not shrink the cells
        d3, _ = cKDTree(v).query(v[:: max(1, len(v) // 20000)], k=2)
        d3 = d3[:, 1][np.isfinite(d3[:, 1]) & (d3[:, 1] > 0)]
        cs = float(np.median(d3)) if len(d3) else spacing2d
    vec = (q[np.minimum(nb[:, 1:], len(q) - 1)] - sub[:, None, :]).reshape(-1, 2)
    lv = np.hypot(vec[:, 0], vec[:, 1])
    sel = (lv > 0) & (lv < 1.5 * spacing2d)
    rot = np.exp(4j * np.arctan2(vec[sel, 1], vec[sel, 0])).mean() if sel.any() else 0.0
    aligned = abs(rot) > 0.5
    if aligned:
        phi = np.angle(rot) / 4
        e1, e2 = np.cos(phi) * e1 + np.sin(phi) * e2, -np.sin(phi) * e1 + np.cos(phi) * e2
        a, b = d @ e1, d @ e2
        ph = (_phase(a / cs), _phase(b / cs))
    else:
        ph = (0.0, 0.0)
    info = {"spacing": cs, "normal": tuple(float(x) for x in nrm), "lattice_aligned": bool(aligned)}
    if fn is not None:
        area = np.linalg.norm(fn, axis=1)
        back = float(area[fn @ nrm < 0].sum() / max(area.sum(), 1e-300))
        info["back_facing_area"] = back
        if back > 0.1:
            raise FairsplineError(
                f"grid=plane: {100 * back:.0f}% of the surface area faces away from the best-fit plane, so the "
                "scan is closed or folds over itself and a planar grid would mix its sheets; use grid=cylinder "
                "for a 360 degree scan, or clean/crop the scan to a single sheet"
            )
    cells = np.stack([np.round(a / cs - ph[0]), np.round(b / cs - ph[1])], axis=1).astype(np.int64)
    cells -= cells.min(axis=0)
    shape = cells.max(axis=0) + 1
    if shape[0] * shape[1] > _MAX_CELLS:
        raise FairsplineError(
            f"grid=plane: cell_size {cs:g} gives {shape[0]} x {shape[1]} cells; use a larger cell_size"
        )
    layered = _layer_fraction(cells[:, 0] * shape[1] + cells[:, 1], h, 4 * cs)
    info["layered_cells"] = layered
    if layered > 0.05:
        raise FairsplineError(
            f"grid=plane: {100 * layered:.0f}% of shared cells hold points more than 4 cells apart along the "
            "normal: the point cloud has two sheets (closed or folded scan); use grid=cylinder for a 360 degree "
            "scan, or clean/crop the scan to a single sheet"
        )
    grid, occ, vc, coll = _bin(v, cells, shape)
    info["collisions"] = coll
    return _finish(v, grid, occ, vc, "plane", info, min_island)

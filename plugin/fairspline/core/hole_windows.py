r"""Holes of a grid filled one window at a time, where that is the global fill.

The fair interpolation of a grid with missing cells (:func:`~fairspline.core.solvers.solve_masked_grid`)
chooses the missing cells y minimising :math:`E(F_u Z F_v^T)` (paper eq. 18-24, the missing cells as
additional data points).  Its Hessian :math:`H = (F_u \otimes F_v)^T K (F_u \otimes F_v)` couples a
cell to cells d away only through the interpolation operators F, whose entries decay geometrically:
the cardinal function of the uniform cubic interpolating spline falls by :math:`\rho = 2 - \sqrt 3
\approx 0.268` per cell (degree 5: 0.43), and K is banded.  So a hole's fill depends on the data beyond
a margin of M cells around it only to :math:`O(\rho^M)`, and solving a window of the grid, the hole and
M measured cells around it, alone gives the global fill to that accuracy
(tests/core/test_hole_windows.py measures the difference against the global solve).

The windows are the bounding boxes of the holes grown by M cells; holes closer than 2M + 1 cells share
one window.  When the windows together cover much of the grid (a scan's exterior, a grid mostly
missing) nothing is saved, and the global solve is used.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hole_windows", "WINDOW_MARGIN"]

#: measured cells around a hole in its window: rho^M = 0.268^12 = 1.4e-7 of the data's variation at
#: degree 3, below the rounding of a DEM's metres (degree 5: 0.43^12 = 4e-5)
WINDOW_MARGIN = 10

# windows covering more than this share of the grid are solved as one global problem
_MAX_SHARE = 1.0


def hole_windows(known, margin=WINDOW_MARGIN, max_share=_MAX_SHARE):
    """Windows that fill the missing cells of ``known`` (nu, nv) locally, or None where the global solve
    should be used.

    Returns
    -------
    list of (window, cells) or None
        ``window``: a pair of slices of the grid; ``cells``: (window-shaped) bool, the missing cells this
        window decides (every missing cell of the grid is decided by exactly one window).
    """
    from scipy import ndimage

    missing = ~np.asarray(known, bool)
    if not missing.any():
        return []
    # grown by ``margin`` in the max-norm (a separable filter: linear in the grid whatever the margin)
    grown = ndimage.maximum_filter(missing.view(np.uint8), size=2 * margin + 1, mode="constant") > 0
    lab, n = ndimage.label(grown)
    boxes = ndimage.find_objects(lab)
    area = sum((s[0].stop - s[0].start) * (s[1].stop - s[1].start) for s in boxes)
    if area > max_share * missing.size:
        return None
    out = []
    for k, win in enumerate(boxes, start=1):
        cells = missing[win] & (lab[win] == k)
        if not (known[win]).any():
            return None
        out.append((win, cells))
    return out

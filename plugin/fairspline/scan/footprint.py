# SPDX-License-Identifier: GPL-3.0-or-later
"""The footprint of a scan grid: the measured cells minus floating islands, plus holes and cracks."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError

__all__ = ["footprint"]


def footprint(mask, *, min_island=200, periodic=None):
    """The cells to output for a measured ``mask``: the scan's sheet with its holes and cracks filled.

    * ``kept``: the measured cells minus floating islands, i.e. 8-connected pieces smaller than
      ``min_island`` cells (the largest piece is always kept).
    * ``footprint``: ``kept`` plus (1) one-cell cracks: an empty cell whose two opposite neighbours
      (left and right, or above and below) are both kept is filled, even where the crack opens onto
      the exterior (scanner stripes, seams); then (2) interior holes: empty cells not connected to the
      grid border through empty cells (4-connected) are filled; then (3) cracks a few cells wide that
      open onto the exterior, closed with a radius-2 disc.  Exterior empty cells are not output.

    Parameters
    ----------
    mask : (nu, nv) bool array_like
        True = measured.
    min_island : int
        Pieces smaller than this many cells are floating islands.
    periodic : {None, "v"}
        ``"v"``: the columns wrap (cylinders), for the cracks.

    Returns
    -------
    footprint : (nu, nv) bool ndarray
    kept : (nu, nv) bool ndarray
    info : dict
        ``islands_dropped``, ``island_cells``, ``cracks_filled``, ``holes_filled``, ``kept_cells``,
        ``footprint_cells``.
    """
    from scipy import ndimage

    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise FairsplineError(f"mask must be 2-D (nu, nv), got shape {m.shape}")
    info = {"islands_dropped": 0, "island_cells": 0, "cracks_filled": 0, "holes_filled": 0}
    if not m.any():
        info.update(kept_cells=0, footprint_cells=0)
        return m.copy(), m.copy(), info
    lab, n = ndimage.label(m, structure=np.ones((3, 3), bool))
    sizes = np.bincount(lab.ravel())[1:]
    keep = sizes >= int(min_island)
    keep[np.argmax(sizes)] = True
    kept = np.r_[False, keep][lab]
    info["islands_dropped"] = int((~keep).sum())
    info["island_cells"] = int(sizes[~keep].sum())
    fp = kept.copy()
    pad = np.pad(kept, 1, mode="wrap" if periodic == "v" else "constant")
    if periodic == "v":
        pad[0], pad[-1] = False, False
    sandwich = (pad[1:-1, :-2] & pad[1:-1, 2:]) | (pad[:-2, 1:-1] & pad[2:, 1:-1])
    cracks = sandwich & ~kept
    fp |= cracks
    info["cracks_filled"] = int(cracks.sum())
    filled = ndimage.binary_fill_holes(fp)
    info["holes_filled"] = int(filled.sum() - fp.sum())
    # cracks a few cells wide that open onto the exterior (scanner stripes): a morphological closing
    # with a radius-2 disc, on a padded copy so the grid border does not erode
    disc = np.add.outer(np.arange(-2, 3) ** 2, np.arange(-2, 3) ** 2) <= 4
    closed = ndimage.binary_fill_holes(ndimage.binary_closing(np.pad(filled, 3), structure=disc)[3:-3, 3:-3] | filled)
    info["cracks_filled"] += int((closed & ~filled).sum())
    filled = closed
    info.update(kept_cells=int(kept.sum()), footprint_cells=int(filled.sum()))
    return filled, kept, info

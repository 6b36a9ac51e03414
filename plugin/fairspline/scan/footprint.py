# SPDX-License-Identifier: GPL-3.0-or-later
"""The footprint of a scan grid: the measured cells minus floating islands, plus holes and cracks, cut
at occlusion steps."""

from __future__ import annotations

import numpy as np

from ..core.errors import FairsplineError

__all__ = ["footprint", "step_cuts", "step_edges", "STEP_RATIO", "STEP_GAP_RATIO", "STEP_NOISE"]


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


#: A jump between consecutive measured cells of a lattice line is an occlusion step when it exceeds this
#: many local lattice spacings per lattice step (face000's own triangulation joins neighbours up to
#: 5.5 median spacings apart and none further; a surface seen at a grazing angle has long spacings on
#: both sides of the pair, so it is no step).
STEP_RATIO = 6.0
#: Spacings allowed per unmeasured cell between the pair: a hole in a smooth region spans about one
#: spacing per cell (a little more where the surface curves, the chord being shorter than the arc),
#: a shadow behind an occluding edge many more.
STEP_GAP_RATIO = 2.0
#: ... plus this many standard deviations of the scan's noise (so noise larger than the spacing makes no steps).
STEP_NOISE = 6.0
_STEP_WINDOW = 4  # half-width of the square of cells whose adjacent spacings give the local spacing


def _line_steps(g, m, ratio, allowance):
    """Step pairs along axis 0 of g (n, c, 3) with mask m (n, c): (line, a, b) index arrays of the
    consecutive measured cells a < b of each line whose distance exceeds
    ``(ratio + STEP_GAP_RATIO (b - a - 1)) h + allowance``, h the local spacing along axis 0: the median
    of the spacings of adjacent measured pairs in the (2 _STEP_WINDOW + 1)^2 cells around (the
    direction's median where there are none), the larger of its values at a and b."""
    from scipy import ndimage

    line, a = np.nonzero(m.T)  # sorted by line, then position
    same = line[1:] == line[:-1]
    a, b, line = a[:-1][same], a[1:][same], line[:-1][same]
    if not len(a):
        return line, a, b
    d = np.linalg.norm(g[b, line] - g[a, line], axis=1)
    adjacent = b - a == 1
    h0 = float(np.median(d[adjacent])) if adjacent.any() else float(np.median(d / (b - a)))
    spacing = np.full(m.shape, h0)
    spacing[a[adjacent], line[adjacent]] = d[adjacent]
    size = 2 * _STEP_WINDOW + 1
    reach = ratio + STEP_GAP_RATIO * (b - a - 1)
    # a window's median is at least its minimum, so a pair within reach of the minima is no step: only
    # the few others need the medians, taken at their own cells (the same order statistic as
    # median_filter's, so the same steps), not over the whole lattice
    low = ndimage.minimum_filter(spacing, size=size, mode="nearest")
    maybe = np.flatnonzero(d > reach * np.maximum(low[a, line], low[b, line]) + allowance)
    if len(maybe) > m.size // 16:  # many candidates (a very noisy scan): one filter over the lattice
        local = ndimage.median_filter(spacing, size=size, mode="nearest")
        h = np.maximum(local[a, line], local[b, line])
    else:
        h = np.maximum(_window_median(spacing, a[maybe], line[maybe]), _window_median(spacing, b[maybe], line[maybe]))
        a, b, line, d, reach = a[maybe], b[maybe], line[maybe], d[maybe], reach[maybe]
    step = d > reach * h + allowance
    return line[step], a[step], b[step]


def _window_median(x, i, j):
    """The median of x over the (2 _STEP_WINDOW + 1)^2 cells around each (i, j), indices clipped at the
    border: ``ndimage.median_filter(x, size, mode="nearest")[i, j]``."""
    if not len(i):
        return np.zeros(0)
    off = np.arange(-_STEP_WINDOW, _STEP_WINDOW + 1)
    rows = np.clip(i[:, None] + off, 0, x.shape[0] - 1)
    cols = np.clip(j[:, None] + off, 0, x.shape[1] - 1)
    w = x[rows[:, :, None], cols[:, None, :]].reshape(len(i), -1)
    k = w.shape[1] // 2
    return np.partition(w, k, axis=1)[:, k]


def step_cuts(grid, mask, *, ratio=STEP_RATIO, noise=None, edges=False):
    r"""Where measured lattice neighbours jump in depth far beyond the sampling: occlusion steps.

    Along every lattice line (both directions) each pair of consecutive measured cells :math:`a < b`
    (adjacent, or across a run of unmeasured cells) is a step when

    .. math:: |p_b - p_a| > (\text{ratio} + 2\,(b - a - 1))\,h + 6\sigma,

    that is, more than ``ratio`` spacings (:data:`STEP_RATIO`) between neighbours and 2 more per
    unmeasured cell between them (:data:`STEP_GAP_RATIO`: a hole in a smooth region spans about one
    per cell, a shadow behind an occluding edge many), with h the local spacing along the line (the
    median of the spacings of adjacent measured cells along that direction in the 9 x 9 cells around a
    and around b, the larger of the two, so a step line or a fringe of mixed pixels does not raise it,
    while a surface seen at a grazing angle, whose spacings are long all around, makes no step) and
    :math:`\sigma` the scan's noise along the normal.  The surface is cut there, as a scanner's own
    triangulation leaves such pairs unjoined:
    the grid quads having an edge on a step's lattice segment are not output, and the unmeasured
    cells strictly between a step's two cells leave the footprint.  Holes and cracks in a smooth
    region, whose measured rims are as far apart as their lattice distance says, are not touched.

    Parameters
    ----------
    grid : (nu, nv, 3) array_like
        Grid points (read only where ``mask`` is True).
    mask : (nu, nv) bool array_like
        True = measured.
    ratio : float
        Spacings between measured neighbours beyond which a jump is a step (default :data:`STEP_RATIO`).
    noise : float, optional
        The noise's standard deviation (default: :func:`fairspline.core.noise.estimate_noise_grid`,
        0 where it cannot be estimated).
    edges : bool
        Also return :func:`step_edges`'s (on_u, on_v), from the same test, as a fourth output.

    Returns
    -------
    cut : (nu - 1, nv - 1) bool ndarray
        Grid quads (cells i..i+1, j..j+1) that bridge a step.
    gap : (nu, nv) bool ndarray
        Unmeasured cells between the two cells of a step.
    info : dict
        ``steps`` (step pairs), ``step_quads`` (quads cut), ``step_gap_cells``.
    """
    (seg_u, seg_v), gap, count = _step_segments(grid, mask, ratio, noise)
    nu, nv = gap.shape
    cut = np.zeros((max(nu - 1, 0), max(nv - 1, 0)), bool)
    # quad (i, j) has u-edges at columns j and j + 1 and v-edges at rows i and i + 1
    cut |= seg_u[:, :-1] | seg_u[:, 1:]
    cut |= seg_v[:-1] | seg_v[1:]
    info = {"steps": count, "step_quads": int(cut.sum()), "step_gap_cells": int(gap.sum())}
    return (cut, gap, info, (seg_u, seg_v)) if edges else (cut, gap, info)


def step_edges(grid, mask, *, ratio=STEP_RATIO, noise=None):
    """The lattice edges on the steps of :func:`step_cuts` (the same test).

    Parameters
    ----------
    grid, mask, ratio, noise
        As for :func:`step_cuts`.

    Returns
    -------
    on_u : (nu - 1, nv) bool ndarray
        Edge (i, j)-(i+1, j) lies between the two cells of a step pair (every edge of the run a..b of a
        pair across unmeasured cells).
    on_v : (nu, nv - 1) bool ndarray
        Edge (i, j)-(i, j+1), likewise.
    """
    return _step_segments(grid, mask, ratio, noise)[0]


def _step_segments(grid, mask, ratio, noise):
    """(edges along u, edges along v), the gap cells and the count of step pairs (see :func:`step_cuts`)."""
    g = np.asarray(grid, dtype=float)
    m = np.asarray(mask, dtype=bool)
    if g.ndim != 3 or g.shape[2] != 3 or m.shape != g.shape[:2]:
        raise FairsplineError(f"grid {g.shape} and mask {m.shape}: give an (nu, nv, 3) grid and its (nu, nv) mask")
    r = float(ratio)
    if not np.isfinite(r) or r <= 1:
        raise FairsplineError(f"ratio={ratio!r}: give a number of spacings > 1 (default {STEP_RATIO})")
    nu, nv = m.shape
    if noise is None:
        from ..core.noise import estimate_noise_grid

        try:
            noise = estimate_noise_grid(g, m)
        except FairsplineError:
            noise = 0.0
    allowance = STEP_NOISE * float(noise)
    gap = np.zeros((nu, nv), bool)
    segs = []
    count = 0
    for ax in (0, 1):
        ga, ma = np.moveaxis(g, ax, 0), np.moveaxis(m, ax, 0)
        line, a, b = _line_steps(ga, ma, r, allowance)
        count += len(a)
        n = ma.shape[0]
        seg = np.zeros((n + 1, ma.shape[1]), np.int64)  # lattice segments a..b-1 of each step
        np.add.at(seg, (a, line), 1)
        np.add.at(seg, (b, line), -1)
        segs.append(np.moveaxis(np.cumsum(seg, axis=0)[: max(n - 1, 0)] > 0, 0, ax))
        inner = np.zeros((n + 1, ma.shape[1]), np.int64)  # cells a+1..b-1
        np.add.at(inner, (a + 1, line), 1)
        np.add.at(inner, (b, line), -1)
        gap |= np.moveaxis(np.cumsum(inner, axis=0)[:n] > 0, 0, ax)
    gap &= ~m
    return tuple(segs), gap, count

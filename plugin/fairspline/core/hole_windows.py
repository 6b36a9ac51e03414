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

__all__ = ["hole_windows", "window_fill", "WINDOW_MARGIN"]

#: measured cells around a hole in its window: rho^M = 0.268^12 = 1.4e-7 of the data's variation at
#: degree 3, below the rounding of a DEM's metres (degree 5: 0.43^12 = 4e-5)
WINDOW_MARGIN = 10

# windows covering more than this share of the grid are solved as one global problem
_MAX_SHARE = 1.0


def _grow(mask, m, axis):
    """``mask`` grown by ``m`` cells both ways along ``axis`` (a running window sum of width 2m + 1,
    zero beyond the grid): scipy.ndimage's maximum filter along one axis, without importing ndimage
    (some 60 ms of a fill's start-up)."""
    a = np.moveaxis(mask, axis, 0)
    c = np.zeros((a.shape[0] + 2 * m + 1,) + a.shape[1:], np.int64)
    np.cumsum(np.pad(a, [(m, m)] + [(0, 0)] * (a.ndim - 1)), axis=0, out=c[1:])
    return np.moveaxis(c[2 * m + 1 :] - c[: -2 * m - 1] > 0, 0, axis)


def _pieces(mask):
    """Labels (0 outside, 1.. in raster order of each piece's first cell) of the 4-connected pieces of
    a 2-D ``mask`` and each piece's bounding box (a pair of slices): ndimage.label and find_objects."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nu, nv = mask.shape
    idx = np.full(mask.shape, -1, np.int64)
    cells = np.flatnonzero(mask)
    idx.flat[cells] = np.arange(cells.size)
    right = mask[:, :-1] & mask[:, 1:]
    down = mask[:-1] & mask[1:]
    a = np.r_[idx[:, :-1][right], idx[:-1][down]]
    b = np.r_[idx[:, 1:][right], idx[1:][down]]
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(cells.size, cells.size))
    n, comp = connected_components(g, directed=False)
    lab = np.zeros(mask.shape, np.int64)
    lab.flat[cells] = comp + 1
    i, j = np.divmod(cells, nv)
    boxes = []
    for k in range(n):
        on = comp == k
        boxes.append((slice(int(i[on].min()), int(i[on].max()) + 1), slice(int(j[on].min()), int(j[on].max()) + 1)))
    return lab, boxes


# grids from this many cells up are labelled by scipy.ndimage (4 bytes a cell; its import time no longer
# matters), smaller ones by the graph above (no ndimage import, but some 30 bytes a cell)
_LARGE = 1 << 22


def _pieces_ndimage(mask):
    """:func:`_pieces` by scipy.ndimage.label and find_objects: the same labels (4-connected, raster order)."""
    from scipy import ndimage

    lab, _ = ndimage.label(mask)
    return lab, ndimage.find_objects(lab)


def hole_windows(known, margin=WINDOW_MARGIN, max_share=_MAX_SHARE):
    """Windows that fill the missing cells of ``known`` (nu, nv) locally, or None where the global solve
    should be used.

    Parameters
    ----------
    known : (nu, nv) bool array_like
        True where a cell is measured.
    margin : int
        How many cells each window reaches beyond its hole (the influence decays by about 0.27 per
        cell for cubics, so 10 cells give the global fill to ~1e-6 of the data's variation).
    max_share : float
        Above this share of the grid covered by windows, the global solve is cheaper: None.

    Returns
    -------
    list of (window, cells) or None
        ``window``: a pair of slices of the grid; ``cells``: (window-shaped) bool, the missing cells this
        window decides (every missing cell of the grid is decided by exactly one window).
    """
    missing = ~np.asarray(known, bool)
    if not missing.any():
        return []
    # grown by ``margin`` in the max-norm (a separable filter: linear in the grid whatever the margin)
    grown = _grow(_grow(missing, margin, 0), margin, 1)
    lab, boxes = _pieces(grown) if grown.size < _LARGE else _pieces_ndimage(grown)
    area = sum((s[0].stop - s[0].start) * (s[1].stop - s[1].start) for s in boxes)
    if area >= max_share * missing.size:
        return None
    out = []
    for k, win in enumerate(boxes, start=1):
        cells = missing[win] & (lab[win] == k)
        if not (known[win]).any():
            return None
        out.append((win, cells))
    return out


def window_fill(values, known, cells, degree, alpha, beta, energy):
    """The values (cells, dim) that the fair masked interpolation of one window (``values`` and ``known``
    of the window, :func:`~fairspline.core.solvers.solve_masked_grid`) gives its ``cells``: the fill of a
    hole decided in its own window, the same whether the grid is fitted whole or by tiles.

    Parameters
    ----------
    values : (nu, nv, dim) ndarray
        The window's grid (only measured cells are read).
    known : (nu, nv) bool ndarray
        True where a cell of the window is measured.
    cells : (nu, nv) bool ndarray
        The missing cells this window decides.
    degree, alpha, beta : (int, int), (float, float), (float, float)
        The spline degrees and the energy's weights along u and v.
    energy : str
        A name of :data:`fairspline.core.energies.ENERGIES`.

    Returns
    -------
    (cells.sum(), dim) ndarray
    """
    from .bspline import UniformBSplineSurface
    from .solvers import solve_masked_grid

    Vw = solve_masked_grid(values, known, degree=degree, alpha=alpha, beta=beta, energy=energy)
    vals = UniformBSplineSurface(Vw, tuple(degree))(
        np.arange(cells.shape[0], dtype=float), np.arange(cells.shape[1], dtype=float)
    )
    return vals[cells]


#: the tensions ``alpha="auto"`` chooses from (beta as given): log-spaced over the range in which the best
#: fill of real DEMs lies (matplotlib's topobathy: 1 to 10; jacksboro: 0.01 to 0.3; scripts/bench)
AUTO_ALPHAS = (0.01, 0.1, 1.0, 10.0)
#: measured cells next to each hole held out (predicted from beyond them) to choose alpha
HOLDOUT_RING = 2


def choose_alpha(grid, known, windows, degree, beta, candidates=AUTO_ALPHAS, ring=HOLDOUT_RING):
    r"""The thin-plate tension alpha that best predicts the measured cells around the holes, and the
    windows' fills at that alpha.

    In every window, the ``ring`` measured cells next to its hole are held out: they and the hole are
    the unknowns of the fair interpolation from the measured cells beyond them, and the squared error
    at the held-out cells, summed over the windows, is compared across ``candidates``.  The hole's
    surroundings thus decide how much tension the fill needs (rough terrain at the hole's scale: more;
    smooth: less) instead of a constant.  With the energy split as :math:`H = \alpha H_1 + H_2`
    (stretching, bending; :math:`H = (F_u \otimes F_v)^T K (F_u \otimes F_v)` as in
    :func:`~fairspline.core.solvers.solve_masked_grid`), each window costs the two Hessians once and one
    small Cholesky factorisation per candidate.  The interpolation operators F are those of the middle
    candidate: alpha enters F only through the free end conditions at the window's edges, so the fill
    differs from the window solve at the chosen alpha by :math:`O(\rho^M)`, as the window does from the
    global solve.

    Parameters
    ----------
    grid : (nu, nv, dim) ndarray
        The grid's values (only measured cells are read).
    known : (nu, nv) bool ndarray
        True where a cell is measured.
    windows : list of (window, cells)
        As :func:`hole_windows` gives them.
    degree, beta : (int, int), (float, float)
        The spline degrees and bending weights along u and v.
    candidates : sequence of float
        The tensions to compare.
    ring : int
        How many measured cells next to each hole are held out.

    Returns
    -------
    (alpha, fills)
        ``alpha`` the chosen value, None if no window could be held out (the caller keeps its default);
        ``fills[k]`` the values (cells, dim) of window k's cells at that alpha, None where the window was
        too large to be solved directly (the caller solves it).
    """
    import scipy.linalg as sl
    from scipy import ndimage

    from .bspline import stiffness
    from .energies import ENERGIES
    from .solvers import _DIRECT, InterpolationOperator

    (pu, pv), (bu, bv) = degree, beta
    mid = float(np.sqrt(candidates[0] * candidates[-1]))
    sse = np.zeros(len(candidates))
    systems = []
    for win, cells in windows:
        Z, kn = grid[win], known[win]
        grown = ndimage.binary_dilation(cells, iterations=ring)
        held, k2 = grown & kn, kn & ~grown
        unknown = np.flatnonzero(~k2.ravel())
        Nu, Nv = kn.shape
        if not held.any() or k2.sum() < 4 or unknown.size > _DIRECT or max(Nu, Nv) > 2048:
            systems.append(None)
            continue
        Fu = InterpolationOperator(Nu, pu, mid, bu).F
        Fv = InterpolationOperator(Nv, pv, mid, bv).F
        # F^T S_d F: the 1-D factors of the terms' Hessians (Nu x Nu, Nv x Nv)
        Ps = {
            (axis, d): F.T @ (stiffness(N - 1, p, d) @ F)
            for axis, (F, N, p) in enumerate(((Fu, Nu, pu), (Fv, Nv, pv)))
            for d in (0, 1, 2)
        }
        i, j = np.divmod(unknown, Nv)
        Zc = np.moveaxis(np.where(k2[..., None], Z, 0.0), 2, 0)  # (dim, Nu, Nv), the unknowns at 0
        fill = np.moveaxis(np.where(kn[..., None], Z, 0.0), 2, 0)  # the held-out ring known again
        hole = np.flatnonzero(~kn.ravel())
        # each factor's entries at the unknowns, gathered once (the terms share three factors per direction)
        at = {id(M): M[np.ix_(ii, ii)] for ii, axis in ((i, 0), (j, 1)) for d in (0, 1, 2) for M in (Ps[axis, d],)}
        parts = []
        for a, b in (((1.0, 1.0), (0.0, 0.0)), ((0.0, 0.0), (bu, bv))):  # stretching, bending
            Huu = np.zeros((unknown.size, unknown.size))
            r = rh = 0.0
            for w, Pu, Pv in ENERGIES["thin-plate"].terms(lambda axis, d, Ps=Ps: Ps[axis, d], a, b):
                T = at[id(Pu)] * at[id(Pv)]
                T *= w
                Huu += T
                r = r + w * (Pu @ Zc @ Pv).reshape(Zc.shape[0], -1)[:, unknown].T
                rh = rh + w * (Pu @ fill @ Pv).reshape(Zc.shape[0], -1)[:, hole].T
            parts.append((Huu, r, rh))
        at_held = held.ravel()[unknown]
        truth = Z.reshape(-1, Z.shape[2])[unknown[at_held]]
        for c, alpha in enumerate(candidates):
            (H1, r1, _), (H2, r2, _) = parts
            try:
                y = sl.cho_solve(sl.cho_factor(alpha * H1 + H2, check_finite=False), -(alpha * r1 + r2))
            except sl.LinAlgError:
                sse[c] = np.inf
                continue
            sse[c] += float(np.sum((y[at_held] - truth) ** 2))
        sub = np.searchsorted(unknown, hole)  # the hole's cells among the held-out problem's unknowns
        systems.append((parts, sub, np.flatnonzero(cells.ravel()[hole])))
    if all(x is None for x in systems):
        return None, [None] * len(windows)
    best = float(candidates[int(np.argmin(sse))])
    fills = []
    for sysk in systems:
        if sysk is None:
            fills.append(None)
            continue
        ((H1, _, rh1), (H2, _, rh2)), sub, mine = sysk
        H = best * H1[np.ix_(sub, sub)] + H2[np.ix_(sub, sub)]
        try:
            y = sl.cho_solve(sl.cho_factor(H, check_finite=False), -(best * rh1 + rh2))
        except sl.LinAlgError:
            fills.append(None)
            continue
        fills.append(y[mine])
    return best, fills

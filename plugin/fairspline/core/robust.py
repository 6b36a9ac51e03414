r"""Robust fitting: samples the fit cannot explain within the noise are rejected and become unknowns.

A spike of a range scan (a mixed pixel, a specular return) or an outlier point of a curve pulls a
least-squares fit towards it: the fit bends to meet it, and a tolerance met in RMS lets the outliers
choose the segments.  Here a sample whose distance to the fit exceeds :data:`REJECT` times the robust
scale of the residuals is *rejected*: it is left out of the data term and treated as a missing sample,
so that the energy decides the fit there -- the paper's additional data points, applied to bad data.
This is iteratively reweighted least squares with 0/1 weights (a skipped estimator, the limit of
Tukey's bisquare with a hard cut), on the same solves as the plain fit:

1. **A robust first estimate**, so that a spike cannot pull the fit it is judged by: a Hampel
   identifier (the sample against the median of its neighbours, projected onto the local normal, in
   units of the larger of the noise and the neighbours' own spread about that median), on the grid's
   lattice (the 8 neighbours) or along the curve (:data:`CURVE_WINDOW` each side).  Where neighbours
   disagree among themselves (a depth step, a crease, a silhouette) the spread is large and nothing is
   rejected: only samples out of line with consistent neighbours are.
2. **The fit** with the suspects as unknowns (masked cells, or points left out of the curve's data).
3. **The residual test**: :math:`|r_i| > c\,s` with :math:`s = \mathrm{median}_i |r_i| / 0.6745` over
   the samples (the MAD about zero) and :math:`c` = :data:`REJECT`; on a grid :math:`r_i` is how far a
   cell's residual stands out from its neighbours' (:func:`isolated_residuals`), judged where the
   neighbours' residuals agree.  If the fit used no sample the test rejects, that is the fit (the
   suspects it would explain stay unknowns: restoring them would cost a fit and change little);
   otherwise step 2 is repeated with the test's set, what an earlier test rejected kept (at most
   :data:`MAX_ROUNDS` fits for a curve, :data:`GRID_ROUNDS` for a grid, whose fits are costly).

On Gaussian noise the test rejects a sample with probability :math:`P(|z| > c) \approx 2\cdot10^{-9}`
for one normal component (:math:`c = 6`); a residual with d independent components has a larger median
(1.18 sigma for two, 1.54 for three), which only lowers that rate.  The input is never changed:
the fit reports the rejected samples.

References
----------
F. R. Hampel, *The influence curve and its role in robust estimation*, JASA 69 (1974) 383-393.
P. J. Huber and E. M. Ronchetti, *Robust Statistics*, 2nd ed., Wiley 2009, ch. 7 (M-estimators, IRLS).
P. J. Rousseeuw and C. Croux, JASA 88 (1993) 1273-1283 (the MAD as a robust scale).
"""

from __future__ import annotations

import warnings

import numpy as np

from .errors import FairsplineError, FairsplineWarning

__all__ = [
    "REJECT",
    "MAX_ROUNDS",
    "GRID_ROUNDS",
    "FAR",
    "HAMPEL",
    "CURVE_WINDOW",
    "CURVE_HAMPEL",
    "grid_suspects",
    "curve_suspects",
    "residual_outliers",
    "rejection_loop",
    "isolated_residuals",
    "lattice_normals",
    "notice_low_tolerance",
    "floored_noise_grid",
    "floored_noise_curve",
    "robust_surface",
    "robust_curve",
    "quantisation_step",
    "quantisation_floor",
]

#: A sample is rejected when its residual exceeds this many robust standard deviations of the residuals.
REJECT = 6.0
#: A first-estimate suspect: its normal deviation from the neighbours' median exceeds this many times the
#: larger of the noise and the neighbours' own spread (loose: the residual test has the last word).
HAMPEL = 8.0
#: A cell is also a suspect when it is farther from its neighbours' median than this many times their own
#: distances from that median (about the lattice spacing, on a smooth surface).
FAR = 5.0
#: The FAR test runs only where the neighbours' distances exceed this many noise widths (a spacing).
LATTICE = 3.0
#: The same for a curve's points, whose deviation is a whole vector (its median over d = 2 noisy
#: coordinates is 1.18 sigma, so 5 scales are 8.7 sigma: a Gaussian point passes with probability 1 - 3e-17).
CURVE_HAMPEL = 5.0
#: Fits of a grid at most: 1, the first estimate decides.  On face000 with 386 spikes it finds every one (and 27
#: of 85,849 cells on the clean scan); each further round found a few cells at the footprint's rim and cost a
#: whole fit (4 rounds: 3x the time), against a target of 1.5x.
GRID_ROUNDS = 1
#: Fits at most (the first estimate's, then one per change of the rejected set).
MAX_ROUNDS = 4
#: Points on each side of a curve point that its first-estimate median is taken over.
CURVE_WINDOW = 4
# the MAD of a standard normal: median |z| = 0.6745
_MAD = 0.6744897501960817


def _nanmedian_stack(stack):
    """Median along axis 0 ignoring NaN (NaN where all are): a sort, NaN last, and the middle of the finite
    ones -- many times faster than ``np.nanmedian`` on a few values per cell."""
    srt = _sort_stack(stack)
    count = np.isfinite(srt).sum(axis=0)
    lo = np.maximum(count - 1, 0) // 2
    hi = count // 2
    a = np.take_along_axis(srt, lo[None], axis=0)[0]
    b = np.take_along_axis(srt, np.minimum(hi, srt.shape[0] - 1)[None], axis=0)[0]
    out = 0.5 * (a + b)
    out[count == 0] = np.nan
    return out


# optimal sorting networks (compare-exchange pairs, in order) for the 8 and 9 values of a lattice neighbourhood;
# checked on every 0/1 input (the 0-1 principle) in tests/core/test_robust_speed.py
_NETWORKS = {
    8: ((0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7), (0, 1), (2, 3), (4, 5), (6, 7), (2, 4), (3, 5))
    + ((1, 4), (3, 6), (1, 2), (3, 4), (5, 6)),
    9: ((0, 3), (1, 7), (2, 5), (4, 8), (0, 7), (2, 4), (3, 8), (5, 6), (0, 2), (1, 3), (4, 5), (7, 8), (1, 4), (3, 6))
    + ((5, 7), (0, 1), (2, 4), (3, 5), (6, 8), (2, 3), (4, 5), (6, 7), (1, 2), (3, 4), (5, 6)),
}


def _sort_stack(stack):
    """``stack`` sorted along axis 0, NaN last (as :func:`numpy.sort`; NaN comes back as +inf, which the callers
    count as missing just the same): a sorting network of elementwise minima and maxima where there is one for
    the stack's depth -- 0.6-0.75 times the time of a sort along a strided axis of 8 or 9 (face000's grid)."""
    net = _NETWORKS.get(stack.shape[0])
    if net is None:
        return np.sort(stack, axis=0)
    s = np.where(np.isnan(stack), np.inf, stack)
    tmp = np.empty_like(s[0])
    for i, j in net:
        a, b = s[i], s[j]
        np.minimum(a, b, out=tmp)
        np.maximum(a, b, out=b)
        a[...] = tmp
    return s


def _neighbours(X, ring):
    """The 3 x 3 neighbourhoods of a (nu, nv, ...) array padded with NaN: (8 or 9, nu, nv, ...)."""
    nu, nv = X.shape[:2]
    pad = ((1, 1), (1, 1)) + ((0, 0),) * (X.ndim - 2)
    P = np.pad(X, pad, constant_values=np.nan)
    return np.stack(
        [P[1 + a : 1 + a + nu, 1 + b : 1 + b + nv] for a in (-1, 0, 1) for b in (-1, 0, 1) if a or b or not ring]
    )


def _tangent(M, axis, r=1):
    """Central differences of M along ``axis`` over r cells to either side, one-sided where a side is
    missing (NaN)."""
    P = np.pad(M, [(r, r) if a == axis else (0, 0) for a in range(M.ndim)], constant_values=np.nan)
    n = M.shape[axis]
    nxt, prv = np.take(P, range(2 * r, n + 2 * r), axis=axis), np.take(P, range(0, n), axis=axis)
    t = nxt - prv
    t = np.where(np.isnan(t), nxt - M, t)
    return np.where(np.isnan(t), M - prv, t)


def grid_suspects(grid, mask, noise, looseness=1.0):
    r"""Cells out of line with their 8 lattice neighbours (a Hampel identifier on the lattice).

    For each measured cell p: the median :math:`\tilde q` of its measured neighbours :math:`q_k` (per
    coordinate), the normal n of the lattice tangents of the 3 x 3 median grid M,
    :math:`(M_{i+1,j} - M_{i-1,j}) \times (M_{i,j+1} - M_{i,j-1})` (one-sided at the rim; the medians
    keep a spike, or two side by side, from tilting it), the deviation
    :math:`d = |(p - \tilde q) \cdot n|` and the spread
    :math:`s = \mathrm{median}_k |(q_k - \tilde q) \cdot n|`.  The cell is a suspect when
    :math:`d > H \max(\sigma, s / 0.6745)`, H = :data:`HAMPEL`, judged where at least 6 neighbours are
    measured; or, with at least 3, when :math:`|p - \tilde q|` exceeds :data:`FAR` times the median of
    :math:`|q_k - \tilde q|` (about the lattice spacing; a step's height where the neighbourhood spans
    one), which catches spikes on the rim and those along a grazing ray; that second test only where
    the median exceeds :data:`LATTICE` times the noise (a spacing, not noise).  The normal test is also
    made with s pooled over the cells 2 away (:func:`_self_masked`), which a spike does not inflate: it is
    one of the 8 neighbours of each cell next to it.  Run twice, the first round's
    suspects left out of the second's neighbourhoods, so that a spike next to a spike is caught.

    **The screen.**  Both tests are judged only at cells that pass a cheap bound (:func:`_screen`), which
    gives the same verdicts: the median of each coordinate lies between the neighbours' least and
    greatest value of it, so :math:`|p_c - \tilde q_c| \le \max_k |p_c - q_{kc}|` and

    .. math:: |p - \tilde q| \le D = \Big(\sum_c \max_k (p_c - q_{kc})^2\Big)^{1/2}.

    A suspect has :math:`|p - \tilde q| \ge d > H\sigma` (n is a unit vector), or
    :math:`|p - \tilde q| > F \max(\text{spacing}, \sigma) > F \cdot` :data:`LATTICE` :math:`\sigma`
    (the second test runs only where the spacing exceeds LATTICE sigma), F = :data:`FAR`; both thresholds
    divided by ``looseness``.  So a cell with :math:`D \le \min(H, F\,\mathrm{LATTICE})\,\sigma` is no
    suspect, whatever its neighbourhood (a subset of the neighbours, as in the second round, only lowers
    D).  A second stage (:func:`_refine`, where few cells are left) computes :math:`p - \tilde q` and n at
    those cells alone and clears those within both bounds.  On a fine lattice under noise the two stages clear
    most cells (all of a smooth 1000 x 1000 height field with noise along z; 44 % of one with fine ripples, on
    whose flat parts that noise is several times its normal part, the noise estimate); on a scan, whose
    lattice spacing is far above the noise, they clear nothing and every cell is judged.  Either way the
    judging runs in windows of about :data:`_BLOCK` cells (and their margins), so the memory is bounded
    whatever the grid's size.

    Parameters
    ----------
    grid : (nu, nv, 3) ndarray
    mask : (nu, nv) bool ndarray
        True where measured.
    noise : float
        The noise's standard deviation along the normal (:func:`~fairspline.core.noise.estimate_noise_grid`).
    looseness : float
        Divides both thresholds (2: the loose test that admits a cell to the residual test).

    Returns
    -------
    (nu, nv) bool ndarray
        True at the suspects (always measured cells).
    """
    g = np.asarray(grid, float)
    m = np.asarray(mask, bool)
    out = np.zeros(m.shape, bool)
    if g.ndim != 3 or g.shape[2] != 3 or min(m.shape) < 3 or not noise > 0:
        return out
    hampel, far_factor = HAMPEL / looseness, FAR / looseness
    r = _reach(g, m, noise)
    # the cells that can be suspects at all (with the neighbours of any round, a subset of the measured ones)
    todo = m & (_screen(g, m) > _screen_bound(noise, hampel, far_factor))
    for _ in range(2):
        live = m & ~out
        found = _judge(
            g, live, noise, hampel, far_factor, r, _refine(g, live, noise, hampel, far_factor, r, todo & live)
        )
        if not (found & ~out).any():
            break
        out |= found
        # the next round's verdicts differ from this one's only within r + _REACH cells of what it found, and
        # there they were False (nothing else was found): only those cells are judged again
        todo &= _dilate(found, _reach_cells(r))
    return out


# a cell's verdict in a round reads the cells within this Chebyshev distance of it, r + _REACH for tangents
# over r cells: its 3 x 3 neighbourhood, the 3 x 3 medians of the lattice neighbours r cells away (the
# tangents), which read one cell farther, and the spreads of its 5 x 5 neighbourhood (the 3 x 3 pooling and
# :func:`_self_masked`'s cells 2 away), one or two more
_REACH = 3
_TILE = 32


def _reach_cells(r):
    """The cells a verdict of :func:`_grid_round` reads to either side, with tangents over r cells (on a fine
    lattice, r > 1, the spreads are pooled over one ring more)."""
    return r + _REACH + (r > 1)


#: Cells of a window the neighbourhood tests judge at once (their 8- and 9-deep stacks: about 100 MB; the
#: margins cost less than with smaller windows: 0.85x the time of 2^16 on a 1000 x 1000 fine lattice)
_BLOCK = 1 << 17


def _screen_bound(noise, hampel, far_factor):
    """The bound of :func:`grid_suspects`' screen: a cell with :math:`D` at most this is no suspect of
    :func:`_grid_round` (a rule added there must keep a suspect's :math:`|p - \tilde q|` above it).  The factor
    below 1 covers rounding (relative 1e-16 per operation) in the tests' norms and projections."""
    return (1.0 - 1e-9) * min(hampel, far_factor * LATTICE) * noise


def _screen(g, m):
    r""":math:`D = (\sum_c \max_k (p_c - q_{kc})^2)^{1/2}` at each cell over its measured lattice neighbours
    (0 where it has none, NaN or any value where it is not measured), by row blocks: each of the 4 lattice
    directions' differences serves both cells of the pair."""
    nu, nv = m.shape
    out = np.zeros(m.shape)
    step = max(1, _BLOCK // nv)
    for r0 in range(0, nu, step):
        r1 = min(r0 + step, nu)
        a0, a1 = max(r0 - 1, 0), min(r1 + 1, nu)
        G = np.where(m[a0:a1, :, None], g[a0:a1], np.nan)
        A = np.zeros(G.shape)
        n = a1 - a0
        with np.errstate(invalid="ignore"):
            for a, b in ((0, 1), (1, -1), (1, 0), (1, 1)):  # the pairs (i, j), (i + a, j + b)
                src = (slice(0, n - a), slice(max(0, -b), nv - max(0, b)))
                dst = (slice(a, n), slice(max(0, b), nv + min(0, b)))
                d = np.abs(G[src] - G[dst])  # NaN where either is unmeasured: fmax skips it
                np.fmax(A[src], d, out=A[src])
                np.fmax(A[dst], d, out=A[dst])
        out[r0:r1] = np.sqrt(np.einsum("ijk,ijk->ij", A, A))[r0 - a0 : r1 - a0]
    return out


#: The screen's second stage runs where the first leaves at most this share of the cells (beyond, a cell's
#: gathered neighbourhoods cost more than judging it in a window)
_REFINE = 0.2


def _refine(g, m, noise, hampel, far_factor, r, todo):
    r"""The cells of ``todo`` that the second stage of :func:`grid_suspects`' screen cannot clear: at each,
    the deviation :math:`p - \tilde q` and the normal n as :func:`_grid_round` computes them (from the
    cell's 8 neighbours and the 3 x 3 medians r cells along each lattice direction, gathered for those cells
    alone), and the cell is cleared when :math:`|(p - \tilde q) \cdot n|` and :math:`|p - \tilde q|` are both
    within the bounds that a suspect exceeds (:math:`H\sigma` and :math:`F \cdot \mathrm{LATTICE}\,\sigma`,
    the factor :math:`1 - 10^{-9}` covering the rounding in which the two computations may differ).  A cell
    whose normal is undefined here is kept.  Everywhere else the result is ``todo``."""
    i, j = np.nonzero(todo)
    if not 0 < i.size <= _REFINE * m.size:
        return todo
    nu, nv = m.shape

    flat, known = g.reshape(-1, 3), m.ravel()

    def at(ii, jj):  # the cells' points, NaN outside the grid or unmeasured
        inside = (ii >= 0) & (ii < nu) & (jj >= 0) & (jj < nv)
        k = np.clip(ii, 0, nu - 1) * nv + np.clip(jj, 0, nv - 1)
        v = flat[k]
        v[~(inside & known[k])] = np.nan
        return v

    def median(ii, jj, ring):
        off = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if a or b or not ring]
        return _nanmedian_stack(np.stack([at(ii + a, jj + b) for a, b in off]))

    def med3(ii, jj):  # the 3 x 3 median grid M, NaN outside the grid (its padding in _tangent)
        out = median(ii, jj, False)
        out[~((ii >= 0) & (ii < nu) & (jj >= 0) & (jj < nv))] = np.nan
        return out

    M0 = med3(i, j)
    tangents = []
    for di, dj in ((r, 0), (0, r)):
        nxt, prv = med3(i + di, j + dj), med3(i - di, j - dj)
        t = nxt - prv
        t = np.where(np.isnan(t), nxt - M0, t)
        tangents.append(np.where(np.isnan(t), M0 - prv, t))
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.cross(*tangents)
        n = n / np.linalg.norm(n, axis=-1)[:, None]
        dev = g[i, j] - median(i, j, True)
        d = np.abs(np.sum(dev * n, axis=1))
        dist = np.sqrt(np.sum(dev * dev, axis=1))
    safe = 1.0 - 1e-9
    cleared = (d <= safe * hampel * noise) & (dist <= safe * far_factor * LATTICE * noise)
    out = todo.copy()
    out[i[cleared], j[cleared]] = False
    return out


def _dilate(cells, reach):
    """The cells within Chebyshev distance ``reach`` of a True cell of ``cells`` (nu, nv)."""
    near = cells.copy()
    for axis in (0, 1):
        grown = near.copy()
        for k in range(1, reach + 1):
            lo, hi = [slice(None)] * 2, [slice(None)] * 2
            lo[axis], hi[axis] = slice(k, None), slice(None, -k)
            grown[tuple(lo)] |= near[tuple(hi)]
            grown[tuple(hi)] |= near[tuple(lo)]
        near = grown
    return near


def _judge(g, m, noise, hampel, far_factor, r, todo):
    """:func:`_grid_round`'s verdicts at the cells ``todo`` (False elsewhere), judged in windows: bands of rows
    of about :data:`_BLOCK` cells, in each the runs of :data:`_TILE`-column tiles that hold a cell to judge,
    each with a margin of r + :data:`_REACH` cells -- a verdict reads no cell farther, so it is the one the
    whole grid gives, and the memory is a window's whatever the grid's size."""
    nu, nv = m.shape
    reach = _reach_cells(r)
    band = _TILE * max(1, _BLOCK // (_TILE * nv))
    width = _TILE * max(1, (2 * _BLOCK // (band + 2 * reach) - 2 * reach) // _TILE)  # columns per window
    out = np.zeros(m.shape, bool)
    for r0 in range(0, nu, band):
        r1 = min(r0 + band, nu)
        cols = todo[r0:r1].any(axis=0)
        if not cols.any():
            continue
        tiles = np.add.reduceat(cols, np.arange(0, nv, _TILE)) > 0
        # runs of consecutive tiles to judge: [start, stop) in tiles
        edges = np.flatnonzero(np.diff(np.r_[0, tiles.astype(np.int8), 0]))
        for t0, t1 in zip(edges[::2], edges[1::2]):
            for c0 in range(t0 * _TILE, min(t1 * _TILE, nv), width):
                c1 = min(c0 + width, t1 * _TILE, nv)
                a0, b0 = max(r0 - reach, 0), max(c0 - reach, 0)
                a1, b1 = min(r1 + reach, nu), min(c1 + reach, nv)
                w = _grid_round(g[a0:a1, b0:b1], m[a0:a1, b0:b1], noise, hampel, far_factor, r)
                out[r0:r1, c0:c1] = w[r0 - a0 : r1 - a0, c0 - b0 : c1 - b0]
    return out & todo


def _reach(g, m, noise, tilt=8.0, most=64, lines=256):
    """Cells to either side for the normal's tangents: 1 where the lattice spacing is far above the
    noise (scans), else enough that the median tangent (over ``lines`` lattice lines of the data) is
    ``tilt`` noise widths long (a fine lattice under coarse noise, whose one-cell tangents point at
    random).  Decided once for the grid, so tiles of it are judged as the whole is."""
    k = max(1, m.shape[0] // lines)
    G = np.where(m[::k, :, None], g[::k], np.nan)
    r = 1
    while r < most and 2 * r < m.shape[1]:
        t = G[:, 2 * r :] - G[:, : -2 * r]
        with np.errstate(invalid="ignore"):
            length = np.nanmedian(np.sqrt(np.einsum("ijk,ijk->ij", t, t)))
        if not length < tilt * noise:
            break
        r *= 2
    return r


def _grid_round(g, m, noise, hampel, far_factor, r=1):
    # a suspect here must be farther from its neighbours' median than _screen_bound (grid_suspects judges
    # only such cells): a new rule keeps that, or changes the bound with it
    G = np.where(m[..., None], g, np.nan)
    # the normal from the lattice tangents of the 3 x 3 median grid: neither a spike nor a pair of them
    # tilts it, and it exists along the footprint's rim (one-sided tangents)
    M = _nanmedian_stack(_neighbours(G, ring=False))
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.cross(_tangent(M, 0, r), _tangent(M, 1, r))
        nn = np.linalg.norm(n, axis=-1)
        n = n / nn[..., None]
        nb = _neighbours(G, ring=True)
        count = np.isfinite(nb[..., 0]).sum(axis=0)
        med = _nanmedian_stack(nb)
        dev = G - med
        d = np.abs(np.einsum("ijk,ijk->ij", dev, n))
        s = _nanmedian_stack(np.abs(np.einsum("aijk,ijk->aij", nb - med, n))) / _MAD
        # a median of 8 is itself noisy (one cell in ~10^4 of Gaussian noise has a spread a fifth of the
        # noise's): the median of the spreads over the 3 x 3 cells pools 72 values
        own = s
        s = np.fmax(s, _nanmedian_stack(_neighbours(s[..., None], ring=False))[..., 0])
        if r > 1:
            # a fine lattice, where the spread is the noise's: pooled once more (5 x 5 cells), as the local
            # noise can be several times the estimate (the normal's part of noise along z on a height field's
            # flat parts, against the median over its slopes) and the 3 x 3 pool still errs low by half one
            # cell in ~10^5
            s = np.fmax(s, _nanmedian_stack(_neighbours(s[..., None], ring=False))[..., 0])
        normal = (count >= 6) & (nn > 0) & (d > hampel * np.maximum(noise, s))
        if r == 1:
            # a scan's lattice (spacing far above the noise), where a grazing-ray spike inflates its
            # neighbours' spreads; a fine lattice's spreads are the noise's, pooled over 5 x 5 above, and
            # this unpooled ring would admit Gaussian cells there (3 in 10^6 on the detail field)
            normal |= _self_masked(own, d, count, nn, noise, hampel, normal)
        # anywhere (the rim too, where a one-sided median sits off a strongly curved surface, and at grazing
        # angles, where a spike along the ray is nearly tangential): farther from the neighbours' median
        # than FAR times their own distances from it (the lattice spacing, or a step's height)
        spacing = _nanmedian_stack(np.sqrt(np.einsum("aijk,aijk->aij", nb - med, nb - med)))
        # only where that is a lattice spacing: where the neighbours' distances are mostly noise (a fine
        # lattice under coarse noise), one Gaussian cell in 700 is FAR times their median away, and the
        # noise test above judges alone
        lattice = spacing > LATTICE * noise
        dist = np.sqrt(np.einsum("ijk,ijk->ij", dev, dev))
        far = (count >= 3) & lattice & (dist > far_factor * np.maximum(spacing, noise))
        if r > 1:
            # a fine lattice (the tangents reach r > 1 cells): the spacing that opens this test can be noise the
            # normal misses (noise along z on a height field's slopes, of which the noise estimate is the normal
            # part), and a Gaussian cell is then FAR spacings away one time in ~10^5; so here the cell must
            # also be off by HAMPEL times the spacing that opens the test (24 noise widths: a spike of a
            # block, which its neighbours' median hides from the test above, is still found)
            far &= dist > hampel * LATTICE * noise
        return m & (normal | far)


_RING2 = [(a, b) for a in range(-2, 3) for b in range(-2, 3) if max(abs(a), abs(b)) == 2]


def _self_masked(own, d, count, nn, noise, hampel, normal):
    r"""The normal test again with the spread pooled over the cells 2 away instead of the 3 x 3 cells.

    A spike is one of the 8 neighbours of each of its 8 neighbours, so it raises their own spreads
    (the median of 8 moves to the next order statistic, which on a curved surface -- a fold, the side of
    the nose -- is a curvature term, not noise): the 3 x 3 pooling then hides a spike of a few mm along a
    grazing ray, whose normal part is only a third of its length (face000: 1 to 4 cells in 386 spikes).
    The 16 cells at Chebyshev distance 2 do not see it: :math:`d > H \max(\sigma, s_p, \mathrm{median}_{q}
    s_q)` over them, with the same H and neighbour count as the normal test; judged only at the cells that
    pass with their own spread :math:`s_p` and failed the pooled test (``normal``), a few.
    """
    cand = (count >= 6) & (nn > 0) & (d > hampel * np.maximum(noise, own)) & ~normal
    out = np.zeros(d.shape, bool)
    i, j = np.nonzero(cand)
    if i.size:
        P = np.pad(own, 2, constant_values=np.nan)
        ring = _nanmedian_stack(np.stack([P[i + 2 + a, j + 2 + b] for a, b in _RING2]))
        out[i, j] = d[i, j] > hampel * np.maximum(noise, np.fmax(own[i, j], ring))
    return out


def curve_suspects(points, noise):
    r"""Points out of line with their neighbours along the curve (a Hampel identifier).

    For point i the neighbours are the :data:`CURVE_WINDOW` (w) points on each side (a window shifted
    inwards near the ends); its deviation is :math:`D_i = |p_i - 	ilde q_i|`, :math:`	ilde q_i` their
    median per coordinate.  The whole vector counts, not only its normal part: a point thrown along the
    curve by several spacings is out of order, and a fit through it makes a hairpin.  The scale is the
    median of D over the curve, / 0.6745, at least the noise; a point is a suspect when :math:`D_i`
    exceeds :data:`CURVE_HAMPEL` scales.  The w points at either end are left to the residual test (a
    window shifted inwards is biased there).  Run twice, the first round's suspects left out of the
    second.

    Parameters
    ----------
    points : (m, dim) ndarray
    noise : float
        The noise's per-coordinate standard deviation (:func:`~fairspline.core.noise.estimate_noise_curve`).

    Returns
    -------
    (m,) bool ndarray
    """
    p = np.asarray(points, float)
    m = p.shape[0]
    w = CURVE_WINDOW
    out = np.zeros(m, bool)
    if m < 4 * w + 1 or not noise > 0:
        return out
    for _ in range(2):
        found = _curve_round(p, ~out, noise, w)
        if not (found & ~out).any():
            break
        out |= found
    return out


def _window(k, w):
    """(2w, k) indices of the w neighbours on each side of each of k points (shifted inwards at the ends,
    never the point itself)."""
    centre = np.clip(np.arange(k), w, k - 1 - w)
    offs = np.concatenate([np.arange(-w, 0), np.arange(1, w + 1)])
    nbi = centre[None, :] + offs[:, None]
    return np.where(nbi == np.arange(k)[None, :], centre[None, :], nbi)


def _curve_round(p, live, noise, w):
    idx = np.flatnonzero(live)
    q = p[idx]
    k = idx.size
    out = np.zeros(p.shape[0], bool)
    if k < 4 * w + 1:
        return out
    dev = q - np.median(q[_window(k, w)], axis=0)
    D = np.sqrt(np.einsum("ij,ij->i", dev, dev))
    D[:w] = D[k - w :] = 0.0  # a window shifted inwards is biased at the ends: the residual test judges them
    scale = max(float(np.median(D[w : k - w])) / _MAD, noise)
    out[idx[D > CURVE_HAMPEL * scale]] = True
    return out


def residual_outliers(distances, floor=0.0):
    r"""Samples whose residual exceeds :data:`REJECT` robust standard deviations of all the residuals.

    Parameters
    ----------
    distances : (k,) array_like
        Distances of the samples (kept and rejected alike) to the fit.
    floor : float
        The least scale (the data's noise, or a share of its extent): residuals of a near-exact fit are
        rounding, not outliers.

    Returns
    -------
    rejected : (k,) bool ndarray
    scale : float
        :math:`s = \mathrm{median}|r| / 0.6745`.
    """
    r = np.asarray(distances, float)
    if r.size == 0:
        return np.zeros(0, bool), 0.0
    s = max(float(np.median(r)) / _MAD, float(floor))
    if not s > 0:  # an exact fit of most samples: only what is off it by more than rounding is an outlier
        s = 1e-12 * max(float(np.max(r)), 1e-300)
    return r > REJECT * s, s


def isolated_residuals(residual, mask):
    r"""How far each cell's residual vector stands out from its neighbours':
    :math:`e = |r - \mathrm{median}_k r_k|` over the measured ones of its 8 lattice neighbours (|r| where
    it has fewer than 3), and the neighbours' own spread :math:`\mathrm{median}_k |r_k - \mathrm{median}\,r|`.

    A spike leaves a residual its neighbours do not share; detail the fit smooths away (a crease, a
    fold, the scanner's stripes) and the fit's ramp across a depth step leave residuals that whole
    neighbourhoods share, which this does not count as outliers.

    Parameters
    ----------
    residual : (nu, nv, dim) ndarray
        Data minus fit at every cell (unused where ``mask`` is False).
    mask : (nu, nv) bool ndarray

    Returns
    -------
    e, spread : (nu, nv) ndarray
    """
    R = np.where(mask[..., None], residual, np.nan)
    nb = _neighbours(R, ring=True)
    count = np.isfinite(nb[..., 0]).sum(axis=0)
    med = _nanmedian_stack(nb)
    med[count < 3] = 0.0
    e = R - med
    spread = _nanmedian_stack(np.sqrt(np.einsum("aijk,aijk->aij", nb - med, nb - med)))
    spread[count < 3] = 0.0
    return np.sqrt(np.einsum("ijk,ijk->ij", e, e)), spread


def rejection_loop(fit, distances, first, sample_count, floor=0.0, limit=0.25, eligible=None, rounds=None, clear=1.0):
    """The skipped-estimator iteration of this module's docstring.

    Parameters
    ----------
    fit : callable
        ``fit(rejected)`` -> a fit with the samples where ``rejected`` (bool, one per sample) is True
        left out.
    distances : callable
        ``distances(result)`` -> (k,) distance of every sample to that fit, or (distances, eligible):
        with the samples the test may reject at this fit.
    first : (k,) bool ndarray
        The first estimate's suspects.
    sample_count : int
        k.
    floor : float
        The least residual scale (:func:`residual_outliers`).
    eligible : (k,) bool ndarray, optional
        The samples the residual test may reject (all by default); the scale is taken over all.
    rounds : int, optional
        Fits at most (default :data:`MAX_ROUNDS`; 1: the first estimate decides).
    clear : float
        A refit is made only for a sample beyond ``clear`` times the threshold.
    limit : float
        The largest share of the samples that may be rejected: a test that would reject more is not
        finding outliers but a model that does not fit (too few segments, a wrong tolerance), so the
        previous set is kept.

    Returns
    -------
    result, rejected : the last fit and the samples it left out.
    """
    rejected = np.asarray(first, bool).copy()
    if rejected.sum() > limit * sample_count:
        rejected[:] = False
    result = fit(rejected)
    seen = {rejected.tobytes()}
    for _ in range((MAX_ROUNDS if rounds is None else rounds) - 1):
        stat = distances(result)
        stat, ok = stat if isinstance(stat, tuple) else (stat, eligible)
        new, scale = residual_outliers(stat, floor)
        if ok is not None:
            new &= ok
        # refit only when the fit used a sample it clearly cannot explain (``clear`` times the threshold): one
        # near the threshold moves the fit by a fraction of the noise, and a refit costs a whole fit.
        # Suspects the fit would explain (the first estimate is loose) stay out, for the same reason
        used = new & ~rejected & (stat > clear * REJECT * scale)
        if not used.any() or new.sum() > limit * sample_count or new.tobytes() in seen:
            break
        new |= rejected & ~first  # a sample rejected by a residual test stays rejected (no cycles)
        rejected = new
        seen.add(new.tobytes())
        result = fit(rejected)
    return result, rejected


def quantisation_step(values, max_samples=200_000):
    """The quantisation step of a set of numbers, or 0 when they are not quantised.

    Values are quantised when they take few distinct values (at most a quarter of the samples) and
    every gap between consecutive distinct values is a whole multiple (to 0.1 %) of the smallest.

    Parameters
    ----------
    values : array_like
        Finite numbers (one coordinate of the measured samples).
    max_samples : int
        Larger inputs are read at an even stride.

    Returns
    -------
    float
        The step q (> 0), or 0.0.
    """
    v = np.asarray(values, float).ravel()
    if v.size > max_samples:
        v = v[:: -(-v.size // max_samples)]
    u = np.unique(v)
    if u.size < 2 or u.size > v.size // 4:
        return 0.0
    d = np.diff(u)
    q = float(d.min())
    if not q > 0 or q <= 1e-12 * max(float(np.abs(u).max()), 1e-300):
        return 0.0
    ratio = d / q
    if np.max(np.abs(ratio - np.round(ratio))) > 1e-3:
        return 0.0
    return q


def quantisation_floor(samples, normals=None):
    r"""The noise floor of quantised samples: :math:`\sigma_q = \sqrt{\sum_c q_c^2 \overline{n_c^2}} / \sqrt{12}`.

    Rounding coordinate c to a step :math:`q_c` adds an error uniform on :math:`[-q_c/2, q_c/2]`, of
    variance :math:`q_c^2/12`; along a unit normal n its share is :math:`n_c^2 q_c^2 / 12`.  A
    difference-based estimate cannot see it where the values repeat exactly (a flat background: the
    differences vanish), so ``tolerance="auto"`` never takes less than this.

    Parameters
    ----------
    samples : (k, dim) array_like
        The measured samples.
    normals : (j, dim) array_like, optional
        Unit normals at (some of) the samples; their mean squares weigh the coordinates.  Without them
        each coordinate weighs 1/dim: the floor is then per coordinate, as a curve's noise estimate is.

    Returns
    -------
    floor : float
        :math:`\sigma_q` (0 when no coordinate is quantised).
    steps : list of float
        The step of each coordinate (0 where not quantised).
    """
    s = np.asarray(samples, float)
    if s.ndim != 2 or s.shape[0] < 2:
        raise FairsplineError(f"samples has shape {s.shape}; give a (k, dim) array of at least 2 samples")
    steps = [quantisation_step(s[:, c]) for c in range(s.shape[1])]
    if normals is None:
        w = np.full(s.shape[1], 1.0 / s.shape[1])
    else:
        n = np.asarray(normals, float)
        w = np.mean(n * n, axis=0) if n.size else np.ones(s.shape[1])
    floor = float(np.sqrt(sum(wc * q * q for wc, q in zip(w, steps)) / 12.0))
    return floor, steps


def lattice_normals(grid, mask, max_samples=100_000):
    """Unit normals :math:`(p_{i+1,j} - p_{i-1,j}) \\times (p_{i,j+1} - p_{i,j-1})` at measured cells whose
    four lattice neighbours are measured (an even subsample of at most ``max_samples``).

    Parameters
    ----------
    grid : (nu, nv, 3) array_like
    mask : (nu, nv) bool array_like
        True where a cell is measured.
    max_samples : int
        The most normals returned.

    Returns
    -------
    (j, 3) ndarray
    """
    g = np.asarray(grid, float)
    m = np.asarray(mask, bool)
    if min(m.shape) < 3:
        return np.zeros((0, 3))
    ok = m[1:-1, 1:-1] & m[2:, 1:-1] & m[:-2, 1:-1] & m[1:-1, 2:] & m[1:-1, :-2]
    i, j = np.nonzero(ok)
    if i.size > max_samples:
        keep = slice(None, None, -(-i.size // max_samples))
        i, j = i[keep], j[keep]
    i, j = i + 1, j + 1
    n = np.cross(g[i + 1, j] - g[i - 1, j], g[i, j + 1] - g[i, j - 1])
    nn = np.linalg.norm(n, axis=1)
    return n[nn > 0] / nn[nn > 0, None]


def notice_low_tolerance(tol, noise, what):
    """One notice when a tolerance the user gave is below the estimated noise.

    Parameters
    ----------
    tol : float
        The tolerance given.
    noise : float or None
        The estimated noise (None: not estimated, no notice).
    what : str
        What is fitted, for the message.
    """
    if noise is not None and noise > 0 and tol < noise:
        warnings.warn(
            f"tolerance {tol:.3g} is below the {what}'s estimated noise ({noise:.3g}): the fit will follow "
            f"the noise (and any outliers); give tolerance='auto' or a larger tolerance for a fair fit",
            FairsplineWarning,
            stacklevel=4,
        )


def floored_noise_grid(estimate, grid, mask):
    """The grid's noise for ``tolerance="auto"``: ``estimate(grid, mask)``, at least the quantisation floor
    (:func:`quantisation_floor` with the lattice normals), with one notice when the floor decides.

    Parameters
    ----------
    estimate : callable
        ``estimate(grid, mask)``, the lattice noise estimate.
    grid : (nu, nv, 3) array_like
    mask : (nu, nv) bool array_like

    Returns
    -------
    float
    """
    g, m = np.asarray(grid, float), np.asarray(mask, bool)
    return _floored(lambda: estimate(g, m), *quantisation_floor(g[m], lattice_normals(g, m)))


def floored_noise_curve(estimate, points):
    """A curve's per-coordinate noise for ``tolerance="auto"``: ``estimate(points)``, at least the
    quantisation floor, with one notice when the floor decides.

    Parameters
    ----------
    estimate : callable
        ``estimate(points)``, the per-coordinate noise estimate.
    points : (m, dim) array_like

    Returns
    -------
    float
    """
    p = np.asarray(points, float)
    return _floored(lambda: estimate(p), *quantisation_floor(p))


def _floored(estimate, floor, steps):
    """max(estimate(), floor), the floor also standing in when the estimate fails, with the notice."""
    try:
        sigma = float(estimate())
    except FairsplineError:
        if not floor > 0:
            raise
        sigma = 0.0
    if floor > sigma:
        _notice_floor(sigma, floor, steps)
        return floor
    return sigma


def _notice_floor(sigma, floor, steps):
    shown = ", ".join(f"{q:.3g}" for q in steps)
    warnings.warn(
        f"tolerance='auto': the values are quantised (steps {shown} per coordinate) and the lattice "
        f"differences see noise {sigma:.3g} only; using the quantisation's noise {floor:.3g} "
        f"(step / sqrt(12)) instead",
        FairsplineWarning,
        stacklevel=6,
    )


def _given_tolerance(tolerance):
    """The tolerance as a number when the user gave one (None for "auto", None or a bad value, which the
    fit itself reports)."""
    if tolerance is None or isinstance(tolerance, str):
        return None
    try:
        return float(tolerance)
    except (TypeError, ValueError):
        return None


def robust_surface(fit, grid, mask, tolerance, rounds=None):
    """The robust fit of a grid (this module's docstring): ``fit(mask)`` is the plain fit with the cells
    where ``mask`` is False unknown; ``rounds`` fits at most (default :data:`GRID_ROUNDS`).

    Parameters
    ----------
    fit : callable
        ``fit(mask)``, the plain fit.
    grid : (nu, nv, 3) ndarray
    mask : (nu, nv) bool ndarray
        True where a cell is measured.
    tolerance : float or "auto"
        As given to the fit.
    rounds : int, optional

    Returns
    -------
    SurfaceFit
        That fit, with ``rejected`` = (k, 2) rows and columns.
    """
    import dataclasses

    from .noise import estimate_noise_grid
    from .solvers import _row_chunks

    g, m = grid, mask
    try:
        noise = estimate_noise_grid(g, m)
    except FairsplineError:
        noise = 0.0
    pts = g[m]
    floor, _ = quantisation_floor(pts, lattice_normals(g, m))
    sigma = max(noise, floor)
    given = _given_tolerance(tolerance)
    if given is not None:
        notice_low_tolerance(given, sigma, "grid")
    extent = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0
    del pts
    cells = np.argwhere(m)
    first = grid_suspects(g, m, sigma)[m]
    # the residual test judges only cells out of line with their neighbours in the data too (the loose
    # test): a real scan's fair fit leaves large residuals that whole regions share (a fold, hair, the
    # ramp across a depth step: 1 % of face000's cells beyond 20 robust deviations), and those are not
    # outliers
    loose = grid_suspects(g, m, sigma, looseness=2.0)[m] if (rounds or GRID_ROUNDS) > 1 else None

    def run(rej):
        mm = m.copy()
        mm[cells[rej, 0], cells[rej, 1]] = False
        return fit(mm)

    def distances(f):
        u, v = f.parameters
        res = np.full(g.shape, np.nan)
        for rows in _row_chunks(m.shape):
            res[rows] = g[rows] - f.surface(u[rows], v)
        e, spread = isolated_residuals(res, m)
        # judged only where the neighbours' residuals agree among themselves (a spike in a smooth residual)
        return e[m], loose & (e[m] > REJECT * spread[m] / _MAD)

    result, rej = rejection_loop(
        run, distances, first, cells.shape[0], max(sigma, 1e-9 * extent), rounds=rounds or GRID_ROUNDS
    )
    return dataclasses.replace(result, rejected=cells[rej])


def robust_curve(fit, points, tolerance, closed=False):
    """The robust fit of a curve: ``fit(points)`` is the plain fit of a subset of the points (in order).

    Parameters
    ----------
    fit : callable
        ``fit(points)``, the plain fit of a subset of the points.
    points : (m, dim) ndarray
    tolerance : float or "auto"
        As given to the fit.
    closed : bool
        A closed curve (the neighbours wrap around).

    Returns
    -------
    CurveFit
        That fit with ``parameters`` for every input point (a rejected point's interpolated by index
        between its kept neighbours') and ``rejected`` = the indices of the rejected points.
    """
    import dataclasses

    from .noise import estimate_noise_curve

    p = np.asarray(points, float)
    k = p.shape[0]
    if k < 2:  # nothing to judge a point against: the plain fit says what is wrong
        return fit(p)
    try:
        noise = estimate_noise_curve(p)
    except FairsplineError:
        noise = 0.0
    floor, _ = quantisation_floor(p) if k >= 2 else (0.0, [])
    sigma = max(noise, floor)
    given = _given_tolerance(tolerance)
    if given is not None:
        notice_low_tolerance(given, np.sqrt(p.shape[1]) * sigma, "curve")
    extent = float(np.linalg.norm(np.ptp(p, axis=0))) or 1.0
    first = curve_suspects(p, sigma)
    index = np.arange(k)

    def params(f, rej):
        keep = index[~rej]
        t = np.asarray(f.parameters, float)
        if not rej.any():
            return t
        return np.interp(index, keep, t)  # a rejected point's parameter between its kept neighbours'

    def run(rej):
        f = fit(p[~rej])
        return f, params(f, rej)

    def distances(ft):
        f, t = ft
        res = p - f.curve(t)
        return np.sqrt(np.einsum("ij,ij->i", res, res))

    (result, t), rej = rejection_loop(run, distances, first, k, max(sigma, 1e-9 * extent))
    return dataclasses.replace(result, parameters=t, rejected=np.flatnonzero(rej))

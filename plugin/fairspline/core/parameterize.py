r"""Parameterization and the choice of additional data points (paper, Fig. 2 and §3).

The paper's rule (``rule="paper"``; paper, "Parameterization and choice of the additional data
points", Fig. 2):

1. take the chord (or centripetal, or uniform) interval lengths :math:`\Delta u_i` (Fig. 2a);
2. their average :math:`\Delta u = \sum_i \Delta u_i / (m - 1)`;
3. split interval i into :math:`n_i = \max(1, \lfloor \Delta u_i / \Delta u + 1/2 \rfloor)`
   sub-intervals, i.e. insert :math:`n_i - 1` additional data points (Fig. 2b);
4. every point, measured or inserted, then gets the next integer index (Fig. 2c), which is what
   the uniform unit-knot energy is evaluated on.

For grids (paper §3, "Parameterization and choice of degrees of freedom") the count
of an interval is the maximum over all isoparametric curves, each curve using its own average; only
intervals between two measured cells are counted.

The paper's rule reads noise as gaps: every interval that noise makes 1.5 times the average gets a
point, and on a grid one depth jump anywhere inserts a whole row.  The robust rule (``rule="robust"``,
the default) keeps step 3's count but applies it only where an
interval is a *gap*, judged against a robust scale of the intervals rather than their mean:

* a curve's interval is a gap if its chord is an outlier, ``chord - median > c * 1.4826 MAD`` and
  ``chord >= EXCESS * median``, with ``c`` the level that the chords of a gap-free curve of that many
  intervals exceed with probability about :data:`ALPHA` when they are pure noise (a chi
  distribution, the heaviest tail chords have; any signal makes it lighter); or if the polygon
  smoothed over :data:`WINDOW` points on each side has such an outlier there, which finds gaps of a
  few spacings in noise of the size of the spacing (the gap is then the interval of the outlying run
  that reaches farthest along the smoothed direction);
* a grid's interval between rows i and i+1 is sparse if the median over the isoparametric curves of
  its length, each curve's lengths divided by their own median, is such an outlier among the rows'
  medians (the scale at least the sampling spread of a median of that many curves), and most curves'
  paper counts there exceed 1.  Lengths are measured in the surface's tangent plane (normal from the
  neighbouring cells, not the interval's own), so noise along the normal drops out, and an interval
  closer to the normal than to the tangent plane (a depth jump, a step in z) votes "typical".  A
  sparse interval gets the lower median over the curves of their paper counts.

So the robust rule never inserts more points than the paper's, and on the paper's Tables 1 and 2,
whose gaps are clear outliers, it inserts exactly the paper's points.
"""

from __future__ import annotations

import functools

import numpy as np

from .errors import FairsplineError

__all__ = [
    "ALPHA",
    "EXCESS",
    "METHODS",
    "RULES",
    "WINDOW",
    "adp_counts",
    "expand",
    "grid_adp_counts",
    "interval_lengths",
    "parameterize",
]

METHODS = ("chord", "centripetal", "uniform")
RULES = ("robust", "paper")

#: Expected number of false gaps per gap-free curve (per grid axis) whose chords are pure noise.
ALPHA = 0.01
#: Points on each side of an interval in the smoothed-polygon test of the robust curve rule.
WINDOW = 4
#: A gap is at least this many times the median interval: the paper's round-half-up threshold (an
#: interval of 1.5 mean intervals gets a point), against the median instead of the mean.
EXCESS = 1.5

_MAD_TO_SD = 1.482602218505602  # 1 / Phi^-1(3/4): the standard deviation of normal data from its MAD
_TIE = 1e-9  # lengths within 1e-9 of the median are rounding, not gaps (scale floor)
_CHUNK = 1 << 16  # cells per block of the grid passes (bounds their temporaries)


def check_method(method):
    if method not in METHODS:
        raise FairsplineError(f"parameterization is {method!r}; choose one of {', '.join(METHODS)}")
    return method


def check_rule(rule):
    if rule not in RULES:
        raise FairsplineError(
            f"ADP rule is {rule!r}; choose one of {', '.join(RULES)} ('paper' is the "
            f"paper's literal Fig. 2 rule, 'robust' inserts points only at real gaps)"
        )
    return rule


def interval_lengths(points, method="chord", axis=0):
    """Interval lengths along ``axis`` of an (..., dim) array of points (last axis = coordinates)."""
    check_method(method)
    d = np.linalg.norm(np.diff(points, axis=axis), axis=-1)
    if method == "centripetal":
        return np.sqrt(d)
    if method == "uniform":
        return np.ones_like(d)
    return d


def parameterize(points, method="chord"):
    """Cumulative parameters u_0 = 0, u_{i+1} = u_i + Δu_i of an (m, dim) point sequence."""
    return np.concatenate([[0.0], np.cumsum(interval_lengths(np.asarray(points, float), method))])


def _paper(lengths, average):
    """Step 3: n_i = max(1, round-half-up(Δu_i / Δu)); never 0 (repeated points)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(average > 0, lengths / average, 0.0)
    return np.maximum(1, np.floor(ratio + 0.5)).astype(np.int64)


@functools.cache
def _chi_standardisation(df):
    """Median and 1.4826 MAD of the chi distribution with df degrees of freedom (the length of a
    df-dimensional standard normal vector: an interval that is pure noise)."""
    from scipy.special import gammainc, gammaincinv

    cdf = lambda x: gammainc(df / 2, x * x / 2)
    med = float(np.sqrt(2 * gammaincinv(df / 2, 0.5)))
    lo, hi = 0.0, 10.0  # the MAD t: P(|X - med| < t) = 1/2, by bisection
    for _ in range(60):
        t = 0.5 * (lo + hi)
        lo, hi = (t, hi) if cdf(med + t) - cdf(max(med - t, 0.0)) < 0.5 else (lo, t)
    return med, _MAD_TO_SD * 0.5 * (lo + hi)


def _threshold(n, df):
    """The robust z-score, (x - median) / (1.4826 MAD), that n chi(df) samples exceed about ALPHA
    times in all: the outlier threshold for n lengths when they are pure noise, the heaviest tail
    they have.  The chi quantile at ALPHA / n, standardised, times 1 + 1/sqrt(n) for the sampling
    error of the median and MAD of n values (without it, 160 Rayleigh samples exceed the bare
    quantile 2% of the time, not 1%; tests/core/test_adp_rule.py measures the calibration)."""
    from scipy.special import gammainccinv

    med, s = _chi_standardisation(df)
    n = max(n, 1)
    return (float(np.sqrt(2 * gammainccinv(df / 2, ALPHA / n))) - med) / s * (1 + 1 / np.sqrt(n))


def _outliers(x, df, floor=0.0):
    """Where x stands out above the bulk of its values: by more than c * scale over their median (the
    scale 1.4826 MAD, at least ``floor`` and _TIE * median, c the :func:`_threshold` for x.size
    values), and by a factor of at least :data:`EXCESS`.  Also returns the median."""
    med = float(np.median(x))
    s = max(_MAD_TO_SD * float(np.median(np.abs(x - med))), _TIE * abs(med))
    return (x - med > _threshold(x.size, df) * np.maximum(s, floor)) & (x >= EXCESS * med), med


# --------------------------------------------------------------------------------------------
# Curves
# --------------------------------------------------------------------------------------------
def _curve_gaps(points, chord):
    """Intervals of a curve that are gaps (the robust rule's decision, from the chords)."""
    n, dim = chord.size, min(points.shape[1], 3)
    gaps, med = _outliers(chord, dim)
    k = WINDOW
    if n >= 4 * k:
        # mean interval vector over a triangular window of 2k - 1 intervals = (centroid of the k points
        # after the interval - centroid of the k points before) / k: noise shrinks by sqrt(k^3 / 2),
        # a gap of G spacings adds (G - 1) / k spacings at its own interval
        w = (k - np.abs(np.arange(1 - k, k))) / (k * k)

        def sm_rows(i0, i1):  # rows i0..i1-1 of the smoothed intervals, from intervals i0..i1+2k-3
            a = np.diff(points[i0 : i1 + 2 * k - 1], axis=0)
            return np.stack([np.convolve(a[:, j], w, mode="valid") for j in range(points.shape[1])], axis=1)

        # by blocks of intervals: no (n, dim) difference or smoothed arrays, only their lengths (one
        # block: the smoothed intervals kept for the runs below)
        smooth = np.empty(n - 2 * k + 2)
        whole = sm_rows(0, smooth.size) if smooth.size <= _CHUNK else None
        for i in range(0, smooth.size, _CHUNK):
            rows = whole if whole is not None else sm_rows(i, min(i + _CHUNK, smooth.size))
            smooth[i : i + _CHUNK] = np.linalg.norm(rows, axis=1)
        hit, _ = _outliers(smooth, dim)  # intervals k-1 .. n-k
        edges = np.flatnonzero(np.diff(np.concatenate([[0], hit.astype(np.int8), [0]])))
        for lo, hi in zip(edges[::2] + k - 1, edges[1::2] + k - 1):  # each outlying run: one gap,
            lo = 0 if lo == k - 1 else lo  # (a run cut off by the end of the smoothed range may
            hi = n if hi == n - k + 1 else hi  # come from a gap among the last k - 1 intervals)
            # at the interval reaching farthest along the smoothed direction (the chord's length less
            # its noise across the curve, which would otherwise let a neighbour outgrow the gap)
            r = np.clip(np.arange(lo, hi) - (k - 1), 0, smooth.size - 1)
            sm = whole[r] if whole is not None else sm_rows(int(r[0]), int(r[-1]) + 1)[r - r[0]]
            along = np.einsum("ij,ij->i", np.diff(points[lo : hi + 1], axis=0), sm) / np.maximum(smooth[r], 1e-300)
            j = lo + int(np.argmax(along))
            gaps[j] |= chord[j] >= EXCESS * med
    return gaps


def adp_counts(points, method="chord", *, rule="robust"):
    r"""Sub-interval count :math:`n_i` of each of the m - 1 intervals of a curve (:math:`n_i - 1` inserted).

    ``rule="paper"`` is the paper's Fig. 2: :math:`n_i = \max(1, \lfloor \Delta u_i/\Delta u + 1/2
    \rfloor)` with :math:`\Delta u_i` the interval lengths of ``method`` and :math:`\Delta u` their
    mean (steps 1-3; step 4, the uniform re-parameterization, is :func:`expand`).  ``rule="robust"``
    keeps that count only at gaps and is 1 elsewhere: an interval is a gap if its chord is an outlier
    against the median and MAD of the chords (with a threshold that grows with m so that a gap-free
    curve whose chords are noise gets a false gap with probability about :data:`ALPHA`), or if the
    polygon smoothed over :data:`WINDOW` points on each side has such an outlier there (then the
    outlying run's longest chord is the gap).  So noise of the size of the spacing inserts (almost)
    nothing, a gap of a few spacings is still found, and the paper's Tables 1 and 2 are unchanged.

    Parameters
    ----------
    points : (m, dim) array_like
        The curve's points in order.
    method : {"chord", "centripetal", "uniform"}
        The interval lengths :math:`\Delta u_i` of the count; gaps are judged on chords whatever the
        method.  ``"uniform"`` inserts nothing (all ones, returned at once).
    rule : {"robust", "paper"}
        Insert only at gaps (default), or the paper's literal rule.

    Returns
    -------
    (m - 1,) int64 array
        :math:`n_i \ge 1`; the robust counts never exceed the paper's.

    References
    ----------
    T. I. Vassilev, *Fair B-spline Interpolation and Approximation by Insertion of Additional Data
    Points*, "Parameterization and choice of the additional data points" and Fig. 2.
    """
    check_method(method)
    check_rule(rule)
    pts = np.asarray(points, float)
    if pts.ndim == 1:
        pts = pts[:, None]
    n = max(pts.shape[0] - 1, 0)
    if method == "uniform" or n < 2:
        return np.ones(n, np.int64)
    chord = np.empty(n)
    for i in range(0, n, _CHUNK):  # by blocks: no (m, dim) difference array
        chord[i : i + _CHUNK] = np.linalg.norm(np.diff(pts[i : i + _CHUNK + 1], axis=0), axis=1)
    lengths = np.sqrt(chord) if method == "centripetal" else chord
    counts = _paper(lengths, lengths.sum() / n)
    if rule == "paper" or not (counts > 1).any():
        return counts
    return np.where(_curve_gaps(pts, chord), counts, 1)


# --------------------------------------------------------------------------------------------
# Grids: isoparametric curves along axis 0 of g (n, c, dim), i.e. the columns of g
# --------------------------------------------------------------------------------------------
def _blocks(n_intervals, n_curves):
    step = max(1, _CHUNK // max(n_curves, 1))
    for i0 in range(0, n_intervals, step):
        yield i0, min(i0 + step, n_intervals)


def _measured(m, i0, i1):
    """Validity of intervals i0..i1-1 (both cells measured); None for a complete grid."""
    return None if m is None else (m[i0 + 1 : i1 + 1] & m[i0:i1])


def _differences(g, m, i0, i1):
    """Interval vectors i0..i1-1 of every curve, one (i1 - i0, c) array per coordinate, 0 where the
    interval is not valid (masked cells may hold anything), and the validity (None: all valid)."""
    ok = _measured(m, i0, i1)
    with np.errstate(invalid="ignore", over="ignore"):
        a = [g[i0 + 1 : i1 + 1, :, k] - g[i0:i1, :, k] for k in range(g.shape[2])]
    if ok is not None:
        for x in a:
            x[~ok] = 0.0
    return a, ok


def _norm(vectors):
    out = vectors[0] * vectors[0]
    for x in vectors[1:]:
        out += x * x
    return np.sqrt(out, out=out)


def _method_lengths(g, m, i0, i1, method):
    """Lengths of intervals i0..i1-1 on every curve (0 where not valid) and their validity."""
    a, ok = _differences(g, m, i0, i1)
    d = _norm(a)
    return (np.sqrt(d, out=d) if method == "centripetal" else d), ok


def _tangential_lengths(g, m, i0, i1):
    """Lengths of intervals i0..i1-1 in the surface's tangent plane; NaN where not valid, -1 where steep.

    The normal is the cross product of the along-curve direction from intervals i-2 and i+2 and the
    across direction at both ends of the interval (cells beside it, not its own), so noise along the
    normal drops out, and an interval closer to the normal than to the tangent plane (a depth jump or
    a step: on a sloped surface its tangential part would still grow with its height) is no evidence
    of sparse rows and is marked -1."""
    n, c, dim = g.shape
    B = i1 - i0
    if dim != 3 or c < 2:
        a, ok = _differences(g, m, i0, i1)
        E = _norm(a)
    else:
        lo, hi = max(i0 - 2, 0), min(i1 + 2, n - 1)  # intervals i0-2 .. i1+1, clipped
        A, okA = _differences(g, m, lo, hi)
        ext = []  # zero outside the grid (and if masked)
        for x in A:
            e = np.zeros((B + 4, c))
            e[lo - i0 + 2 : hi - i0 + 2] = x
            ext.append(e)
        a = [e[2 : B + 2] for e in ext]
        ok = None if okA is None else okA[i0 - lo : i0 - lo + B]
        # along-curve direction from intervals i-2 and i+2: they share no cell with interval i (whose
        # noise would otherwise tilt the normal towards it) and none with a step at i +- 1
        tu = [e[:B] + e[4:] for e in ext]
        del ext, A
        tv = []
        okF = None if m is None else (m[i0 : i1 + 1, 1:] & m[i0 : i1 + 1, :-1])
        with np.errstate(invalid="ignore", over="ignore"):
            for k in range(3):
                F = g[i0 : i1 + 1, 1:, k] - g[i0 : i1 + 1, :-1, k]  # across differences, rows i0 .. i1
                if okF is not None:
                    F[~okF] = 0.0
                T = np.zeros((B + 1, c))
                T[:, :-1] += F  # forward difference at each cell
                T[:, 1:] += F  # backward difference
                tv.append(T[:-1] + T[1:])  # at both ends of the interval
        del F, T
        nx = tu[1] * tv[2] - tu[2] * tv[1]
        ny = tu[2] * tv[0] - tu[0] * tv[2]
        nz = tu[0] * tv[1] - tu[1] * tv[0]
        del tu, tv
        an = a[0] * nx + a[1] * ny + a[2] * nz
        nn = nx * nx + ny * ny + nz * nz
        del nx, ny, nz
        E = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
        np.divide(an * an, nn, out=an, where=nn > 0)  # (a . n)^2 / |n|^2; a itself if no normal
        an[~(nn > 0)] = 0.0
        E -= an  # squared tangential part
        steep = an > E  # closer to the normal than to the tangent plane: a depth jump
        np.sqrt(np.maximum(E, 0.0, out=E), out=E)
        E[steep] = -1.0
    if ok is not None:
        E[~ok] = np.nan
    return E


def _lane_median(X, axis):
    """Median of each lane of X along ``axis`` ignoring NaN (NaN where a lane has none), and the count;
    in blocks of lanes, so the sorting copies stay small."""
    lanes = X.shape[1 - axis]
    med, count = np.empty(lanes), np.empty(lanes, np.int64)
    for j0, j1 in _blocks(lanes, X.shape[axis]):
        x = X[:, j0:j1] if axis == 0 else X[j0:j1].T  # lanes along axis 0
        k = np.isfinite(x).sum(axis=0)
        count[j0:j1] = k
        if k.min() == x.shape[0]:
            med[j0:j1] = np.median(x, axis=0)  # complete: partition, no sort
            continue
        S = np.sort(x, axis=0)  # NaN last
        lo, hi = np.maximum(k - 1, 0) // 2, np.minimum(k // 2, np.maximum(k - 1, 0))
        cols = np.arange(x.shape[1])
        med[j0:j1] = np.where(k > 0, 0.5 * (S[lo, cols] + S[hi, cols]), np.nan)
    return med, count


def _grid_paper(g, m, method):
    """The paper's counts (max over the curves) per interval, whether most of an interval's curves
    have a count of 2 or more (the only intervals the robust rule can insert in), and each curve's
    average interval."""
    n, c = g.shape[:2]
    total, valid = np.zeros(c), np.zeros(c, np.int64)
    for i0, i1 in _blocks(n - 1, c):
        d, ok = _method_lengths(g, m, i0, i1, method)
        total += d.sum(axis=0)
        valid += (i1 - i0) if ok is None else ok.sum(axis=0)
    average = np.divide(total, valid, out=np.zeros(c), where=valid > 0)
    paper, most = np.ones(n - 1, np.int64), np.zeros(n - 1, bool)
    for i0, i1 in _blocks(n - 1, c):
        d, ok = _method_lengths(g, m, i0, i1, method)
        k = _paper(d, average)
        if ok is not None:
            k[~ok] = 1
        paper[i0:i1] = k.max(axis=1)
        votes = c if ok is None else ok.sum(axis=1)
        most[i0:i1] = (k > 1).sum(axis=1) > votes // 2  # the lower median of the counts is > 1
    return paper, most, average


def _grid_robust(g, m, method, average, most):
    n, c = g.shape[:2]
    E = np.empty((n - 1, c))
    for i0, i1 in _blocks(n - 1, c):
        E[i0:i1] = _tangential_lengths(g, m, i0, i1)
    steep = E < 0
    E[steep] = np.nan
    med, _ = _lane_median(E, 0)  # each curve's typical interval
    bad = ~(med > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        E /= np.where(bad, np.nan, med)  # in place: lengths in the curve's units
    if bad.any():
        E[:, bad] = np.nan
    # the spread of one curve's intervals about its median (from at most ~2^20 of them: it only sets
    # the floor of the rows' scale below)
    dev = E.ravel()[:: max(1, E.size >> 20)]
    dev = np.abs(dev[np.isfinite(dev)] - 1.0)
    tau = _MAD_TO_SD * float(np.median(dev)) if dev.size else 0.0
    E[steep] = 1.0  # a depth jump votes "typical": it neither makes nor hides a sparse row
    del steep, dev
    rho, votes = _lane_median(E, 1)  # each row interval's typical length
    del E
    rows = np.flatnonzero(votes > 0)
    out = np.ones(n - 1, np.int64)
    if rows.size < 2:
        return out
    # the scale is at least the sampling spread of a median of `votes` curves (1.2533: the efficiency
    # of the median of normal data), so rows seen by few curves need a clearer excess
    outlying, _ = _outliers(rho[rows], 2, floor=1.2533 * tau / np.sqrt(votes[rows]))
    sparse = rows[outlying & most[rows]]
    for i in sparse:
        d, ok = _method_lengths(g, m, int(i), int(i) + 1, method)
        k = _paper(d[0], average)
        k = k[average > 0] if ok is None else k[ok[0] & (average > 0)]
        if k.size:
            out[i] = int(np.sort(k)[(k.size - 1) // 2])  # lower median over the curves
    return out


def grid_adp_counts(grid, mask=None, method="chord", axis=0, *, rule="robust"):
    r"""Per-interval sub-interval counts along ``axis`` of an (nu, nv, dim) grid.

    ``rule="paper"`` is the paper's §3: steps 1-3 of Fig. 2 on every isoparametric curve along
    ``axis`` (each with its own average :math:`\Delta u`, counting only intervals between two measured
    cells), and the maximum :math:`n_{i,max} = \max_j n_{ij}` over the curves.  ``rule="robust"``
    inserts rows only where the grid really has sparse rows: every curve's intervals are measured in
    the surface's tangent plane and divided by that curve's median; an interval is sparse if the
    median over the curves of that ratio is an outlier among the intervals' medians (as in
    :func:`adp_counts`, the scale at least the sampling spread of a median of that many curves) and
    most curves' paper counts there exceed 1; it then gets the lower median over its curves of the
    paper's counts :math:`n_{ij}`.  An interval closer to the surface normal than to its tangent plane
    (a depth jump, a step in z) votes "typical", so noise, depth jumps, steps across the whole grid and
    silhouettes insert nothing.

    Parameters
    ----------
    grid : (nu, nv, dim) array_like
        Grid points; cells where ``mask`` is False are never read (they may hold NaN).
    mask : (nu, nv) bool array_like, optional
        True where measured; None for a complete grid.
    method : {"chord", "centripetal", "uniform"}
        Interval lengths of the count; ``"uniform"`` inserts nothing (all ones, returned at once).
    axis : {0, 1}
        0: counts between rows (along u, over the columns), 1: between columns (along v).
    rule : {"robust", "paper"}
        Insert only at sparse rows (default), or the paper's literal maximum rule.

    Returns
    -------
    (grid.shape[axis] - 1,) int64 array
        :math:`n_i \ge 1`; the robust counts never exceed the paper's.

    Notes
    -----
    Both rules work in blocks of rows (2^16 cells), so no copy of the grid is made: the paper's rule
    keeps only per-curve sums, the robust rule in addition one float per interval (a third of the
    grid) when most curves' paper counts exceed 1 somewhere, and returns early otherwise.

    References
    ----------
    T. I. Vassilev, *Fair B-spline Interpolation and Approximation by Insertion of Additional Data
    Points*, "Parameterization and choice of degrees of freedom" (§3) and Fig. 2.
    """
    check_method(method)
    check_rule(rule)
    if axis not in (0, 1):
        raise FairsplineError(f"axis is {axis!r}; give 0 (between rows, along u) or 1 (between columns, along v)")
    g = np.asarray(grid, float)
    if g.ndim != 3:
        raise FairsplineError(f"grid has shape {g.shape}; give an (nu, nv, dim) array")
    m = None if mask is None else np.asarray(mask, bool)
    if m is not None and m.shape != g.shape[:2]:
        raise FairsplineError(f"mask has shape {m.shape}, the grid {g.shape[:2]}; give one flag per cell")
    if m is not None and m.all():
        m = None
    g = np.moveaxis(g, axis, 0)
    m = None if m is None else np.moveaxis(m, axis, 0)
    n, c = g.shape[:2]
    if method == "uniform" or n < 3 or c == 0:
        return np.ones(max(n - 1, 0), np.int64)
    paper, most, average = _grid_paper(g, m, method)
    if rule == "paper":
        return paper
    if not most.any():  # no interval where most curves' paper counts exceed 1: nothing to insert
        return np.ones(n - 1, np.int64)
    return np.minimum(_grid_robust(g, m, method, average, most), paper)


def expand(counts):
    """Positions of the measured points in the extended sequence, and its length N.

    ``counts`` are the n_i of the m-1 intervals; measured point i lands at index sum(counts[:i]).
    """
    counts = np.asarray(counts, np.int64)
    pos = np.concatenate([[0], np.cumsum(counts)])
    return pos, int(pos[-1]) + 1


def _point_array(points):
    """``points`` as a finite (m, dim) float array (a 1-D array is m points of dimension 1), else a
    FairsplineError saying what is wrong.  How many points are enough is the caller's to say."""
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise FairsplineError("points must be an (m, dim) array of numbers") from None
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[1] < 1:
        raise FairsplineError(f"points has shape {p.shape}; give an (m, dim) array, one point per row")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FairsplineError(
            f"point {i} is {p[i].tolist()}: coordinates must be finite; remove or repair "
            f"the {int(bad.sum())} non-finite point(s)"
        )
    return p

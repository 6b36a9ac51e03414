r"""The noise level of a curve or a scan grid, from differences on its lattice (for ``tolerance="auto"``).

A k-th difference of neighbouring points, :math:`\Delta^k p_s = \sum_{r=0}^{k} (-1)^{k-r}\binom{k}{r}
p_{s+r}`, turns independent noise of variance :math:`\sigma^2` into noise of variance
:math:`\binom{2k}{k}\sigma^2` (:math:`6\sigma^2` for k = 2, :math:`20\sigma^2` for k = 3), while the
underlying smooth shape contributes only :math:`h^k p^{(k)}` at spacing h.  Second differences keep the curvature at
scan resolution (:math:`h^2\kappa` along the normal).  Here odd (third, by default) differences are taken and
projected onto the normal (a curve's normal space, a grid's surface normal) at the stencil's centre:

* on a uniformly sampled circle, and on a sphere or cylinder sampled along great or small circles and
  rulings, an odd difference is exactly tangential, so its normal part is pure noise; on other smooth
  shapes what remains is :math:`O(h^3)` (a derivative of the curvature), and uneven spacing along the
  lattice (tangential by nature) drops out with the projection;
* the normal comes from points outside the stencil (the tangent through the points :data:`REACH`
  beyond its ends; for grids the across direction from the lattice lines :data:`REACH` to either
  side), so it is independent of the stencil's noise and projecting does not bias the spread (noise
  only along the normal, of the size of the spacing, tilts the estimated normal: 5-7% low there);
  where the noise is not far below the tangents' length (a height field on a fine lattice), the
  reach grows until the tangents are :data:`TILT` noise widths long;
* the scale is the median of the projected magnitudes (a MAD about zero), so a few outliers, edges and
  creases move it little.

The result is the standard deviation of the noise along the normal, in the data's units (scaling the
data scales it; moving or turning it changes nothing): for isotropic noise that is the per-coordinate
standard deviation, for range noise along the surface normal its standard deviation.  The RMS
distance of isotropic noise from the truth is that times the square root of the dimension; noise
along one axis of a grid that is steep in its own units (a height field on unit cells with z in
metres) has a smaller normal part than its SD.  Large grids use every s-th lattice line, at most
:data:`SAMPLES` stencils per direction.

References
----------
T. Gasser, L. Sroka and C. Jennen-Steinmetz, *Residual variance and residual pattern in nonlinear
regression*, Biometrika 73 (1986) 625-633 (difference-based variance estimators).
J. Immerkær, *Fast noise variance estimation*, Computer Vision and Image Understanding 64 (1996)
300-302 (differences on an image lattice).
P. J. Rousseeuw and C. Croux, *Alternatives to the median absolute deviation*, JASA 88 (1993)
1273-1283 (the MAD as a robust scale).
"""

from __future__ import annotations

from math import comb

import numpy as np

from .errors import FairsplineError
from .parameterize import _point_array

__all__ = [
    "MIN_SAMPLES",
    "REACH",
    "SAMPLES",
    "estimate_noise_curve",
    "estimate_noise_directions",
    "estimate_noise_grid",
]

#: Fewest difference samples an estimate is made from (below, a FairsplineError).
MIN_SAMPLES = 8

_CHUNK = 1 << 16  # cells per block of the grid pass (bounds its temporaries)
#: Reach of the tangents that make the grid normal: cells beyond the stencil's ends, lines to the sides.
REACH = 2
#: Least length of the grid normal's tangents, in noise widths: where the noise is not that far below
#: the tangents (a fine lattice under coarse noise), the reach grows (up to MAX_REACH).
TILT = 8.0
MAX_REACH = 64
#: Stencils per lattice direction beyond which only every s-th line is used (sampling error of the
#: median of 2^18 values: ~0.3%).
SAMPLES = 1 << 18


def _check_order(order):
    if not isinstance(order, (int, np.integer)) or isinstance(order, bool) or not 1 <= order <= 8:
        raise FairsplineError(
            f"order is {order!r}; give the difference order as an integer from 1 to 8 "
            f"(3, the default, is unbiased on circles, spheres and cylinders)"
        )
    return int(order)


# the medians of chi-square with 1 (a grid's, a plane curve's) and 2 (a space curve's) degrees of freedom, as
# scipy.special.gammaincinv gives them (tests/core/test_noise.py compares): importing scipy.special costs more
# than a 10^6-cell estimate
_CHI2_MEDIANS = {1: 0.454936423119572, 2: 1.386294361119891}


def _chi2_median(dof):
    """The median of chi-square with ``dof`` degrees of freedom, :math:`2 P^{-1}(dof/2, 1/2)`."""
    if dof in _CHI2_MEDIANS:
        return _CHI2_MEDIANS[dof]
    from scipy.special import gammaincinv

    return float(2 * gammaincinv(dof / 2, 0.5))


def _scale(norms, dof, k):
    """sigma from the magnitudes of the projected k-th differences (``dof`` noise components each)."""
    return float(np.median(norms)) / np.sqrt(comb(2 * k, k) * _chi2_median(dof))


def estimate_noise_curve(points, *, order=3):
    r"""Standard deviation of the noise of a sampled curve, from its normal k-th differences.

    The k-th difference of each k + 1 consecutive points is projected onto the normal space of the
    tangent :math:`p_{s+k+w} - p_{s-w}` through the points :data:`REACH` (w) beyond its ends; under
    independent noise its normal part has :math:`\binom{2k}{k}\sigma^2` variance in each of the
    dim - 1 normal directions, so :math:`\hat\sigma = \mathrm{median}\,|v| / \sqrt{\binom{2k}{k}\,
    \mathrm{median}(\chi^2_{dim-1})}`.  With one coordinate the difference itself is used.

    Parameters
    ----------
    points : (m, dim) array_like
        The curve's points in order (at least order + 2 REACH + MIN_SAMPLES); finite.
    order : int, optional
        Difference order k (default 3: odd orders are tangential on circles, so unbiased there).

    Returns
    -------
    float
        The noise's standard deviation across the curve, in the points' units (for isotropic noise,
        per coordinate).

    Raises
    ------
    FairsplineError
        Too few points, non-finite coordinates or a bad order.

    References
    ----------
    T. Gasser, L. Sroka and C. Jennen-Steinmetz, Biometrika 73 (1986) 625-633.
    """
    k = _check_order(order)
    p = _point_array(points)
    m, dim = p.shape
    w = REACH
    S = m - k - 2 * w  # stencils s = w .. m-1-k-w
    if S < MIN_SAMPLES:
        raise FairsplineError(
            f"{m} point(s): estimating the noise from order-{k} differences needs at least "
            f"{k + 2 * w + MIN_SAMPLES} points; give more points, or give the tolerance "
            f"explicitly"
        )
    d = np.diff(p, n=k, axis=0)[w : w + S]
    if dim == 1:
        return _scale(np.abs(d[:, 0]), 1, k)
    t = p[k + 2 * w :] - p[:S]  # p_{s+k+w} - p_{s-w}
    tt = np.einsum("ij,ij->i", t, t)
    keep = tt > 0
    if keep.sum() < MIN_SAMPLES:
        raise FairsplineError(
            f"only {int(keep.sum())} difference stencil(s) with a tangent (the points repeat): "
            f"too few to estimate the noise (need {MIN_SAMPLES}); give distinct points, or "
            f"give the tolerance explicitly"
        )
    d, t, tt = d[keep], t[keep], tt[keep]
    v = d - (np.einsum("ij,ij->i", d, t) / tt)[:, None] * t  # normal part
    return _scale(np.sqrt(np.einsum("ij,ij->i", v, v)), dim - 1, k)


def _grid_samples(g, m, k, w, with_lengths=False):
    """|normal part| of the k-th differences along axis 0 of g (n, c, 3), valid stencils only, on every
    line or, for large grids, on every s-th line (at most ~SAMPLES stencils); the normal's tangents
    reach w cells beyond the stencil (along) and w lines to either side (across).  ``with_lengths``:
    also the along tangents' lengths |p_{s+k+w} - p_{s-w}| of those stencils."""
    n, c = g.shape[:2]
    S = n - k - 2 * w  # stencil starts s = w .. n-1-k-w
    if S < 1 or c < 2 * w + 1:
        return (np.empty(0), np.empty(0)) if with_lengths else np.empty(0)
    stride = max(1, -(-S * (c - 2 * w) // SAMPLES))
    J = slice(w, c - w, stride)  # the lines used
    right, left = slice(2 * w, c, stride), slice(0, c - 2 * w, stride)
    mid = sorted({k // 2, (k + 1) // 2})  # the stencil's middle cell(s), offsets from its start
    nj = len(range(w, c - w, stride))
    out = np.empty(S * nj)
    lengths = np.empty(S * nj) if with_lengths else None
    used = 0
    step = max(1, _CHUNK // nj)
    for s0 in range(w, w + S, step):
        s1 = min(s0 + step, w + S)
        B = s1 - s0
        with np.errstate(invalid="ignore", over="ignore"):
            d = np.diff(g[s0 : s1 + k, J], n=k, axis=0)  # stencils s0 .. s1-1
            tu = g[s0 + k + w : s1 + k + w, J] - g[s0 - w : s1 - w, J]  # p_{s+k+w} - p_{s-w}
            tv = g[s0 + mid[0] : s1 + mid[0], right] - g[s0 + mid[0] : s1 + mid[0], left]
            for o in mid[1:]:
                tv += g[s0 + o : s1 + o, right] - g[s0 + o : s1 + o, left]
            nrm = np.cross(tu, tv)
            if lengths is not None:
                tlen = np.sqrt(np.einsum("ijk,ijk->ij", tu, tu))
            del tu, tv
            nn = np.einsum("ijk,ijk->ij", nrm, nrm)
            z = np.einsum("ijk,ijk->ij", d, nrm)
        ok = nn > 0
        if m is not None:
            for r in [*range(k + 1), -w, k + w]:  # stencil and along-tangent cells
                ok &= m[s0 + r : s0 + r + B, J]
            for o in mid:  # across neighbours of the middle
                ok &= m[s0 + o : s1 + o, right] & m[s0 + o : s1 + o, left]
        z = np.abs(z[ok]) / np.sqrt(nn[ok])
        out[used : used + z.size] = z
        if lengths is not None:
            lengths[used : used + z.size] = tlen[ok]
        used += z.size
    if lengths is not None:
        return out[:used], lengths[:used]
    return out[:used]


def estimate_noise_grid(grid, mask=None, *, order=3):
    r"""Standard deviation of a scan grid's noise along the surface normal, from lattice differences.

    Along every lattice line (both directions), the k-th difference of each k + 1 consecutive measured
    cells is projected onto the surface normal at the stencil's centre, the normal being the cross
    product of the tangent through the two cells beyond the stencil's ends and the across tangent
    through the neighbouring lines (cells outside the stencil, so the normal does not share its
    noise).  Stencils that touch a masked cell, or whose normal does, are left out.  With
    :math:`z` the projected differences, :math:`\hat\sigma = \mathrm{median}|z| / (0.6745\sqrt{\binom{2k}{k}})`.

    Parameters
    ----------
    grid : (nu, nv, 3) array_like
        Grid points; cells where ``mask`` is False are never read (they may hold NaN).
    mask : (nu, nv) bool array_like, optional
        True where measured; None for a complete grid (then every cell must be finite).
    order : int, optional
        Difference order k (default 3).

    Returns
    -------
    float
        The noise's standard deviation along the normal, in the grid's units (for isotropic noise, the
        per-coordinate standard deviation).

    Raises
    ------
    FairsplineError
        Fewer than :data:`MIN_SAMPLES` usable stencils, a grid that is not (nu, nv, 3), a mask of the
        wrong shape, non-finite measured cells or a bad order.

    References
    ----------
    J. Immerkær, Computer Vision and Image Understanding 64 (1996) 300-302; T. Gasser, L. Sroka and
    C. Jennen-Steinmetz, Biometrika 73 (1986) 625-633.
    """
    k = _check_order(order)
    try:
        g = np.asarray(grid, dtype=float)
    except (TypeError, ValueError):
        raise FairsplineError("grid must be an (nu, nv, 3) array of numbers") from None
    if g.ndim != 3 or g.shape[2] != 3:
        raise FairsplineError(f"grid has shape {g.shape}; give an (nu, nv, 3) array of points")
    m = None if mask is None else np.asarray(mask, dtype=bool)
    if m is not None and m.shape != g.shape[:2]:
        raise FairsplineError(f"mask has shape {m.shape}, the grid {g.shape[:2]}; give one flag per cell")
    if m is not None and m.all():
        m = None
    finite = np.isfinite(g).all(axis=2)
    bad = ~finite if m is None else (m & ~finite)
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise FairsplineError(
            f"grid cell ({i}, {j}) is {g[i, j].tolist()} but counts as measured; coordinates "
            f"must be finite — set mask False there ({int(bad.sum())} such cells)"
        )
    del finite, bad
    w, z, sigma = REACH, None, None
    while True:
        got = [
            _grid_samples(np.moveaxis(g, a, 0), None if m is None else np.moveaxis(m, a, 0), k, w, True) for a in (0, 1)
        ]
        zw = np.concatenate([zz for zz, _ in got])
        if zw.size < MIN_SAMPLES:
            break  # the reach outgrew the grid (or its measured runs): the last estimate stands
        z, sigma = zw, _scale(zw, 1, k)
        # noise comparable with the tangents' lengths tilts the normal at random, and the projection
        # then under-reads the noise (a height field on a fine lattice: 65 % low with noise 10 times the
        # spacing).  Reach farther, until the shorter direction's median tangent is TILT noise widths
        # long (a tilt under 1/6 rad: cos > 0.985); scans, whose noise is far below the spacing, stop
        # here at REACH
        short = min(float(np.median(t)) if t.size else np.inf for _, t in got)
        if not sigma > 0 or short >= TILT * sigma or w >= MAX_REACH:
            break
        w = min(MAX_REACH, max(2 * w, int(np.ceil(w * TILT * sigma / max(short, 1e-300)))))
    if z is None:
        raise FairsplineError(
            f"only {zw.size} usable stencil(s) of {k + 3} consecutive measured cells with measured "
            f"neighbours: too few to estimate the noise (need {MIN_SAMPLES}); give a larger "
            f"grid, or give the tolerance explicitly"
        )
    return sigma


def estimate_noise_directions(grid, mask=None, *, order=3):
    r"""The noise's standard deviation along the surface normal from each lattice direction's differences
    alone: :math:`(\hat\sigma_u, \hat\sigma_v)`.

    As :func:`estimate_noise_grid`, but the projected k-th differences along u (axis 0) and along v
    (axis 1) each give their own :math:`\hat\sigma = \mathrm{median}|z| / (0.6745\sqrt{\binom{2k}{k}})`,
    with the normal's tangents at :data:`REACH` (a scan's noise is far below its spacing).  Independent
    noise gives the same value both ways; noise correlated along one direction (scanner stripes: an
    offset shared by the cells of a line) drops out of the differences along it, so that direction reads
    lower.

    Parameters
    ----------
    grid : (nu, nv, 3) array_like
        Grid points; cells where ``mask`` is False are never read.
    mask : (nu, nv) bool array_like, optional
        True where measured; None for a complete grid.
    order : int, optional
        Difference order k (default 3).

    Returns
    -------
    (float, float)
        :math:`(\hat\sigma_u, \hat\sigma_v)` in the grid's units; NaN for a direction with fewer than
        :data:`MIN_SAMPLES` usable stencils.

    Raises
    ------
    FairsplineError
        A grid that is not (nu, nv, 3), a mask of the wrong shape, non-finite measured cells or a bad order.
    """
    k = _check_order(order)
    g = np.asarray(grid, dtype=float)
    if g.ndim != 3 or g.shape[2] != 3:
        raise FairsplineError(f"grid has shape {g.shape}; give an (nu, nv, 3) array of points")
    m = np.ones(g.shape[:2], bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != g.shape[:2]:
        raise FairsplineError(f"mask has shape {m.shape}, the grid {g.shape[:2]}; give one flag per cell")
    if not np.isfinite(g[m]).all():
        raise FairsplineError("measured grid cells must have finite coordinates; set mask False where they do not")
    out = []
    for a in (0, 1):
        z = _grid_samples(np.moveaxis(g, a, 0), np.moveaxis(m, a, 0), k, REACH)
        out.append(_scale(z, 1, k) if z.size >= MIN_SAMPLES else float("nan"))
    return out[0], out[1]

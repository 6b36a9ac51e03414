r"""Scanner stripes: noise correlated along one lattice direction, and the bending weights that follow it.

A range scanner sweeps its lattice one line at a time, and what is left of its noise after a fair fit is
often correlated along one lattice direction more than along the other: stripes, which an isotropic energy
smooths no more across than along.  The thin-plate functional with per-direction bending weights,

.. math:: \beta_u |w_{uu}|^2 + 2\sqrt{\beta_u\beta_v}\,|w_{uv}|^2 + \beta_v |w_{vv}|^2,

is the isotropic one in the stretched parameter :math:`u' = (\beta_v/\beta_u)^{1/4} u`, up to a constant
factor: with the ratio :math:`r = \beta_v / \beta_u` the fit smooths over :math:`r^{1/4}` times as many
cells along v as along u (a smoothing spline's equivalent kernel has a width proportional to the fourth
root of its bending weight; Silverman 1984).

The ratio is chosen from the noise each lattice direction's differences see
(:func:`~fairspline.core.noise.estimate_noise_directions`): a scan line's own error (an offset shared by
its cells) drops out of the differences along the line and adds to those across it, so the direction
across the stripes reads noisier.  A smoothing spline's weight grows with the noise variance it has to
remove, so the bending weight of each direction is taken proportional to that direction's noise
variance, :math:`r = \hat\sigma_v^2 / \hat\sigma_u^2` (:func:`stripe_ratio`).  :func:`directional_beta`
splits a ratio over the two bending weights keeping their geometric mean, so the twist term and the scale
of the energy (which the tolerance search sets through :math:`\lambda`) are unchanged.
:func:`residual_correlation` measures what a fit left along each direction.

References
----------
B. W. Silverman, *Spline smoothing: the equivalent variable kernel method*, Annals of Statistics 12
(1984) 898-916.
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = ["MAX_RATIO", "check_anisotropy", "directional_beta", "residual_correlation", "stripe_ratio"]

#: The largest bending ratio (either way) :func:`stripe_ratio` returns: 4 smooths over sqrt(2) times the
#: cells along one direction as along the other (the fourth root).  On planted line offsets 20 times the
#: variance of the white noise, the unclamped ratio (1/16 and beyond) came out further from the truth than
#: 1/4 did, and on one seed further than the isotropic fit.
MAX_RATIO = 4.0
# residuals beyond this many robust standard deviations (features the fit smoothed, step edges) are
# clipped before correlating, so that a few wide bands do not decide the correlation
_CLIP = 3.0


def check_anisotropy(anisotropy):
    """The ``anisotropy`` argument checked.

    Parameters
    ----------
    anisotropy : float or str
        The bending ratio beta_v / beta_u (> 0), or "auto" (any case, spaces ignored).

    Returns
    -------
    float or "auto"

    Raises
    ------
    FairsplineError
        Anything else (0, a negative or non-finite number, another word).
    """
    if isinstance(anisotropy, str):
        if anisotropy.strip().lower() == "auto":
            return "auto"
    else:
        try:
            r = float(anisotropy)
        except (TypeError, ValueError):
            r = np.nan
        if np.isfinite(r) and r > 0:
            return r
    raise FairsplineError(
        f"anisotropy={anisotropy!r}: give 'auto' (the ratio from the scan's stripes), or the ratio of the "
        f"bending weight along v to that along u, a number > 0 (1: the isotropic energy)"
    )


def directional_beta(beta, ratio):
    r"""Bending weights :math:`(\beta_u / \sqrt r, \beta_v \sqrt r)`: their ratio multiplied by ``ratio``,
    their geometric mean (the twist term's :math:`\sqrt{\beta_u\beta_v}`) unchanged.

    Parameters
    ----------
    beta : (float, float)
        The bending weights along u and v.
    ratio : float
        > 0; 1 leaves them as they are.

    Returns
    -------
    (float, float)
    """
    s = float(np.sqrt(ratio))
    return (float(beta[0]) / s, float(beta[1]) * s)


def residual_correlation(residual, mask):
    r"""Lag-one correlations :math:`(\rho_u, \rho_v)` of a residual field along each lattice direction.

    :math:`\rho_d = \sum r_c r_{c+e_d} / \sqrt{\sum r_c^2 \sum r_{c+e_d}^2}` over the pairs of neighbouring
    cells that are both in ``mask`` (the residual's mean taken as zero, as a fit's is), after clipping the
    residual at :data:`_CLIP` robust standard deviations (1.4826 times the median absolute value).

    Parameters
    ----------
    residual : (nu, nv) array_like
        The signed residual (e.g. along the surface normal).
    mask : (nu, nv) bool array_like
        The cells that count.

    Returns
    -------
    (float, float)
        The correlations along u (axis 0) and along v (axis 1); 0 along a direction with no pair.
    """
    r = np.asarray(residual, float)
    m = np.asarray(mask, bool) & np.isfinite(r)
    if not m.any():
        return 0.0, 0.0
    s = 1.4826 * float(np.median(np.abs(r[m])))
    x = np.where(m, np.clip(r, -_CLIP * s, _CLIP * s) if s > 0 else r, 0.0)
    out = []
    for a in (0, 1):
        x0, x1 = np.moveaxis(x, a, 0)[:-1], np.moveaxis(x, a, 0)[1:]
        ok = np.moveaxis(m, a, 0)[:-1] & np.moveaxis(m, a, 0)[1:]
        p, q = x0[ok], x1[ok]
        den = float(np.sqrt(np.dot(p, p) * np.dot(q, q)))
        out.append(float(np.dot(p, q)) / den if den > 0 else 0.0)
    return out[0], out[1]


def stripe_ratio(sigma_u, sigma_v):
    r"""The bending ratio :math:`\beta_v/\beta_u = \hat\sigma_v^2 / \hat\sigma_u^2` from the noise along
    each lattice direction (see the module docstring), clamped to [1/:data:`MAX_RATIO`, :data:`MAX_RATIO`];
    1 where either estimate is missing (NaN) or zero.

    Parameters
    ----------
    sigma_u, sigma_v : float
        The noise seen by the differences along u and along v
        (:func:`~fairspline.core.noise.estimate_noise_directions`).

    Returns
    -------
    float
        < 1 where the differences along u are noisier (the stripes vary along u: bend more along u), > 1
        along v.
    """
    su, sv = float(sigma_u), float(sigma_v)
    if not (np.isfinite(su) and np.isfinite(sv) and su > 0 and sv > 0):
        return 1.0
    return float(np.clip((sv / su) ** 2, 1.0 / MAX_RATIO, MAX_RATIO))

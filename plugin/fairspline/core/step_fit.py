# SPDX-License-Identifier: GPL-3.0-or-later
r"""Each side of an occlusion step fitted by its own data.

A tensor-product spline is :math:`C^{p-1}` everywhere, so across a depth step between lattice neighbours it
can only ramp, and the ramp pulls the fit on both sides for a few cells (face000: a median 0.16 mm from the
measured cells within a cell of a step against 0.017 mm elsewhere, and most of the largest dihedral angles
of the output there).  The step itself is not output (:func:`fairspline.scan.step_cuts`); what stays is
the bend on each side.  :func:`step_correction` removes it: on the cells within a band around the steps it
finds the correction :math:`C` of the fit :math:`S` that minimises the same penalised functional as the
smoothed fit (:mod:`fairspline.core.smoothing`),

.. math:: \sum_{c} w_c\,|R_c - C_c|^2 + \lambda\,E_h(C), \qquad R = P - S,

with :math:`E_h` the thin-plate energy of the fit in finite differences on the cell lattice (cell spacings
:math:`h_u, h_v` in the spline's knot units, so :math:`\lambda` weighs it as it weighs the spline's
energy), *without the difference terms that cross a step*: nothing couples the two sides, and each is
fitted by its own data.  :math:`C = 0` outside the band, so :math:`S + C` joins :math:`S` smoothly
where the band ends.  A stencil reaching a cell outside the domain (the scan's exterior, a shadow) is
dropped, so the output's border is a free boundary, not pinned to anything.
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = ["step_correction", "STEP_BAND"]

#: Cells on each side of a step that the correction may move: face000's fit departs from its data for 3-5
#: cells beside a step (its smoothing reaches that far at about 1.7 cells a segment).
STEP_BAND = 8


def _stencils(shape, blocked_u, blocked_v, domain):
    """Finite-difference stencils on the (nu, nv) lattice as (name, cells (k, s) flat indices, coefficients
    (s,)), only those whose cells all lie in ``domain`` and whose lattice edges cross no step."""
    nu, nv = shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    dom = domain
    out = []
    # first differences along u: edge (i, j)-(i+1, j)
    ok = dom[:-1] & dom[1:] & ~blocked_u
    out.append(("u", np.stack([idx[:-1][ok], idx[1:][ok]], 1), np.array([-1.0, 1.0])))
    ok = dom[:, :-1] & dom[:, 1:] & ~blocked_v
    out.append(("v", np.stack([idx[:, :-1][ok], idx[:, 1:][ok]], 1), np.array([-1.0, 1.0])))
    # second differences along u centred at (i, j): edges (i-1, j)-(i, j) and (i, j)-(i+1, j)
    ok = dom[:-2] & dom[1:-1] & dom[2:] & ~blocked_u[:-1] & ~blocked_u[1:]
    out.append(("uu", np.stack([idx[:-2][ok], idx[1:-1][ok], idx[2:][ok]], 1), np.array([1.0, -2.0, 1.0])))
    ok = dom[:, :-2] & dom[:, 1:-1] & dom[:, 2:] & ~blocked_v[:, :-1] & ~blocked_v[:, 1:]
    out.append(("vv", np.stack([idx[:, :-2][ok], idx[:, 1:-1][ok], idx[:, 2:][ok]], 1), np.array([1.0, -2.0, 1.0])))
    # the mixed difference of quad (i, j): its four edges
    q = dom[:-1, :-1] & dom[1:, :-1] & dom[:-1, 1:] & dom[1:, 1:]
    q &= ~blocked_u[:, :-1] & ~blocked_u[:, 1:] & ~blocked_v[:-1] & ~blocked_v[1:]
    cells = np.stack([idx[:-1, :-1][q], idx[1:, :-1][q], idx[:-1, 1:][q], idx[1:, 1:][q]], 1)
    out.append(("uv", cells, np.array([1.0, -1.0, -1.0, 1.0])))
    return out


def step_correction(
    values, fit, weight, blocked_u, blocked_v, band, domain, smoothing, spacing, alpha=(0.01, 0.01), beta=(1.0, 1.0)
):
    r"""The correction :math:`C` of a smoothed fit near occlusion steps (see the module's text).

    Parameters
    ----------
    values : (nu, nv, dim) array_like
        The data at every cell (read only where ``weight`` > 0).
    fit : (nu, nv, dim) array_like
        The fit :math:`S` at every cell (read in the band and where a stencil reaches from it).
    weight : (nu, nv) array_like
        Weight of each cell's data: 1 for a measured cell, 0 for an unmeasured or rejected one.
    blocked_u, blocked_v : (nu - 1, nv) and (nu, nv - 1) bool array_like
        Lattice edges (i, j)-(i+1, j) and (i, j)-(i, j+1) that cross a step.
    band : (nu, nv) bool array_like
        The cells the correction may move (it is 0 elsewhere).
    domain : (nu, nv) bool array_like
        The cells of the surface (the footprint and the measured cells); stencils leaving it are dropped.
    smoothing : float
        :math:`\lambda` of the fit.
    spacing : (float, float)
        Cell spacings :math:`h_u, h_v` in knot units (segments per cell interval).
    alpha, beta : (float, float)
        The thin-plate weights of the fit: the energy is
        :math:`\sum \alpha_u h_v/h_u\,|\Delta_u C|^2 + \alpha_v h_u/h_v\,|\Delta_v C|^2 + \beta_u h_v/h_u^3\,
        |\Delta_{uu} C|^2 + 2\sqrt{\beta_u\beta_v}/(h_u h_v)\,|\Delta_{uv} C|^2 + \beta_v h_u/h_v^3\,
        |\Delta_{vv} C|^2`, the spline's thin-plate integral with derivatives as differences over the cells.

    Returns
    -------
    (nu, nv, dim) ndarray
        :math:`C`, 0 outside ``band``.

    Raises
    ------
    FairsplineError
        Arrays of mismatched shapes, or a negative smoothing or spacing.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    P = np.asarray(values, float)
    S = np.asarray(fit, float)
    w = np.asarray(weight, float)
    band, domain = np.asarray(band, bool), np.asarray(domain, bool)
    bu, bv = np.asarray(blocked_u, bool), np.asarray(blocked_v, bool)
    nu, nv = w.shape
    if P.shape[:2] != (nu, nv) or S.shape != P.shape or band.shape != (nu, nv) or domain.shape != (nu, nv):
        raise FairsplineError(
            f"values {P.shape}, fit {S.shape}, weight {w.shape}, band {band.shape}: give one value per cell"
        )
    if bu.shape != (nu - 1, nv) or bv.shape != (nu, nv - 1):
        raise FairsplineError(f"blocked edges {bu.shape}, {bv.shape}: give ({nu - 1}, {nv}) and ({nu}, {nv - 1})")
    hu, hv = (float(h) for h in spacing)
    lam = float(smoothing)
    if not (hu > 0 and hv > 0 and lam >= 0):
        raise FairsplineError(f"spacing {spacing!r} and smoothing {smoothing!r} must be > 0 and >= 0")
    out = np.zeros(P.shape)
    dim = P.shape[2]
    Sf = S.reshape(nu * nv, dim)
    free = band & domain
    if not free.any():
        return out
    (au, av), (bbu, bbv) = alpha, beta
    coef = {
        "u": au * hv / hu,
        "v": av * hu / hv,
        "uu": bbu * hv / hu**3,
        "vv": bbv * hu / hv**3,
        "uv": 2.0 * np.sqrt(bbu * bbv) / (hu * hv),
    }
    unknown = np.flatnonzero(free.ravel())
    col = np.full(nu * nv, -1, np.int64)
    col[unknown] = np.arange(unknown.size)
    n = unknown.size
    A = sp.diags(w.ravel()[unknown])
    wu = w.ravel()[unknown, None]
    rhs = np.where(wu > 0, wu * P.reshape(nu * nv, dim)[unknown], 0.0)  # whatever an unweighted cell holds
    for name, cells, c in _stencils((nu, nv), bu, bv, domain):
        if not coef[name] or not len(cells):
            continue
        touch = (col[cells] >= 0).any(1)  # a stencil of fixed (zero) cells only adds nothing
        cells = cells[touch]
        k = np.repeat(np.arange(len(cells)), cells.shape[1])
        j = col[cells].ravel()
        val = np.tile(c, len(cells))
        keep = j >= 0
        D = sp.csr_matrix((val[keep], (k[keep], j[keep])), shape=(len(cells), n))
        # the fixed cells (outside the band) hold the fit: their part of each stencil goes to the right side
        fixed = np.zeros((len(cells), dim))
        np.add.at(fixed, k[~keep], val[~keep, None] * Sf[cells.ravel()[~keep]])
        A = A + (lam * coef[name]) * (D.T @ D)
        rhs -= (lam * coef[name]) * (D.T @ fixed)
    A = A.tocsc()
    # solved for C = Y - S (small beside the coordinates); a shift far below the energy, pulling C to 0, keeps
    # A definite on a piece of the band that holds no data and no stencil
    A = A + sp.identity(n, format="csc") * (1e-10 * max(float(A.diagonal().mean()), 1e-300))
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    out.reshape(nu * nv, dim)[unknown] = lu.solve(np.ascontiguousarray(rhs - A @ Sf[unknown]))
    return out

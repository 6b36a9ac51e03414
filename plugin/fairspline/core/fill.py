r"""Missing cells of a grid, decided by the energy on the cell lattice.

The energy of :mod:`fairspline.core.energies` with finite differences for the derivatives
(:func:`~fairspline.core.energies.lattice_terms`), minimised over the unknown cells with the known ones
fixed: :math:`A_{UU}\, y = -A_{UK}\, z_K`, one sparse solve (each hole is its own block).  It serves as

* the fill of masked approximations (the paper's order: the missing data points are decided by the
  energy first, then the completed grid is approximated, §3 and eq. 18), and
* the preconditioner of the exact masked interpolation (:func:`fairspline.core.solvers.solve_masked_grid`),
  to which it is spectrally equivalent: a spline interpolating lattice values has the energy of their
  differences within constant factors, whatever the size of the holes.

Far from any known cell (the exterior of a scan's footprint) nothing is decided by data; ``reach``
limits the solve to cells within that many cells of a known one and gives the rest the value of the
nearest solved cell, which keeps the fill bounded and its cost proportional to the holes' rims.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy import ndimage

from .energies import lattice_terms
from .errors import FairsplineError

__all__ = ["lattice_energy", "LatticeSolve", "fill_missing"]


def lattice_energy(shape, energy, alpha, beta):
    """The energy on an (nu, nv) cell lattice as a sparse (nu nv)^2 matrix, row-major cells."""
    terms = lattice_terms(energy, shape, alpha, beta, tie_break=True)
    return sum(w * sp.kron(Mu, Mv, format="csr") for w, Mu, Mv in terms).tocsr()


class LatticeSolve:
    """The lattice energy restricted to the ``unknown`` cells (flat indices), factorised once: ``solve(r)``
    applies :math:`A_{UU}^{-1}`; ``rhs(z)`` is :math:`-A_{UK} z_K` for full-lattice values z."""

    def __init__(self, A, unknown, what="the lattice fill"):
        self.A = A
        self.unknown = np.asarray(unknown)
        Auu = A[self.unknown][:, self.unknown].tocsc()
        # a mass shift far below the energy keeps A_UU definite where a region touches no known cell
        Auu = Auu + sp.identity(Auu.shape[0], format="csc") * (1e-10 * max(float(Auu.diagonal().mean()), 1e-300))
        try:
            self.lu = spla.splu(Auu, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                options=dict(SymmetricMode=True))
        except RuntimeError as e:
            raise FairsplineError(f"{what}: the system is singular ({e}); give alpha > 0") from None

    def solve(self, r):
        return self.lu.solve(np.ascontiguousarray(r, dtype=float))

    def rhs(self, z):
        """:math:`-A_{UK} z_K` where z (cells, dim) holds the known values (its unknown rows are ignored)."""
        zk = np.array(z, dtype=float)
        zk[self.unknown] = 0.0
        return -(self.A @ zk)[self.unknown]


def fill_missing(values, known, energy="thin-plate", alpha=(0.01, 0.01), beta=(1.0, 1.0), reach=None):
    """``values`` (nu, nv, dim) with the cells where ``known`` is False decided by the lattice energy.

    Known cells are not read beyond the lattice energy's reach of the unknown ones and never written; the
    result is a new array.  ``reach``: solve only the unknown cells within this many cells of a known one
    (the rest take the nearest solved value); None solves them all.
    """
    known = np.asarray(known, bool)
    if known.all():
        return np.array(values, dtype=float)
    if not known.any():
        raise FairsplineError("no cell is known; there is nothing to fill from")
    shape, dim = known.shape, values.shape[2]
    out = np.where(known[..., None], values, 0.0).astype(float)
    solve = ~known
    far = None
    if reach is not None:
        dist, (ii, jj) = ndimage.distance_transform_edt(~known, return_indices=True)
        solve = ~known & (dist <= reach)
        far = ~known & ~solve
    flat = out.reshape(-1, dim)
    if far is not None and far.any():
        # the nearest known value first, so that the solved band sees bounded values beyond it
        flat[far.ravel()] = values[ii[far], jj[far]]
    idx = np.flatnonzero(solve.ravel())
    A = lattice_energy(shape, energy, alpha, beta)
    ls = LatticeSolve(A, idx)
    flat[idx] = ls.solve(ls.rhs(flat))
    if far is not None and far.any():
        # then the nearest solved value (a band cell) beyond the band, so the fill is continuous there
        band = solve
        _, (bi, bj) = ndimage.distance_transform_edt(~(known | band), return_indices=True)
        flat[far.ravel()] = out[bi[far], bj[far]]
    return out

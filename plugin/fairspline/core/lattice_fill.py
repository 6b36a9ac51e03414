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

from .energies import lattice_terms
from .errors import FairsplineError

__all__ = ["lattice_energy", "LatticeSolve", "fill_missing"]


def lattice_energy(shape, energy, alpha, beta, rows=None):
    """The energy on an (nu, nv) cell lattice as a sparse matrix over the row-major cells: all of it, or only
    the given ``rows`` (flat cell indices), built from the stencils so that a fill of a few cells of a
    large grid never forms the whole lattice's matrix."""
    import scipy.sparse as sp

    nu, nv = shape
    terms = lattice_terms(energy, shape, alpha, beta, tie_break=True)
    if rows is None:
        return sum(w * sp.kron(Mu, Mv, format="csr") for w, Mu, Mv in terms).tocsr()
    rows = np.asarray(rows, np.int64)
    i, j = np.divmod(rows, nv)
    reach = 2  # second differences: every 1-D matrix has half-bandwidth <= 2

    def diag(M, n, k):  # M[x, x + k] for every x (0 where x + k is off the lattice)
        out = np.zeros(n)
        d = M.diagonal(k)
        out[max(0, -k) : max(0, -k) + d.size] = d
        return out

    bands = [
        (
            w,
            {k: diag(Mu, nu, k) for k in range(-reach, reach + 1)},
            {k: diag(Mv, nv, k) for k in range(-reach, reach + 1)},
        )
        for w, Mu, Mv in terms
    ]
    r_out, c_out, v_out = [], [], []
    for a in range(-reach, reach + 1):
        for b in range(-reach, reach + 1):
            c = sum(w * du[a][i] * dv[b][j] for w, du, dv in bands)
            keep = c != 0  # zero off the lattice, by the band arrays
            r_out.append(np.flatnonzero(keep))
            c_out.append(((i + a) * nv + (j + b))[keep])
            v_out.append(c[keep])
    return sp.csr_matrix(
        (np.concatenate(v_out), (np.concatenate(r_out), np.concatenate(c_out))), shape=(rows.size, nu * nv)
    )


class LatticeSolve:
    """The lattice energy restricted to the ``unknown`` cells (flat indices), factorised once: ``solve(r)``
    applies :math:`A_{UU}^{-1}`; ``rhs(z)`` is :math:`-A_{UK} z_K` for full-lattice values z.  ``A`` is the
    lattice's matrix or its rows at ``unknown`` (:func:`lattice_energy` with ``rows``)."""

    def __init__(self, A, unknown, what="the lattice fill"):
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        self.unknown = np.asarray(unknown)
        self.A = A[self.unknown] if A.shape[0] != self.unknown.size else A
        Auu = self.A[:, self.unknown].tocsc()
        # a mass shift far below the energy keeps A_UU definite where a region touches no known cell
        Auu = Auu + sp.identity(Auu.shape[0], format="csc") * (1e-10 * max(float(Auu.diagonal().mean()), 1e-300))
        try:
            self.lu = spla.splu(
                Auu, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True)
            )
        except RuntimeError as e:
            raise FairsplineError(f"{what}: the system is singular ({e}); give alpha > 0") from None

    def solve(self, r):
        return self.lu.solve(np.ascontiguousarray(r, dtype=float))

    def rhs(self, z):
        """:math:`-A_{UK} z_K` where z (cells, dim) holds the known values (its unknown rows are ignored)."""
        zk = np.array(z, dtype=float)
        zk[self.unknown] = 0.0
        return -(self.A @ zk)


def fill_missing(values, known, energy="thin-plate", alpha=(0.01, 0.01), beta=(1.0, 1.0), reach=None, coarse=4):
    """``values`` (nu, nv, dim) with the cells where ``known`` is False decided by the lattice energy.

    Known cells are never written; the result is a new array.  ``reach``: solve on the cell lattice only
    the unknown cells within this many cells of a known one; the farther ones take the energy's fill on a
    lattice ``coarse`` times coarser (interpolated back), a smooth, bounded continuation at a sixteenth
    of the cost.  None solves every cell on the full lattice.
    """
    from scipy import ndimage

    known = np.asarray(known, bool)
    if known.all():
        return np.array(values, dtype=float)
    if not known.any():
        raise FairsplineError("no cell is known; there is nothing to fill from")
    shape, dim = known.shape, values.shape[2]
    out = np.where(known[..., None], values, 0.0).astype(float)
    flat = out.reshape(-1, dim)
    solve = ~known
    if reach is not None:
        solve = ~known & (ndimage.distance_transform_edt(~known) <= reach)
        far = ~known & ~solve
        if far.any():
            flat[far.ravel()] = _coarse_fill(out, known, energy, alpha, beta, coarse, np.nonzero(far))
    idx = np.flatnonzero(solve.ravel())
    ls = LatticeSolve(lattice_energy(shape, energy, alpha, beta, rows=idx), idx)
    flat[idx] = ls.solve(ls.rhs(flat))
    return out


def _coarse_fill(values, known, energy, alpha, beta, c, at):
    """The lattice fill on blocks of c x c cells (a block is known if any of its cells is: their mean),
    interpolated back to the cells ``at`` = (rows, cols): (len(rows), dim)."""
    from scipy import ndimage

    nu, nv, dim = values.shape
    cu, cv = -(-nu // c), -(-nv // c)
    pad = ((0, cu * c - nu), (0, cv * c - nv))
    w = np.pad(known, pad).reshape(cu, c, cv, c).sum(axis=(1, 3)).astype(float)
    s = np.zeros((cu, cv, dim))
    for d in range(dim):  # one coordinate at a time: no full-size (nu, nv, dim) temporaries
        s[..., d] = np.pad(np.where(known, values[..., d], 0.0), pad).reshape(cu, c, cv, c).sum(axis=(1, 3))
    ck = w > 0
    coarse = np.zeros((cu, cv, dim))
    coarse[ck] = s[ck] / w[ck, None]
    if not ck.all():
        idx = np.flatnonzero(~ck.ravel())
        ls = LatticeSolve(lattice_energy((cu, cv), energy, alpha, beta, rows=idx), idx)
        flat = coarse.reshape(-1, dim)
        flat[idx] = ls.solve(ls.rhs(flat))
    # block centres sit at (k + 1/2) c - 1/2 in cell indices: interpolate linearly between them
    coords = [(np.asarray(a, float) + 0.5) / c - 0.5 for a in at]
    return np.stack(
        [ndimage.map_coordinates(coarse[..., d], coords, order=1, mode="nearest") for d in range(dim)], axis=-1
    )

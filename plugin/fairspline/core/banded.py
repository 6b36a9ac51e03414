r"""Banded linear algebra for the fair systems: band LU and Cholesky of the 1-D saddle-point systems,
which are banded once their unknowns are sorted along the axis (:class:`_BandLU`), and symmetric band
matrices applied to stacks of arrays along either axis (:class:`SymBand`).
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = []


def _gram_bands(seg, vals, n):
    """Upper diagonals (p+1, n) of :math:`B^T B` for collocation rows given by ``_local`` (segment, values)."""
    p = vals.shape[1] - 1
    D = np.zeros((p + 1, n))
    for k in range(p + 1):
        for a in range(p + 1 - k):
            D[k] += np.bincount(seg + a, vals[:, a] * vals[:, a + k], minlength=n)
    return D


def _band(I, J, D):
    """Entries of the symmetric band matrix with upper diagonals D at rows I x cols J (and J x I if apart)."""
    for k in range(D.shape[0]):
        v = D[k, : I.size - k]
        for r, c in [(I[: I.size - k], J[k:])] + ([(I[k:], J[: J.size - k])] if k else []):
            yield r, c, v
            if I is not J:
                yield c, r, v


def _rows(i, j, seg, vals, sign=1.0):
    """Entries of collocation rows (segment, values) at rows i x cols j, and of their transpose."""
    for a in range(vals.shape[1]):
        r, c, v = i, j[seg + a], sign * vals[:, a]
        yield r, c, v
        yield c, r, v


class _BandLU:
    r"""LU with partial pivoting (LAPACK gbtrf) of a sparse square system, in an order that bands it.

    The 1-D saddle-point systems couple each unknown only to those of the next p segments, so sorting
    the unknowns by where they sit along the parameter axis (``key``) gives a band of half-width about
    2p: storage :math:`(3 k_l + 1) \times` size, no fill outside it, and linear time -- where a
    general sparse LU with its own ordering used 1.3 GB for 10^6 curve points.  ``entries()`` yields
    (rows, cols, values) without repeated (row, col) within one yield; yields are summed.
    """

    def __init__(self, key, entries):
        from scipy.linalg import lapack

        size = key.size
        order = np.argsort(key, kind="stable")
        self.pos = pos = np.empty(size, np.intp)  # position of each unknown in the banded order
        pos[order] = np.arange(size)
        del order

        def nonzero():  # explicit zeros (basis values at the ends of their support) widen no band
            for r, c, v in entries():
                nz = v != 0
                yield (r, c, v) if nz.all() else (r[nz], c[nz], v[nz])

        # two passes over the entries, band widths then values: regenerating them costs less than
        # holding every (row, col, value) at once, which would outweigh the band itself
        kl = ku = 0
        for r, c, v in nonzero():
            if v.size:
                d = pos[r]
                d -= pos[c]
                kl, ku = max(kl, int(d.max())), max(ku, int(-d.min()))
        ld = 2 * kl + ku + 1
        ab = np.zeros((ld, size), order="F")
        flat = ab.T.reshape(-1)  # a view: column j of ab is flat[j*ld:(j+1)*ld]
        for r, c, v in nonzero():  # A[i, j] goes to ab[kl + ku + i - j, j] (LAPACK band storage)
            idx = pos[c]
            idx *= ld - 1
            idx += pos[r]
            idx += kl + ku
            flat[idx] += v
        self.lu, self.piv, info = lapack.dgbtrf(ab, kl, ku, overwrite_ab=1)
        self.kl, self.ku, self.shape = kl, ku, (size, size)
        u = np.abs(self.lu[kl + ku])
        self.exactly_singular = info > 0
        # or singular to rounding: a pivot 1e-13 below the largest
        self.singular = info > 0 or not (u.min() > 1e-13 * u.max())

    def solve(self, offset, block, rows, start=0):
        """Rows [start, rows) of the solution whose right-hand side is ``block`` at rows offset.. and 0 elsewhere."""
        from scipy.linalg import lapack

        b = np.zeros((self.shape[0], block.shape[1]), order="F")
        b[self.pos[offset : offset + block.shape[0]]] = block
        x, info = lapack.dgbtrs(self.lu, self.kl, self.ku, b, self.piv, overwrite_b=1)
        return x[self.pos[start:rows]]


def _cholesky_bands(D, what):
    """Banded Cholesky factor of the SPD matrix with upper diagonals D (LAPACK pbtrf storage)."""
    from scipy.linalg import cholesky_banded

    p = D.shape[0] - 1
    ab = np.zeros_like(D)
    for k in range(p + 1):  # upper storage: ab[p - k, j + k] = A[j, j + k]
        ab[p - k, k:] = D[k, : D.shape[1] - k]
    try:
        return cholesky_banded(ab, overwrite_ab=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise FairsplineError(
            f"{what}: the least-squares system is singular; the points do not determine "
            f"the segments — give fewer segments or more points"
        ) from None


def _cho_solve(c, b):
    from scipy.linalg import cho_solve_banded

    return cho_solve_banded((c, False), np.ascontiguousarray(b, dtype=float), check_finite=False)


class SymBand:
    """A symmetric band matrix by its upper diagonals D (k+1, n): ``D[k, j]`` = M[j, j + k].  ``left(X)`` is
    M X along X's second-to-last axis, ``right(X)`` is X M along its last, for stacks of matrices, in
    2k + 1 slice updates and no copies of X: what sparse products of the energy's matrices cost without
    their transposes."""

    def __init__(self, D):
        self.D = np.asarray(D, float)
        self.n = self.D.shape[1]

    @classmethod
    def from_sparse(cls, M, k):
        import scipy.sparse as sp

        M = sp.dia_matrix(M)
        D = np.zeros((k + 1, M.shape[0]))
        for off, row in zip(M.offsets, M.data):
            if 0 <= off <= k:
                D[off, : M.shape[0] - off] = row[off:]
        return cls(D)

    def left(self, X):
        D = self.D
        out = D[0][:, None] * X
        # the products into one scratch array (half the time of a new temporary per update, the same bits)
        tmp = np.empty(X.shape[:-2] + (max(self.n - 1, 0), X.shape[-1]))
        for k in range(1, D.shape[0]):
            c = D[k, : self.n - k][:, None]
            t = tmp[..., : self.n - k, :]
            np.multiply(c, X[..., k:, :], out=t)
            out[..., :-k, :] += t
            np.multiply(c, X[..., :-k, :], out=t)
            out[..., k:, :] += t
        return out

    def right(self, X):
        D = self.D
        out = X * D[0]
        for k in range(1, D.shape[0]):
            c = D[k, : self.n - k]
            out[..., :-k] += X[..., k:] * c
            out[..., k:] += X[..., :-k] * c
        return out


def band_terms(terms, degree):
    """Energy terms (w, M_u, M_v) as banded operators, grouped for :func:`band_energy_apply`: the distinct
    v-matrices, and for each distinct u-matrix the (weight, v-index) pairs it multiplies."""
    vs, vkey, us, ukey = [], {}, [], {}
    for w, Mu, Mv in terms:
        if id(Mv) not in vkey:
            vkey[id(Mv)] = len(vs)
            vs.append(SymBand.from_sparse(Mv, degree[1]))
        if id(Mu) not in ukey:
            ukey[id(Mu)] = len(us)
            us.append((SymBand.from_sparse(Mu, degree[0]), []))
        us[ukey[id(Mu)]][1].append((w, vkey[id(Mv)]))
    return vs, us


def band_energy_apply(terms, V):
    r""":math:`\sum w\, M_u V_d M_v` for every coordinate of V (dim, nu, nv): one product per distinct
    matrix (thin plate: 3 + 3 instead of 5 + 5)."""
    vs, us = terms
    R = [Mv.right(V) for Mv in vs]
    out = None
    for Mu, pairs in us:
        S = sum(w * R[k] for w, k in pairs)
        T = Mu.left(S)
        out = T if out is None else out + T
    return out

r"""Energy minimisation with unknown data points: curves, separable grids (eq. 24), joint 2-D solves.

The paper writes the control points as :math:`V = A^{-1}(DX + D_0)` (eq. 9, 14) and minimises the
fairness norm :math:`V^T K V` (eq. 5) over the unknown data points X, which leads to the dense system
(11) with :math:`K_A = A^{-T} K A^{-1}`.  That is the minimisation of :math:`V^T K V` subject to the
linear constraints that define V; we solve the same problem in its sparse constrained form, so the
cost is linear in the data instead of cubic:

* interpolation (data at the joints, end conditions free):
  :math:`\min V^T K V` s.t. :math:`B_K V = P_K`;
* approximation (eq. 13-14, the inserted points' right-hand sides unknown):
  :math:`\min V^T K V` s.t. :math:`B^T B V - B_U^T X = B_K^T P_K`,

where B is the collocation matrix of all N points (measured rows K, unknown rows U).  Both are saddle
point (KKT) systems; with their unknowns sorted along the axis they are banded, so one banded LU
(LAPACK gbtrf, linear in N in time and memory) solves any number of right-hand sides at once — every
coordinate, and for grids every column (pass 1) or row (pass 2).  Grids with missing cells couple
the two directions and take a sparse LU instead (:func:`solve_masked_grid`).

When more unknown points fall in one segment than its p + 1 basis functions can tell apart, X is not
unique (V still is); a regulariser :math:`\delta |X - B_U V|^2` with :math:`\delta` twelve orders
below the energy picks the X that lies on the curve and leaves V unchanged to rounding.
"""
from __future__ import annotations

import warnings
from itertools import chain

import numpy as np
import scipy.sparse as sp

from .banded import (_band, _band_csr, _band_matvec, _band_storage, _BandLU, _cho_solve, _cholesky_bands, _dissection,
                     _factorize, _gram_bands, _rows, _solve, _solve_ordered)
from .bspline import _local, collocation, stiffness_bands
from .energies import _kron_energy, _masked_terms
from .errors import FairsplineError, FairsplineWarning

__all__ = ["AxisSolver", "solve_masked_grid"]


_DELTA = 1e-12


# weight of the energy against the data in masked approximation, relative to the mean diagonals: enough
# that control points reached by only a few cells (hole edges) follow the energy, not the noise there
# (measured in BENCHMARKS.md: noisy sheet and a real DEM with 10% blob holes)
_MU_REL = 0.1


# grid cells per chunk of the masked-grid accumulations: bounds their temporaries to some 10 MB each
_CHUNK = 1 << 20


class AxisSolver:
    r"""The fair 1-D system along one axis: N points (indices 0..N-1), ``known`` of them measured.

    ``mode="interpolate"``: point k at parameter k, L = N - 1.  ``mode="approximate"``: point k at
    :math:`t_k = kL/(N-1)` on ``segments`` = L.  :meth:`solve` maps the measured values (m, k) to the
    control points (L+p, k) and the unknown values (r, k), for all k right-hand sides at once.

    The saddle-point systems are banded once their unknowns are sorted along the axis (:class:`_BandLU`).
    Approximation without inserted points is the plain least-squares fit :math:`B^T B V = B^T P`
    (V is then unique and the energy cannot change it), solved by a banded Cholesky factorisation.
    """

    def __init__(self, known, *, mode="interpolate", segments=None, degree=3, alpha=1.0, beta=1.0):
        known = np.asarray(known, bool)
        N = known.size
        self.known, self.N, self.degree, self.mode = known, N, degree, mode
        p = degree
        m = int(known.sum())
        if mode == "interpolate":
            L = N - 1
            t = np.arange(N, dtype=float)
        else:
            L = int(segments)
            if L < 1 or L + degree > N:
                raise FairsplineError(f"segments={L}: {N} points (measured and inserted) determine a degree-"
                                      f"{degree} approximation of 1 to {N - degree} segments; give fewer "
                                      f"segments or use interpolation")
            t = np.arange(N) * (L / (N - 1))
        self.segments, self.t = L, t
        n = L + degree
        self.n = n
        self.KD = alpha * stiffness_bands(L, p, 1) + beta * stiffness_bands(L, p, 2)
        # the minimiser does not change when K is scaled, but pivoting and the singularity test do: K
        # enters the systems scaled to a mean diagonal of 1, the size of the collocation entries
        KD = self.KD / max(float(self.KD[0].mean()), 1e-300)
        everywhere = m == N  # no inserted points: no copies of the per-point arrays
        seg, vals = _local(t, L, p, 0)
        sK, vK = (seg, vals) if everywhere else (seg[known], vals[known])
        r = N - m
        self.r = r
        self.BU = collocation(t[~known], L, p).tocsr()
        what = f"fair {mode} with {m} measured and {r} inserted points"
        V = np.arange(n)
        if mode == "interpolate":
            lam = n + np.arange(m)
            self.lu = _BandLU(np.concatenate([V, t[known] + (p - 1) / 2]),
                              lambda: chain(_band(V, V, KD), _rows(lam, V, sK, vK)))
            if self.lu.singular:
                raise FairsplineError(f"{what}: the system is singular; the measured points do not determine the "
                                      f"curve/surface — give more points, or alpha > 0")
            return
        self.BK = collocation(t[known], L, p).tocsr()
        AD = _gram_bands(seg, vals, n)
        if r == 0:
            self.chol, self.lu = _cholesky_bands(AD, what), None
            return
        # unknowns: V (n), X (r), and the multipliers mu (n) of A V - B_U^T X = B_K^T P_K
        X, mu = n + np.arange(r), n + r + np.arange(n)
        sU, vU = seg[~known], vals[~known]
        key = np.concatenate([V, t[~known] + (p - 1) / 2, V + 0.5])

        def entries(delta):
            yield from _band(V, V, KD + delta * _gram_bands(sU, vU, n) if delta else KD)
            yield from _band(mu, V, AD)
            yield from _rows(X, mu, sU, vU, -1.0)
            if delta:
                yield from _rows(X, V, sU, vU, -delta)
                yield X, X, np.full(r, delta)

        # the tie-breaker only where X is not unique: elsewhere it would only cost accuracy.  X is not
        # unique when the inserted points outnumber the control modes they can move, or when more of
        # them fall in one segment than its p + 1 basis functions tell apart (the LU is then singular)
        lu = _BandLU(key, lambda: entries(0.0)) if r < n - 1 else None
        if lu is None or lu.singular:
            warnings.warn(f"{r} inserted points against {n} control points: the inserted points can absorb "
                          f"a change of shape and the fit is not unique; give more segments or adp=False",
                          FairsplineWarning, stacklevel=4)
            delta = _DELTA  # K's mean diagonal is 1
            lu = _BandLU(key, lambda: entries(delta))
            if lu.exactly_singular:  # its smallest pivots are of the order of delta by design
                raise FairsplineError(f"{what}: the system is singular; the measured points do not determine "
                                      f"the curve/surface — give more points, fewer segments, or alpha > 0")
        self.lu = lu

    def energy(self, V):
        r""":math:`\sum_d V_d^T K V_d` (eq. 5) from the band of K."""
        V = V.reshape(V.shape[0], -1)
        D = self.KD
        e = float(np.sum(D[0][:, None] * V * V))
        for k in range(1, D.shape[0]):
            e += 2.0 * float(np.sum(D[k, :V.shape[0] - k, None] * V[:-k] * V[k:]))
        return e

    def _solve(self, offset, block, what):
        """The control points and (approximation) unknown values: rows [0, n + r) of the solution."""
        rows = self.n + (self.r if self.mode != "interpolate" else 0)
        x = _cho_solve(self.chol, block) if self.lu is None else self.lu.solve(offset, block, rows)
        if not np.all(np.isfinite(x)):
            raise FairsplineError(f"{what}: the solve produced non-finite values; the data or weights make "
                                  f"the system singular — give more points, fewer segments, or alpha > 0")
        return x

    def solve(self, values, block=None):
        """Control points (n, k) and unknown point values (r, k) for measured values (m, k).

        ``block``: :math:`B_K^T` values (approximation), when the caller has it already."""
        values = np.asarray(values, float)
        flat = values.reshape(values.shape[0], -1)
        n, r = self.n, self.r
        what = f"fair {self.mode}"
        if self.mode == "interpolate":
            block, offset = flat, n
        else:
            block, offset = self.BK.T @ flat if block is None else block, n + r
        k, size = flat.shape[1], block.shape[0]
        if k > 32 and k > size // 4 and n * size <= 4_000_000:
            # many right-hand sides (every column of a grid) and a small block: solving once per unit
            # vector of the block gives a dense operator, and every solve becomes one matrix product
            if getattr(self, "_op", None) is None:
                self._op = self._solve(offset, np.eye(size), what)
            sol = self._op @ block
        else:
            sol = self._solve(offset, block, what)
        V = sol[:n]
        X = self.BU @ V if self.mode == "interpolate" else sol[n:n + r]
        tail = values.shape[1:]
        return V.reshape((n,) + tail), X.reshape((r,) + tail)


def _cell_rows(t_u, t_v, cells, segments, degree):
    """Rows of kron(B_u, B_v) for the grid cells ``cells`` = (i, j) arrays, without forming the product."""
    (Lu, Lv), (pu, pv) = segments, degree
    iu, iv = cells
    su, bu = _local(np.asarray(t_u)[iu], Lu, pu, 0)
    sv, bv = _local(np.asarray(t_v)[iv], Lv, pv, 0)
    nv = Lv + pv
    cols = ((su[:, None] + np.arange(pu + 1))[:, :, None] * nv + (sv[:, None] + np.arange(pv + 1))[:, None, :])
    data = bu[:, :, None] * bv[:, None, :]
    rows = np.repeat(np.arange(iu.size), (pu + 1) * (pv + 1))
    return sp.csr_matrix((data.ravel(), (rows, cols.ravel())), shape=(iu.size, (Lu + pu) * nv))


def _row_chunks(shape):
    step = max(1, _CHUNK // max(shape[1], 1))
    return [slice(i, min(i + step, shape[0])) for i in range(0, shape[0], step)]


def _outer_rows(t, L, p):
    r"""Segments s and sparse (len(t), (L+p)(2p+1)) C: row k of C is :math:`b(t_k) b(t_k)^T` in band
    storage, entry (a, c) at column (s_k + a)(2p+1) + c - a + p (s_k the segment of t_k), ascending."""
    s, b = _local(t, L, p, 0)
    w = 2 * p + 1
    a, c = (x.ravel() for x in np.meshgrid(np.arange(p + 1), np.arange(p + 1), indexing="ij"))
    cols = (s[:, None] + a) * w + (c - a + p)
    return s, sp.csr_matrix(((b[:, a] * b[:, c]).ravel(), cols.ravel(), np.arange(0, cols.size + 1, a.size)),
                            shape=(s.size, (L + p) * w))


def _masked_gram(t_u, t_v, known, segments, degree):
    r""":math:`G_K = \sum_{(i,j)\ known} (b_u(t_i) b_u(t_i)^T) \otimes (b_v(t_j) b_v(t_j)^T)` in band storage
    (nu, 2pu+1, nv, 2pv+1) (see :func:`_band_csr`).

    Through the band structure, as two sparse products per chunk of grid rows: the weighted v-Gram
    :math:`W_i = \sum_j k_{ij}\, b_v b_v^T` of every row is ``k @ C_v`` (C_v: :func:`_outer_rows`), then
    :math:`\sum_i b_u b_u^T \otimes W_i = C_u^T W`; a chunk of rows reaches only a slab of control rows,
    so the temporaries stay of chunk size whatever the grid.
    """
    (Lu, Lv), (pu, pv) = segments, degree
    nu, nv = Lu + pu, Lv + pv
    wu, wv = 2 * pu + 1, 2 * pv + 1
    su, Cu = _outer_rows(t_u, Lu, pu)
    _, Cv = _outer_rows(t_v, Lv, pv)
    Gb = np.zeros((nu * wu, nv * wv))
    for rows in _row_chunks(known.shape):
        W = known[rows].astype(float) @ Cv                     # (rows, nv wv)
        lo, hi = su[rows].min() * wu, (su[rows].max() + pu + 1) * wu
        Gb[lo:hi] += Cu[rows][:, lo:hi].T @ W
    return Gb.reshape(nu, wu, nv, wv)


def solve_masked_grid(values, known, *, mode, segments, degree, alpha, beta, energy, t_u, t_v):
    r"""Joint 2-D fair solve of a grid with missing cells.

    ``values`` (nu, nv, dim) with ``known`` (nu, nv) bool; row i sits at parameter t_u[i] and column j at
    t_v[j], so inserted rows and columns (the parameters skipped between them) and missing cells are
    all unknowns.

    * Interpolation (cells at the joints): :math:`\min E(V)` s.t. :math:`B_K V = P_K`, the unknown
      cells and end conditions free — one sparse KKT system, exact.
    * Approximation: the unknown cells are data points lying on the surface, and the surface is the
      penalised least-squares fit of the known cells, :math:`(G_K + \mu K) V = B_K^T P_K`,
      :math:`G_K = B_K^T B_K`, with :math:`\mu` a tenth of the ratio of the mean diagonals of G_K and
      K, fading like :math:`(1 - n/\text{cells})^2` as the n control points approach the number of
      grid cells (so that a tight tolerance stays reachable).  Where the cells determine the surface well the energy changes it little (the RMS on the
      known cells grew by 0.5% on a noisy sheet); where few or no known cells reach a control point
      (holes, hole edges, borders) the energy decides.  A vanishing :math:`\mu` (the least-energy
      exact least-squares fit) let control points at hole edges follow the noise of their few cells:
      fill errors of 100% of the height range on noisy data (tests/test_holes.py, BENCHMARKS.md).
      Two alternatives measured worse: the paper's semantics for the missing cells (unknown
      right-hand sides of eq. 14, free of the surface) was 10x slower with worse fills, and an energy
      weighted by each control point's missing share pulled the surface towards the origin (D K D
      penalises D V, not V).
      ``G_K`` is accumulated through the band structure (:func:`_masked_gram`) and
      :math:`B_K^T P_K = B_u^T P B_v`, so the cost is linear in the measured grid.

    Returns control points (Lu+pu, Lv+pv, dim) and, for approximation, the residual sum of squares
    over the known cells with :math:`\|P_K\|^2` as (ss, total), from
    :math:`\|P_K - B_K V\|^2 = \|P_K\|^2 - 2 \langle B_K^T P_K, V\rangle + V^T G_K V`, all at control-net
    size (None for interpolation, which passes through the cells).
    """
    (Lu, Lv), (pu, pv) = segments, degree
    nu, nv = Lu + pu, Lv + pv
    dim = values.shape[2]
    terms = _masked_terms(energy, segments, degree, alpha, beta)
    known = np.asarray(known, bool)
    what = (f"fair {mode} of a {known.shape[0]}x{known.shape[1]} grid with {int((~known).sum())} missing "
            f"cells on {Lu}x{Lv} segments")
    if mode == "interpolate":
        K = _kron_energy(terms)
        K /= max(float(K.diagonal().mean()), 1e-300)  # as in AxisSolver: the pivoting sees B's scale, not the weights'
        cells = np.nonzero(known)
        BK = _cell_rows(t_u, t_v, cells, segments, degree)
        BK.eliminate_zeros()  # B_{s+p}(s) = 0: at the joints a cell reaches p, not p + 1, control points per axis
        n, m = K.shape[0], BK.shape[0]
        rhs = np.zeros((n + m, dim))
        rhs[n:] = values[known]
        KKT = sp.bmat([[K, BK.T], [BK, None]], format="csr")
        # a symmetric order of the saddle point system: the control net by nested dissection, each
        # constraint right after the control point it weighs most (its cell's centre, distinct per cell),
        # so that every zero diagonal entry follows the one it pivots with; ~3x faster than COLAMD with
        # partial pivoting on 80 x 80 grids with 5-30% missing, to the system's own rounding
        (su, bu), (sv, bv) = _local(t_u, Lu, pu, 0), _local(t_v, Lv, pv, 0)
        cu, cv = su + bu.argmax(axis=1), sv + bv.argmax(axis=1)
        if np.any(np.diff(cu) <= 0) or np.any(np.diff(cv) <= 0):  # centres not distinct: SuperLU's default
            return _solve(_factorize(KKT, what), rhs, what)[:n].reshape(nu, nv, dim), None
        after = np.full(n, -1)
        after[cu[cells[0]] * nv + cv[cells[1]]] = n + np.arange(m)
        nodes = _dissection(nu, nv, pu, pv)
        perm = np.stack([nodes, after[nodes]], axis=1).ravel()
        perm = perm[perm >= 0]
        return _solve_ordered(KKT[perm][:, perm].tocsc(), perm, rhs, 0.01, what)[:n].reshape(nu, nv, dim), None
    Bu = collocation(t_u, Lu, pu).tocsr()
    Bv = collocation(t_v, Lv, pv).tocsr()
    Gb = _masked_gram(t_u, t_v, known, segments, degree)
    # B_K^T P_K = B_u^T (k P) B_v with the masked cells zeroed a chunk of rows at a time (they may hold
    # NaN, and a masked copy of the grid would be full-size); a chunk reaches a slab of control rows
    su = _local(t_u, Lu, pu, 0)[0]
    nc = known.shape[1]
    BtP = np.zeros((nu, nc * dim))
    total = 0.0
    for rows in _row_chunks(known.shape):
        lo, hi = su[rows].min(), su[rows].max() + pu + 1
        Pk = np.where(known[rows, :, None], values[rows], 0.0).reshape(-1, nc * dim)
        BtP[lo:hi] += Bu[rows][:, lo:hi].T @ Pk
        total += float(np.einsum("ij,ij->", Pk, Pk))
    b = (Bv.T @ BtP.reshape(nu, nc, dim).transpose(1, 0, 2).reshape(nc, nu * dim)).reshape(nv, nu, dim)
    b = b.transpose(1, 0, 2).reshape(nu * nv, dim)
    # fading to the exact least-squares fit as the control net approaches the grid's resolution, so
    # that any tolerance stays reachable with enough segments
    fade = max((1.0 - min(1.0, nu * nv / known.size)) ** 2, 1e-6)
    # K = sum w M_u (x) M_v and G_K + mu K built in band storage, so without a sparse product or sum
    Mb = sum(w * np.multiply.outer(_band_storage(Mu, pu), _band_storage(Mv, pv)) for w, Mu, Mv in terms)
    Mb *= _MU_REL * fade * float(Gb[:, pu, :, pv].mean()) / max(float(Mb[:, pu, :, pv].mean()), 1e-300)
    Mb += Gb
    perm = _dissection(nu, nv, pu, pv)
    A = _band_csr(Mb)[perm][:, perm].tocsc()
    del Mb
    V = _solve_ordered(A, perm, b, 0.0, what).reshape(nu, nv, dim)
    ss = total - 2.0 * float(np.sum(b * V.reshape(nu * nv, dim))) + float(np.sum(V * _band_matvec(Gb, V)))
    return V, (ss, total)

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

from .banded import _band, _BandLU, _cho_solve, _cholesky_bands, _gram_bands, _rows, BandedLU
from .bspline import _local, collocation, stiffness_bands
from .energies import ENERGIES, grid_energy_terms, kron_apply
from .errors import FairsplineError, FairsplineWarning

__all__ = ["AxisSolver", "solve_masked_grid"]


_DELTA = 1e-12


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


def _inverse_diag(B, M):
    """diag(B^-T M B^-1) for a square banded B (its LU) and a sparse M: the energy of each coordinate W_i."""
    C = B.solve(np.eye(B.n))
    return np.einsum("ij,ij->j", C, M @ C)


def _row_chunks(shape):
    step = max(1, _CHUNK // max(shape[1], 1))
    return [slice(i, min(i + step, shape[0])) for i in range(0, shape[0], step)]


def ghost_parameters(N, degree):
    r"""The n = N - 1 + p parameters whose values determine an interpolating spline of degree p through N
    joints: the joints 0..N-1 and p - 1 ghosts beyond the ends (-1, -2, ... and N, N+1, ...), where the end
    segments' polynomials are extrapolated.  Their collocation matrix is square, banded and well conditioned
    (condition 5 for cubics), so the values there are coordinates of the control net."""
    lo = (degree - 1) // 2
    hi = degree - 1 - lo
    return np.concatenate([-np.arange(lo, 0, -1), np.arange(N), N - 1 + np.arange(1, hi + 1)]).astype(float)


def solve_masked_grid(values, known, *, degree, alpha, beta, energy, rtol=1e-12, maxiter=500):
    r"""Fair interpolation of a grid with missing cells: :math:`\min E(V)` s.t. the surface passes through
    the known cells, every other cell and the end conditions free (paper eq. 18-24 with the unknowns
    solved jointly in 2-D).

    ``values`` (N_u, N_v, dim) and ``known`` (N_u, N_v) on the extended grid (inserted rows and columns are
    unknown rows and columns), cell (i, j) at the joint (i, j) of N_u - 1 by N_v - 1 unit segments.

    The control net is written through its values W on the lattice of joints plus ghosts
    (:func:`ghost_parameters`): :math:`V = \tilde B_u^{-1} W \tilde B_v^{-T}` with square banded
    collocation matrices, so the constraints fix the known entries of W and the problem is the
    unconstrained minimum of :math:`E` over the others: :math:`H_{UU} w_U = -H_{UK} w_K`, with
    :math:`H = (\tilde B_u^{-1} \otimes \tilde B_v^{-1})^T K (\tilde B_u^{-1} \otimes \tilde B_v^{-1})`
    applied through banded solves.  Conjugate gradients preconditioned by the same energy on the lattice
    (:class:`~fairspline.core.fill.LatticeSolve`), to which H is spectrally equivalent whatever the holes'
    size, converge in a few tens of steps; the cost per step is linear in the grid.
    """
    from .fill import LatticeSolve, lattice_energy
    Nu, Nv = known.shape
    (pu, pv) = degree
    segments = (Nu - 1, Nv - 1)
    terms = grid_energy_terms(energy, segments, degree, alpha, beta, tie_break=True)
    tu, tv = ghost_parameters(Nu, pu), ghost_parameters(Nv, pv)
    nu, nv = tu.size, tv.size
    lo_u, lo_v = (pu - 1) // 2, (pv - 1) // 2
    what = f"fair interpolation of a {Nu}x{Nv} grid with {int((~known).sum())} missing cells"
    Bu = BandedLU(collocation(tu, segments[0], pu), pu, pu, what)
    Bv = BandedLU(collocation(tv, segments[1], pv), pv, pv, what)
    dim = values.shape[2]
    # known entries of W: the measured cells; unknown: the missing cells and the ghosts
    Wk = np.zeros((nu, nv, dim))
    kn = np.zeros((nu, nv), bool)
    kn[lo_u:lo_u + Nu, lo_v:lo_v + Nv] = known
    Wk[lo_u:lo_u + Nu, lo_v:lo_v + Nv][known] = values[known]
    unknown = np.flatnonzero(~kn.ravel())

    def to_V(W):
        T = Bu.solve(W.reshape(nu, nv * dim)).reshape(nu, nv, dim)
        return Bv.solve(T.transpose(1, 0, 2).reshape(nv, nu * dim)).reshape(nv, nu, dim).transpose(1, 0, 2)

    def H(W):  # the energy's Hessian in W: B_u^-T K(B_u^-1 W B_v^-T) B_v^-1
        KV = kron_apply(terms, to_V(W))
        T = Bu.solve(KV.reshape(nu, nv * dim), trans=True).reshape(nu, nv, dim)
        return Bv.solve(T.transpose(1, 0, 2).reshape(nv, nu * dim), trans=True).reshape(nv, nu, dim).transpose(1, 0, 2)
    scale = 1.0 / max(sum(w * Mu.diagonal().mean() * Mv.diagonal().mean() for w, Mu, Mv in terms), 1e-300)
    b = -H(Wk).reshape(-1, dim)[unknown] * scale
    # diag(H) from the 1-D diagonals h = diag(B^-T M B^-1) of every term
    hdiag = scale * sum(w * np.multiply.outer(_inverse_diag(Bu, Mu), _inverse_diag(Bv, Mv)) for w, Mu, Mv in terms)
    A = lattice_energy((nu, nv), energy, alpha, beta)
    if ENERGIES[energy].unique_with_gaps:
        # the lattice energy on the unknown joints, H's own diagonal on the ghosts: the lattice is spectrally
        # equivalent to H on the joints (condition ~3), but overweights the ghosts (extrapolated values the
        # energy barely sees; condition 1e4 with them), which their diagonal weighs right (condition ~6)
        ghost = np.ones((nu, nv), bool)
        ghost[lo_u:lo_u + Nu, lo_v:lo_v + Nv] = False
        g_unknown = ghost.ravel()[unknown]
        pre = LatticeSolve(A, unknown[~g_unknown], what)
        c = float(hdiag.ravel()[unknown[~g_unknown]].mean()) / max(float(A.diagonal()[unknown[~g_unknown]].mean()), 1e-300)
        gd = hdiag.ravel()[unknown[g_unknown]][:, None]

        def precond(r):
            z = np.empty_like(r)
            z[~g_unknown] = pre.solve(r[~g_unknown]) / c
            z[g_unknown] = r[g_unknown] / gd
            return z
        start = np.zeros((unknown.size, dim))
        start[~g_unknown] = pre.solve(pre.rhs(Wk.reshape(-1, dim)))  # the lattice fill of the joints
    else:
        # the product functional's near-null space (f(u) + g(v), held by the tie-breaker) runs through the
        # ghosts too, so the lattice keeps them (condition ~300)
        pre = LatticeSolve(A, unknown, what)
        c = float(hdiag.ravel()[unknown].mean()) / max(float(A.diagonal()[unknown].mean()), 1e-300)
        precond = lambda r: pre.solve(r) / c
        start = pre.solve(pre.rhs(Wk.reshape(-1, dim)))
    W = Wk.copy()
    flatW = W.reshape(-1, dim)
    x = start  # the lattice fill: close to the answer, so few steps remain

    def Hu(xu):
        Z = np.zeros((nu * nv, dim))
        Z[unknown] = xu
        return H(Z.reshape(nu, nv, dim)).reshape(-1, dim)[unknown] * scale
    r = b - Hu(x)
    z = precond(r)
    p = z.copy()
    rz = float(np.einsum("ij,ij->", r, z))
    nb = float(np.linalg.norm(b)) or 1.0
    it = 0
    while float(np.linalg.norm(r)) > rtol * nb and it < maxiter:
        Hp = Hu(p)
        a = rz / float(np.einsum("ij,ij->", p, Hp))
        x += a * p
        r -= a * Hp
        z = precond(r)
        rz, rz_old = float(np.einsum("ij,ij->", r, z)), rz
        p = z + (rz / rz_old) * p
        it += 1
    if not np.all(np.isfinite(x)):
        raise FairsplineError(f"{what}: the solve produced non-finite values; give alpha > 0")
    flatW[unknown] = x
    solve_masked_grid.iterations = it
    return to_V(W)

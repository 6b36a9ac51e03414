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

from .banded import _band, _BandLU, _cho_solve, _cholesky_bands, _gram_bands, _rows, band_energy_apply, band_terms
from .bspline import _local, collocation, stiffness_bands
from .energies import grid_energy_terms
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
                raise FairsplineError(
                    f"segments={L}: {N} points (measured and inserted) determine a degree-"
                    f"{degree} approximation of 1 to {N - degree} segments; give fewer "
                    f"segments or use interpolation"
                )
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
            self.lu = _BandLU(
                np.concatenate([V, t[known] + (p - 1) / 2]), lambda: chain(_band(V, V, KD), _rows(lam, V, sK, vK))
            )
            if self.lu.singular:
                raise FairsplineError(
                    f"{what}: the system is singular; the measured points do not determine the "
                    f"curve/surface — give more points, or alpha > 0"
                )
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
            warnings.warn(
                f"{r} inserted points against {n} control points: the inserted points can absorb "
                f"a change of shape and the fit is not unique; give more segments or adp=False",
                FairsplineWarning,
                stacklevel=4,
            )
            delta = _DELTA  # K's mean diagonal is 1
            lu = _BandLU(key, lambda: entries(delta))
            if lu.exactly_singular:  # its smallest pivots are of the order of delta by design
                raise FairsplineError(
                    f"{what}: the system is singular; the measured points do not determine "
                    f"the curve/surface — give more points, fewer segments, or alpha > 0"
                )
        self.lu = lu

    def energy(self, V):
        r""":math:`\sum_d V_d^T K V_d` (eq. 5) from the band of K."""
        V = V.reshape(V.shape[0], -1)
        D = self.KD
        e = float(np.sum(D[0][:, None] * V * V))
        for k in range(1, D.shape[0]):
            e += 2.0 * float(np.sum(D[k, : V.shape[0] - k, None] * V[:-k] * V[k:]))
        return e

    def _solve(self, offset, block, what):
        """The control points and (approximation) unknown values: rows [0, n + r) of the solution."""
        rows = self.n + (self.r if self.mode != "interpolate" else 0)
        x = _cho_solve(self.chol, block) if self.lu is None else self.lu.solve(offset, block, rows)
        if not np.all(np.isfinite(x)):
            raise FairsplineError(
                f"{what}: the solve produced non-finite values; the data or weights make "
                f"the system singular — give more points, fewer segments, or alpha > 0"
            )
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
        X = self.BU @ V if self.mode == "interpolate" else sol[n : n + r]
        tail = values.shape[1:]
        return V.reshape((n,) + tail), X.reshape((r,) + tail)


def _row_chunks(shape):
    step = max(1, _CHUNK // max(shape[1], 1))
    return [slice(i, min(i + step, shape[0])) for i in range(0, shape[0], step)]


class InterpolationOperator:
    r"""The fair interpolation of N values at the joints of N - 1 unit segments (the paper's eq. 6-11 with no
    inserted point: the end conditions are the free unknowns minimising :math:`V^T K V`), as the linear map
    F from values to control points.  For stacks X (dim, N, m): :meth:`left` is F X, :meth:`left_t` is
    :math:`F^T X` (X (dim, n, m)); :meth:`right` and :meth:`right_t` act on the last axis.  F is formed
    densely when it is small, else applied through the banded KKT, whose symmetry gives :math:`F^T`
    from the same factorisation (the multiplier rows)."""

    def __init__(self, N, degree, alpha, beta):
        self.axis = AxisSolver(np.ones(N, bool), mode="interpolate", degree=degree, alpha=alpha, beta=beta)
        self.N, self.n = N, self.axis.n
        self.F = None
        if N <= 2048:
            self.F = self._solve(np.eye(N), False)

    def _solve(self, B, transpose):  # F B or F^T B for a 2-D B
        if transpose:
            return self.axis.lu.solve(0, B, self.n + self.N, start=self.n)
        return self.axis.lu.solve(self.n, B, self.n)

    def _stack(self, X, transpose, axis):
        if self.F is not None:
            F = self.F.T if transpose else self.F
            return F @ X if axis == -2 else X @ F.T
        X = np.moveaxis(X, axis, 0)
        shape = X.shape
        Y = self._solve(X.reshape(shape[0], -1), transpose)
        return np.ascontiguousarray(np.moveaxis(Y.reshape((Y.shape[0],) + shape[1:]), 0, axis))

    def left(self, X):
        return self._stack(X, False, -2)

    def left_t(self, X):
        return self._stack(X, True, -2)

    def right(self, X):
        return self._stack(X, False, -1)

    def right_t(self, X):
        return self._stack(X, True, -1)


def solve_masked_grid(values, known, *, degree, alpha, beta, energy, rtol=1e-12, maxiter=500):
    r"""Fair interpolation of a grid with missing cells: the surface through the known cells whose missing
    cells minimise the energy (paper eq. 18-24, the unknown data points solved jointly in 2-D).

    ``values`` (N_u, N_v, dim) and ``known`` (N_u, N_v) on the extended grid (inserted rows and columns are
    unknown rows and columns), cell (i, j) at the joint (i, j) of N_u - 1 by N_v - 1 unit segments.

    As in the paper's separable path (eq. 24), the control net is the tensor interpolation of the
    completed grid Z, :math:`V = F_u Z F_v^T`, every grid line with its free end conditions (eq. 7); the
    missing cells y of Z minimise :math:`E(V)`: :math:`H_{yy}\, y = -H_{yk}\, z_k` with
    :math:`H = (F_u \otimes F_v)^T K (F_u \otimes F_v)`, applied through the 1-D operators.  Conjugate
    gradients preconditioned by the same energy on the cell lattice
    (:class:`~fairspline.core.lattice_fill.LatticeSolve`, natural boundaries), to which H is spectrally equivalent
    whatever the holes' size and shape (condition 3 to 6 measured, holes at borders and corners
    included), converge in a few tens of steps, each linear in the grid.  With every cell known this is
    the separable interpolation exactly.
    """
    from .lattice_fill import LatticeSolve, lattice_energy

    Nu, Nv = known.shape
    dim = values.shape[2]
    (pu, pv), (au, av), (bu, bv) = degree, alpha, beta
    segments = (Nu - 1, Nv - 1)
    terms = grid_energy_terms(energy, segments, degree, alpha, beta, tie_break=True)
    bterms = band_terms(terms, degree)
    what = f"fair interpolation of a {Nu}x{Nv} grid with {int((~known).sum())} missing cells"
    Fu, Fv = InterpolationOperator(Nu, pu, au, bu), InterpolationOperator(Nv, pv, av, bv)
    to_V = lambda Z: Fv.right(Fu.left(Z))  # F_u Z_d F_v^T for Z (dim, Nu, Nv)
    H = lambda Z: Fv.right_t(Fu.left_t(band_energy_apply(bterms, to_V(Z))))
    unknown = np.flatnonzero(~known.ravel())
    Z = np.ascontiguousarray(np.moveaxis(np.where(known[..., None], values, 0.0), 2, 0), dtype=float)
    flat = Z.reshape(dim, -1)
    scale = 1.0 / max(sum(w * Mu.diagonal().mean() * Mv.diagonal().mean() for w, Mu, Mv in terms), 1e-300)
    b = -H(Z).reshape(dim, -1)[:, unknown].T * scale
    if Fu.F is not None and Fv.F is not None and unknown.size <= _DIRECT:
        x = _direct_masked(terms, Fu.F, Fv.F, unknown, Nv, b / scale)
        if x is not None:
            flat[:, unknown] = x.T
            solve_masked_grid.iterations = 0
            return np.ascontiguousarray(np.moveaxis(to_V(Z), 0, 2))
    # CG is invariant to the preconditioner's scale, so the lattice needs none
    pre = LatticeSolve(lattice_energy((Nu, Nv), energy, alpha, beta, rows=unknown), unknown, what)
    x = pre.solve(pre.rhs(flat.T))  # the lattice fill: close to the answer, so few steps remain

    def Hu(xu):
        Y = np.zeros((dim, Nu * Nv))
        Y[:, unknown] = xu.T
        return H(Y.reshape(dim, Nu, Nv)).reshape(dim, -1)[:, unknown].T * scale

    r = b - Hu(x)
    z = pre.solve(r)
    p = z.copy()
    rz = float(np.einsum("ij,ij->", r, z))
    nb = float(np.linalg.norm(b)) or 1.0
    it = 0
    while float(np.linalg.norm(r)) > rtol * nb and it < maxiter:
        Hp = Hu(p)
        a = rz / float(np.einsum("ij,ij->", p, Hp))
        x += a * p
        r -= a * Hp
        z = pre.solve(r)
        rz, rz_old = float(np.einsum("ij,ij->", r, z)), rz
        p = z + (rz / rz_old) * p
        it += 1
    if not np.all(np.isfinite(x)):
        raise FairsplineError(f"{what}: the solve produced non-finite values; give alpha > 0")
    flat[:, unknown] = x.T
    solve_masked_grid.iterations = it
    return np.ascontiguousarray(np.moveaxis(to_V(Z), 0, 2))


# unknown cells up to which a masked grid of small lines is solved directly (a dense Cholesky factorisation
# of H_yy: 1500^3/3 flops, some 20 ms) rather than by conjugate gradients (a few tens of grid-wide products)
_DIRECT = 1500


def _direct_masked(terms, Fu, Fv, unknown, Nv, rhs):
    r""":math:`H_{yy}^{-1}` rhs for :math:`H = \sum w\, (F_u^T M_u F_u) \otimes (F_v^T M_v F_v)` (the Hessian
    of :func:`solve_masked_grid`: vec row-major, :math:`(A \otimes B)\,\mathrm{vec} Z = \mathrm{vec}(A Z B^T)`),
    formed entry by entry at the unknown cells from the dense operators F; None if it is not definite."""
    import scipy.linalg as sl

    i, j = np.divmod(unknown, Nv)
    nu, nv = Fu.shape[1], Fv.shape[1]
    P = [(w, (Fu.T @ (Mu @ Fu)).ravel(), (Fv.T @ (Mv @ Fv)).ravel()) for w, Mu, Mv in terms]
    n = unknown.size
    Huu = np.zeros((n, n))
    # a block of rows at a time, every term into it while it is in cache (three times faster than whole
    # matrices at 700 unknowns; each entry is summed over the terms in the same order)
    rows = 128
    a, b = np.empty((min(rows, n), n)), np.empty((min(rows, n), n))
    for r0 in range(0, n, rows):
        r1 = min(n, r0 + rows)
        iu = (i[r0:r1] * nu)[:, None] + i[None, :]
        jv = (j[r0:r1] * nv)[:, None] + j[None, :]
        H, x, y = Huu[r0:r1], a[: r1 - r0], b[: r1 - r0]
        for w, pu, pv in P:
            np.take(pu, iu, out=x)
            np.take(pv, jv, out=y)
            x *= y
            x *= w
            H += x
    try:
        return sl.cho_solve(sl.cho_factor(Huu, check_finite=False), rhs, check_finite=False)
    except sl.LinAlgError:
        return None

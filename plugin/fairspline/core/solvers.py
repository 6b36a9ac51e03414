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
from .bspline import _local, collocation, energy_bands, stiffness_bands
from .energies import grid_energy_terms
from .errors import FairsplineError, FairsplineWarning

__all__ = ["AxisSolver", "solve_masked_grid"]


_DELTA = 1e-12


# grid cells per chunk of the masked-grid accumulations: bounds their temporaries to some 10 MB each
_CHUNK = 1 << 20
# control points per block of the curve eliminations (a dozen temporaries each): some 0.5 MB apiece
_BLOCK = 1 << 16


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
        r = N - m
        self.r = r
        self.BU = collocation(t[~known], L, p).tocsr()
        self._BK = None
        what = f"fair {mode} with {m} measured and {r} inserted points"
        V = np.arange(n)
        if mode == "interpolate":
            everywhere = m == N  # no inserted points: no copies of the per-point arrays
            seg, vals = _local(t, L, p, 0)
            sK, vK = (seg, vals) if everywhere else (seg[known], vals[known])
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
        AD = np.zeros((p + 1, n))
        for i in range(0, N, _BLOCK):  # A = B^T B by blocks of points: no (N, p + 1) arrays
            AD += _gram_bands(*_local(t[i : i + _BLOCK], L, p, 0), n)
        if r == 0:
            self.chol, self.lu = _cholesky_bands(AD, what), None
            return
        # unknowns: V (n), X (r), and the multipliers mu (n) of A V - B_U^T X = B_K^T P_K
        X, mu = n + np.arange(r), n + r + np.arange(n)
        sU, vU = _local(t[~known], L, p, 0)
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

    @property
    def BK(self):
        """The collocation matrix of the measured points (sparse CSR), built when first asked for."""
        if self._BK is None:
            self._BK = collocation(self.t[self.known], self.segments, self.degree).tocsr()
        return self._BK

    def _bkt(self, flat):
        """:math:`B_K^T` flat, by blocks of points (no collocation matrix of all of them)."""
        tk = self.t[self.known]
        L, p, n = self.segments, self.degree, self.n
        out = np.zeros((n, flat.shape[1]))
        block = max(1, min(_BLOCK, _CHUNK // max(flat.shape[1], 1)))  # temporaries of (block, k)
        for i in range(0, tk.size, block):
            seg, vals = _local(tk[i : i + block], L, p, 0)
            F = flat[i : i + block]
            starts = np.flatnonzero(np.concatenate(([True], seg[1:] != seg[:-1])))
            runs = np.diff(np.append(starts, seg.size))
            if flat.shape[1] > 4 * (p + 1) and np.all(seg[starts[1:]] > seg[starts[:-1]]) and runs.max() <= 16:
                # many columns (a grid's lines) and sorted parameters: each segment's points are one short
                # run, summed for every column at once, point by point in the order bincount sums them (the
                # same bits), instead of a bincount per column
                at = seg[starts]
                for a in range(p + 1):
                    acc = vals[starts, a, None] * F[starts]
                    for j in range(1, int(runs.max())):
                        more = runs > j
                        acc[more] += vals[starts[more] + j, a, None] * F[starts[more] + j]
                    out[at + a] += acc
                continue
            lo = int(seg[0])
            span = int(seg[-1]) + p + 1 - lo
            for a in range(p + 1):
                for c in range(flat.shape[1]):
                    out[lo : lo + span, c] += np.bincount(seg - lo + a, vals[:, a] * F[:, c], minlength=span)
        return out

    def energy(self, V):
        r""":math:`\sum_d V_d^T K V_d` (eq. 5) from the band of K."""
        V = V.reshape(V.shape[0], -1)
        D = self.KD
        n, e = V.shape[0], 0.0
        for j0 in range(0, n, _CHUNK):  # by blocks of rows: no temporaries of V's size
            j1 = min(j0 + _CHUNK, n)
            A = V[j0:j1]
            e += float(np.einsum("i,ij,ij->", D[0, j0:j1], A, A))
            for k in range(1, D.shape[0]):
                k1 = min(j1, n - k)
                if k1 > j0:
                    e += 2.0 * float(np.einsum("i,ij,ij->", D[k, j0:k1], V[j0:k1], V[j0 + k : k1 + k]))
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
            block, offset = self._bkt(flat) if block is None else block, n + r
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


class EliminatedInterpolation:
    r"""The fair interpolation of a curve (paper eq. 6-11) with the interpolation constraints eliminated:
    degrees 2 and 3, whose collocation rows at the joints are tridiagonal once a pivot control point is
    picked per measured point.

    Measured joint k (parameter k, L = N - 1 unit segments) gives the row :math:`b_0 V_k + \dots +
    b_{p-1} V_{k+p-1} = P_k` (:math:`b_a = B(a + 1)`, the cardinal B-spline at the knots).  Its pivot is
    :math:`V_{c(k)}`, :math:`c(k) = k + p - 2` (the middle one for cubics); the control points that are
    no one's pivot are free: those of the inserted points and the p - 1 end conditions, the paper's
    unknowns X of eq. (8).  With C the pivots and F the free ones, :math:`B_K V = S V_C + B_F V_F = P_K`
    and S (tridiagonal: symmetric positive definite for cubics, bidiagonal for quadratics) couples only
    the measured points of one run between two free control points, so every V is

    .. math:: V = V_0 + Z y, \qquad V_0 = [S^{-1} P_K;\ 0], \qquad Z = [-S^{-1} B_F;\ I],

    where column i of Z (the response to free control point i) is nonzero only on the two runs beside
    it.  :math:`V^T K V` (eq. 5) is then minimised over the f = r + p - 1 free values y alone:
    :math:`(Z^T K Z)\, y = -Z^T K V_0`, a banded symmetric positive definite system (band at most p + 1),
    solved by a banded Cholesky factorisation.  This is the paper's elimination of eq. (9)-(11) with the
    unknowns in a basis that keeps :math:`Z^T K Z` banded instead of :math:`D^T K_A D` dense; no saddle
    point system (2N unknowns) is formed, every array is O(N) and built in blocks.

    The minimiser is unique whenever two points are measured (K vanishes only on lines, which two
    measured points fix), so the Cholesky factorisation fails only on a degenerate system.
    """

    def __init__(self, known, *, degree=3, alpha=1.0, beta=1.0):
        from scipy.linalg import cholesky_banded

        from .bspline import basis_polynomials

        known = np.asarray(known, bool)
        p = degree
        if p not in (2, 3):
            raise ValueError("EliminatedInterpolation handles degrees 2 and 3")
        N = known.size
        L = N - 1
        n = L + p
        self.known, self.N, self.n, self.degree, self.segments = known, N, n, p, L
        # K scaled to a mean diagonal of 1, as in AxisSolver (the energy undoes the scale).  Its band is
        # constant but for p columns at either end (uniform knots): held as those and one interior column
        # when L is long, and made block by block (:meth:`_kd`), so no (p + 1, n) array is kept
        self._short = L <= 4 * p
        D = energy_bands(L if self._short else 4 * p, p, alpha, beta)
        if self._short:
            self._kscale = max(float(D[0].mean()), 1e-300)
            self._band = D / self._kscale
        else:
            diag = D[0, :p].sum() + D[0, -p:].sum() + (n - 2 * p) * D[0, p]
            self._kscale = max(float(diag / n), 1e-300)
            D = D / self._kscale
            self._ends = (D[:, :p], D[:, p], D[:, -p:])
        m = int(known.sum())
        self.r = N - m
        what = f"fair interpolate with {m} measured and {self.r} inserted points"
        b = basis_polynomials(p, 0)[:, 0]  # values at a joint: b[a] at V_{k + a}, b[p] = 0
        o = p - 2  # pivot offset c(k) = k + o
        self._o = o
        free = np.ones(n, bool)
        free[o : o + N][known] = False
        self.free = free
        self.f = f = n - m
        # S: diagonal b[o], off-diagonals between neighbouring measured joints (k, k + 1): row k has
        # b[o + 1] at c(k + 1), row k + 1 has b[o - 1] at c(k) (the same for cubics, 0 for quadratics)
        adjacent = known[1:][known[:-1]]  # of each measured joint but the last: is the next one measured
        self._S = (np.full(m, b[o]), adjacent * b[o + 1])
        self._lu = self._factor(what)
        # Z by columns of V: free column j is y[phi(j)]; pivot column j is za y[phi(j) - 1] + zb y[phi(j)],
        # phi(j) the number of free columns before j; a run's first row touches the free column on its
        # left (cubics), its last row the one on its right
        self.za = np.zeros(n)
        if o:
            self.za[o : o + N][known] = self._solve_S(np.concatenate([[True], ~adjacent]) * -b[o - 1])
        self.zb = free.astype(float)
        self.zb[o : o + N][known] = self._solve_S(np.concatenate([~adjacent, [True]]) * -b[o + 1])
        del adjacent
        # H = Z^T K Z in upper band storage Hb[e, u] = H[u, u + e]
        bw = p + 1
        Hb = np.zeros((bw + 1, f))
        count = 0
        for j0, j1 in self._blocks():
            Ia, Ib, Za, Zb = self._z(j0, min(j1 + p, n))
            for d in range(p + 1):
                k1 = min(j1, n - d) - j0
                if k1 <= 0:
                    continue
                w0 = self._kd(d, j0, j0 + k1)
                for I1, Z1 in ((Ia, Za), (Ib, Zb)):
                    for I2, Z2 in ((Ia, Za), (Ib, Zb)):
                        u, v = I1[:k1], I2[d : d + k1]
                        w = w0 * Z1[:k1] * Z2[d : d + k1]
                        if d == 0:
                            keep = (u <= v) & (w != 0)
                            lo, hi, w = u[keep], v[keep], w[keep]
                        else:
                            keep = w != 0
                            u, v, w = u[keep], v[keep], w[keep]
                            lo, hi = np.minimum(u, v), np.maximum(u, v)
                            w = np.where(lo == hi, 2.0 * w, w)
                        if not w.size:
                            continue
                        e = hi - lo
                        count = max(count, int(e.max()))
                        base = int(lo.min())
                        span = int(lo.max()) - base + 1
                        acc = np.bincount(e * span + (lo - base), weights=w, minlength=(bw + 1) * span)
                        Hb[:, base : base + span] += acc.reshape(bw + 1, span)
        bw = count
        ab = np.zeros((bw + 1, f))
        for e in range(bw + 1):  # cholesky_banded's upper storage: ab[bw - e, u + e] = H[u, u + e]
            ab[bw - e, e:] = Hb[e, : f - e]
        del Hb
        try:
            self.chol = cholesky_banded(ab, overwrite_ab=True, check_finite=False)
        except np.linalg.LinAlgError:
            raise FairsplineError(
                f"{what}: the system is singular; the measured points do not determine the "
                f"curve/surface — give more points, or alpha > 0"
            ) from None
        self.singular = False

    def _factor(self, what):
        from scipy.linalg import lapack

        d, du = self._S
        if self.degree == 3:  # symmetric positive definite tridiagonal
            dd, ee, info = lapack.dpttrf(d, du, overwrite_d=1, overwrite_e=1)
            lu = ("pt", dd, ee)
        else:  # upper bidiagonal: a back substitution per right-hand side, no factorisation
            ab = np.zeros((2, d.size))
            ab[0, 1:], ab[1] = du, d
            info = int(not np.all(d != 0))
            lu = ("tb", ab)
        self._S = None
        if info != 0:
            raise FairsplineError(f"{what}: the collocation system is singular; give more points")
        return lu

    def _solve_S(self, rhs):
        from scipy.linalg import lapack

        rhs = np.array(rhs, dtype=float)[:, None]  # a copy: the solve overwrites it, never the caller's data
        if self._lu[0] == "pt":
            x, info = lapack.dpttrs(self._lu[1], self._lu[2], rhs, overwrite_b=1)
        else:
            x, info = lapack.dtbtrs(self._lu[1], rhs, uplo="U", overwrite_b=1)
        return x[:, 0]

    def _blocks(self):
        return [(j, min(j + _BLOCK, self.n)) for j in range(0, self.n, _BLOCK)]

    def _z(self, j0, j1):
        """(index a, index b, weight a, weight b) of Z's rows j0..j1-1: y[phi - 1] and y[phi]."""
        free = self.free
        phi = np.cumsum(free[j0:j1]) - free[j0:j1] + int(np.count_nonzero(free[:j0]))
        Za = self.za[j0:j1]
        Ia = np.maximum(phi - 1, 0)
        Ib = np.minimum(phi, self.f - 1)
        Zb = np.where(phi <= self.f - 1, self.zb[j0:j1], 0.0)
        return Ia, Ib, Za, Zb

    def solve(self, values):
        """The fair interpolant of measured values.

        Parameters
        ----------
        values : (m, ...) array_like
            The measured points' values, in the order of ``known``.

        Returns
        -------
        V : (n, ...) array
            Control points, n = N - 1 + p.
        X : (r, ...) array
            The curve at the inserted (unknown) points.
        """
        from scipy.linalg import cho_solve_banded

        values = np.asarray(values, float)
        flat = values.reshape(values.shape[0], -1)
        n, p, k = self.n, self.degree, flat.shape[1]
        V = np.zeros((n, k))
        o, N = self._o, self.N
        for c in range(k):  # V_0: S^-1 P_K at the pivots, 0 at the free control points
            V[o : o + N, c][self.known] = self._solve_S(flat[:, c])
        kd = self._kd
        g = np.zeros((self.f, k))
        for j0, j1 in self._blocks():  # g = Z^T K V_0, (K V_0) by blocks
            h0, h1 = max(j0 - p, 0), min(j1 + p, n)
            W = V[h0:h1]
            KV = kd(0, j0, j1)[:, None] * V[j0:j1]
            for d in range(1, p + 1):
                up = kd(d, j0, min(j1, n - d))[:, None] * W[j0 - h0 + d : min(j1, n - d) - h0 + d]
                KV[: up.shape[0]] += up
                lo = max(j0, d)
                KV[lo - j0 :] += kd(d, lo - d, j1 - d)[:, None] * W[lo - d - h0 : j1 - d - h0]
            Ia, Ib, Za, Zb = self._z(j0, j1)
            base = int(Ia[0])
            span = int(Ib[-1]) - base + 1
            for c in range(k):  # Ia, Ib rise along the axis: accumulate over their range only
                g[base : base + span, c] += np.bincount(Ia - base, Za * KV[:, c], minlength=span)
                g[base : base + span, c] += np.bincount(Ib - base, Zb * KV[:, c], minlength=span)
        y = -cho_solve_banded((self.chol, False), g, check_finite=False)
        for j0, j1 in self._blocks():
            Ia, Ib, Za, Zb = self._z(j0, j1)
            V[j0:j1] += Za[:, None] * y[Ia] + Zb[:, None] * y[Ib]
        if not np.all(np.isfinite(V)):
            raise FairsplineError(
                "fair interpolate: the solve produced non-finite values; the data or weights make "
                "the system singular — give more points, fewer segments, or alpha > 0"
            )
        from .bspline import UniformBSpline

        X = UniformBSpline(V, p)(np.flatnonzero(~self.known).astype(float)) if self.r else np.zeros((0, k))
        tail = values.shape[1:]
        return V.reshape((n,) + tail), X.reshape((self.r,) + tail)

    @property
    def t(self):
        """The parameters of the N points: 0, 1, ..., N - 1 (made when asked for)."""
        return np.arange(self.N, dtype=float)

    def _kd(self, d, j0, j1):
        """Diagonal d of the scaled K (K[j, j + d]) at columns j0..j1-1."""
        if self._short:
            return self._band[d, j0:j1]
        head, mid, tail = self._ends
        p, n = self.degree, self.n
        out = np.full(max(j1 - j0, 0), mid[d])
        a, b = j0, min(j1, p)
        if b > a:
            out[: b - a] = head[d, a:b]
        a, b = max(j0, n - p), j1
        if b > a:
            out[a - j0 : b - j0] = tail[d, a - (n - p) : b - (n - p)]
        return out

    def energy(self, V):
        r""":math:`\sum_d V_d^T K V_d` (eq. 5), by blocks of control points.

        Parameters
        ----------
        V : (n, ...) array
            Control points.

        Returns
        -------
        float
            The energy of every coordinate, summed.
        """
        V = V.reshape(V.shape[0], -1)
        n, e = V.shape[0], 0.0
        for j0, j1 in self._blocks():
            A = V[j0:j1]
            e += float(np.einsum("i,ij,ij->", self._kd(0, j0, j1), A, A))
            for k in range(1, self.degree + 1):
                k1 = min(j1, n - k)
                if k1 > j0:
                    e += 2.0 * float(np.einsum("i,ij,ij->", self._kd(k, j0, k1), V[j0:k1], V[j0 + k : k1 + k]))
        return self._kscale * e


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

    P = [(w, Fu.T @ (Mu @ Fu), Fv.T @ (Mv @ Fv)) for w, Mu, Mv in terms]
    Huu = masked_hessian(P, unknown, Nv)
    try:
        return sl.cho_solve(sl.cho_factor(Huu, check_finite=False), rhs, check_finite=False)
    except sl.LinAlgError:
        return None


def masked_hessian(P, unknown, Nv):
    r""":math:`H_{yy}` for :math:`H = \sum w\, P_u \otimes P_v` (vec row-major) at the ``unknown`` cells
    (flat indices into a grid of ``Nv`` columns), from the dense (N_u, N_u) and (N_v, N_v) factors of
    ``P`` = [(w, P_u, P_v), ...]: entry ((i, j), (k, l)) is :math:`\sum w\, P_u[i, k]\, P_v[j, l]`.

    Parameters
    ----------
    P : list of (float, (N_u, N_u) array, (N_v, N_v) array).
    unknown : (n,) int, flat cell indices.  Nv : int.

    Returns
    -------
    (n, n) array
    """
    i, j = np.divmod(unknown, Nv)
    nu, nv = P[0][1].shape[1], P[0][2].shape[1]
    P = [(w, np.ravel(pu), np.ravel(pv)) for w, pu, pv in P]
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
    return Huu

r"""Fairing that acts on the measured data too: penalised least squares (beyond the paper).

The paper fairs only the inserted points; its approximation is the least-squares fit on the least
number of segments L meeting the tolerance, so the knot count is the only smoothing lever.  Here the
approximation minimises

.. math:: \|P - B V\|^2 + \lambda E(V),

with E the chosen energy (eq. 1 for curves; the product functional (16) or thin plate for surfaces) on
the same unit-spaced knots, and the normal equations :math:`(B^T B + \lambda K) V = B^T P`.  The
segments and :math:`\lambda` together meet a tolerance in the spirit of FITPACK's smoothing
(Dierckx 1993): enough segments to resolve the data, then :math:`\lambda` such that ``rms_error`` (eq.
15) equals the tolerance (:func:`solve_for_tolerance`; the residual grows with :math:`\lambda`).

* Curves (:class:`PenalizedCurve`): the system is banded (a cyclic band for closed curves), so each
  :math:`\lambda` costs one banded Cholesky factorisation, linear in the points.
* Complete grids (:class:`PenalizedGrid`): :math:`(A_u \otimes A_v + \lambda K) \mathrm{vec} V =
  \mathrm{vec}(B_u^T P B_v)`, solved by conjugate gradients preconditioned by fast diagonalisation
  (Lynch, Rice and Thomas 1964): in the basis :math:`Q` with :math:`Q^T A Q = I`, :math:`Q^T K_2 Q =
  \Lambda` of each direction every 1-D matrix of the energy is nearly diagonal, and the preconditioner
  keeps those diagonals.  For the product functional the basis diagonalises it exactly and one step is
  the solution; for thin plate a few steps are.
"""

from __future__ import annotations

import numpy as np

from .banded import SymBand, _cho_solve, _cholesky_bands, _gram_bands, band_energy_apply, band_terms
from .bspline import _local, collocation, stiffness, stiffness_bands
from .errors import FairsplineError

__all__ = ["PenalizedCurve", "PenalizedGrid", "penalty_basis", "solve_for_tolerance", "periodic_wrap"]

# the largest lambda tried, relative to the data's weight: beyond it the fit is the energy's own minimiser
_LAM_MAX_REL = 1e12
_LAM_MIN_REL = 1e-12
# the search's acceptance: log(rms / tol) within 0.1 % below 0
_ACCEPT = 1e-3
# where the corrected model aims, in log(value / tol): inside the acceptance, near its upper end
_AIM = -2.5e-4


def periodic_wrap(L, p):
    """(L + p, L) 0/1 matrix W mapping the L control points of a closed (periodic) curve to the L + p of the
    open uniform spline that equals it on [0, L]: open control j is periodic control j mod L."""
    import scipy.sparse as sp

    j = np.arange(L + p)
    return sp.csr_matrix((np.ones(L + p), (j, j % L)), shape=(L + p, L))


def _band_matvec1(D, V):
    """A V for the symmetric band matrix with upper diagonals D (p+1, n) and V (n, k)."""
    out = D[0][:, None] * V
    for k in range(1, D.shape[0]):
        out[:-k] += D[k, :-k, None] * V[k:]
        out[k:] += D[k, :-k, None] * V[:-k]
    return out


def _b_apply(seg, vals, V):
    """B V for the collocation matrix given as segments and basis values (:func:`~fairspline.core.bspline._local`)."""
    out = vals[:, :1] * V[seg]
    for k in range(1, vals.shape[1]):
        out += vals[:, k : k + 1] * V[seg + k]
    return out


def _bt_apply(seg, vals, P, n):
    """B^T P (n, dim) for the collocation matrix given as segments and basis values."""
    out = np.zeros((n, P.shape[1]))
    for k in range(vals.shape[1]):
        for d in range(P.shape[1]):
            out[:, d] += np.bincount(seg + k, weights=vals[:, k] * P[:, d], minlength=n)
    return out


class PenalizedCurve:
    r"""The curve system :math:`(B^T B + \lambda K) V = B^T P` for points P (m, dim) at parameters t on L unit
    segments of degree p, :math:`K = \alpha K_1 + \beta K_2` (eq. 5); ``closed``: a periodic spline of L
    control points.  :meth:`fit` solves for one :math:`\lambda` and returns (V, rss)."""

    def __init__(self, t, points, segments, degree, alpha, beta, closed=False):
        L, p = int(segments), int(degree)
        self.L, self.p, self.closed = L, p, closed
        self.points = P = np.asarray(points, float)
        self.t = t = np.asarray(t, float)
        n = L + p
        if closed:
            W = periodic_wrap(L, p)
            B = (collocation(t, L, p) @ W).tocsr()
            self._B = B
            self.A = (B.T @ B).tocsc()
            K = alpha * stiffness(L, p, 1) + beta * stiffness(L, p, 2)
            self.K = (W.T @ K @ W).tocsc()
            self.BtP = B.T @ P
            self.scale = float(self.A.diagonal().mean()) / max(float(self.K.diagonal().mean()), 1e-300)
        else:
            # B is kept as each point's segment and its p + 1 basis values: B V and B^T P are p + 1 products
            # of point-length arrays, with no sparse matrix built per fit (the tolerance search builds many)
            self._seg, self._vals = seg, vals = _local(t, L, p, 0)
            self.AD = _gram_bands(seg, vals, n)
            self.KD = alpha * stiffness_bands(L, p, 1) + beta * stiffness_bands(L, p, 2)
            self.BtP = _bt_apply(seg, vals, P, n)
            self.scale = float(self.AD[0].mean()) / max(float(self.KD[0].mean()), 1e-300)

    @property
    def B(self):
        """The collocation matrix (sparse); for the open form built on request."""
        if self.closed:
            return self._B
        return collocation(self.t, self.L, self.p).tocsr()

    def fit(self, lam):
        """Control points (L + p, dim), open form even when closed, and the residual sum of squares."""
        import scipy.sparse.linalg as spla

        what = f"a penalised fit of {len(self.t)} points on {self.L} segments (lambda {lam:.3g})"
        if self.closed:
            M = (self.A + lam * self.K).tocsc()
            try:
                lu = spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
            except RuntimeError:
                raise FairsplineError(f"{what}: the system is singular; give fewer segments or more points") from None
            Vp = lu.solve(np.ascontiguousarray(self.BtP))
            V = Vp[np.arange(self.L + self.p) % self.L]
            res = self.points - self._B @ Vp
        else:
            V = _cho_solve(_cholesky_bands(self.AD + lam * self.KD, what), self.BtP)
            res = self.points - _b_apply(self._seg, self._vals, V)
        return V, float(np.einsum("ij,ij->", res, res))

    def energy(self, V):
        r""":math:`\sum_d V_d^T K V_d` of the open-form control points (eq. 5)."""
        if self.closed:
            Vp = V[: self.L]
            return float(np.einsum("ij,ij->", Vp, self.K @ Vp))
        return float(np.einsum("ij,ij->", V, _band_matvec1(self.KD, V)))


class PenalizedGrid:
    r"""The complete-grid system :math:`(A_u \otimes A_v + \lambda K)\, \mathrm{vec} V = \mathrm{vec}(B_u^T P
    B_v)` (every cell a data point), for any energy given as Kronecker terms (w, M_u, M_v).

    ``basis`` = (M_u, M_v): the 1-D matrices whose generalized eigenvectors against :math:`A = B^T B` make
    the preconditioner (the energy's dominant terms; the product functional's own factors make it exact).
    Arrays are held coordinate-first, (dim, nu, nv), so that every product is a matrix product.
    """

    def __init__(self, t_u, t_v, values, segments, degree, terms, basis):
        import scipy.linalg as sl

        (Lu, Lv), (pu, pv) = segments, degree
        Z = np.asarray(values, float)
        self.dim = Z.shape[2]
        self.Zc = np.ascontiguousarray(np.moveaxis(Z, 2, 0))  # (dim, Nu, Nv)
        self.Bu = collocation(t_u, Lu, pu).tocsr()
        self.Bv = collocation(t_v, Lv, pv).tocsr()
        self.Au = (self.Bu.T @ self.Bu).tocsr()
        self.Av = (self.Bv.T @ self.Bv).tocsr()
        self.terms = terms
        self.bterms = band_terms(terms, degree)
        self.bAu, self.bAv = SymBand.from_sparse(self.Au, pu), SymBand.from_sparse(self.Av, pv)
        self.n = (Lu + pu, Lv + pv)
        self.b = self._sandwich(self.Bu.T, self.Zc, self.Bv.T)  # B_u^T P B_v, (dim, nu, nv)
        self.total = float(np.einsum("kij,kij->", self.Zc, self.Zc))
        mean_a = float(self.Au.diagonal().mean()) * float(self.Av.diagonal().mean())
        mean_k = sum(w * Mu.diagonal().mean() * Mv.diagonal().mean() for w, Mu, Mv in terms)
        self.scale = mean_a / max(float(mean_k), 1e-300)
        # with knots at the data (L = N - 1) A is singular along splines vanishing at every cell, which the
        # energy holds; a shift of 1e-8 of the mass matrix keeps the basis definite there
        self.Q = [
            sl.eigh(
                M.toarray(), (A + (1e-8 * A.diagonal().mean() / G.diagonal().mean()) * G).toarray(), check_finite=False
            )[1]
            for A, M, G in ((self.Au, basis[0], stiffness(Lu, pu, 0)), (self.Av, basis[1], stiffness(Lv, pv, 0)))
        ]
        # every term's factors in the eigenbases, kept on the diagonal: the preconditioner's spectrum
        self.diag = [(w, _qdiag(self.Q[0], Mu), _qdiag(self.Q[1], Mv)) for w, Mu, Mv in terms]
        self.V = None  # the last solution (dim, nu, nv): the warm start of the next lambda
        self._warm = None  # (V, A_u V A_v, K V) of the last solution
        self.iterations = 0

    @staticmethod
    def _sandwich(Mu, X, Mv):
        """M_u X_d M_v^T for every coordinate d of X (dim, a, b), M sparse or dense."""
        dim, a, b = X.shape
        T = (Mu @ X.transpose(1, 0, 2).reshape(a, dim * b)).reshape(-1, dim, b).transpose(1, 0, 2)
        return np.ascontiguousarray(
            (Mv @ T.transpose(2, 0, 1).reshape(b, -1)).reshape(-1, dim, T.shape[1]).transpose(1, 2, 0)
        )

    def surface_values(self, V):
        """B_u V B_v^T: the surface at every cell, (dim, Nu, Nv)."""
        return self._sandwich(self.Bu, V, self.Bv)

    def fit(self, lam, rtol=1e-10, maxiter=200, rss=True):
        """Control points (nu, nv, dim) and the residual sum of squares over every cell (None without
        ``rss``), for one lambda."""
        Qu, Qv = self.Q
        D = np.ones(self.n)
        for w, du, dv in self.diag:
            D += (lam * w) * np.multiply.outer(du, dv)
        Dinv = 1.0 / D
        precond = lambda R: Qu @ (((Qu.T @ R) @ Qv) * Dinv) @ Qv.T
        dot = lambda x, y: float(np.einsum("kij,kij->", x, y))
        b = self.b
        # A_u x A_v and K x are carried along with x (and kept with the solution for the next lambda, whose
        # first residual is then b - (A_u x A_v + lam K x) without a product): one operator product less per fit
        warm = self._warm
        if self.V is not None and warm is not None and warm[0] is self.V:
            x, AVAx, KVx = (w.copy() for w in warm)
        else:
            x = precond(b) if self.V is None else self.V.copy()
            AVAx, KVx = self._parts(x)
        r = b - (AVAx + lam * KVx)
        z = precond(r)
        p = z.copy()
        rz = dot(r, z)
        # converged when every coordinate is, each against its own right-hand side: a DEM's x and y (large,
        # planar) would otherwise hide the residual of z, whose relief is what the fit is judged by
        per = lambda x: np.sqrt(np.einsum("kij,kij->k", x, x))
        nb = per(b)
        nb[nb == 0] = 1.0
        it = 0
        while float((per(r) / nb).max()) > rtol and it < maxiter:
            AVAp, KVp = self._parts(p)
            Ap = AVAp + lam * KVp
            a = rz / dot(p, Ap)
            x += a * p
            AVAx += a * AVAp
            KVx += a * KVp
            r -= a * Ap
            z = precond(r)
            rz, rz_old = dot(r, z), rz
            p = z + (rz / rz_old) * p
            it += 1
        self.iterations += it
        self.V = x
        self._warm = (x, AVAx, KVx)
        if not rss:
            return np.ascontiguousarray(np.moveaxis(x, 0, 2)), None
        ss = self.total - 2.0 * dot(b, x) + dot(x, AVAx)
        return np.ascontiguousarray(np.moveaxis(x, 0, 2)), ss

    def _parts(self, V):
        """A_u V A_v and K V, the data's and the energy's halves of the system's product, of V (dim, nu, nv)."""
        return self.bAu.left(self.bAv.right(V)), band_energy_apply(self.bterms, V)

    def guess_lambda(self, target_ss, share=None):
        """The lambda at which the preconditioner's own solution (the energy kept diagonal in the eigenbases)
        has residual ``target_ss`` (over every cell; over the measured ones given ``share``, see
        :meth:`rms_model`): O(cells) per trial, no solve, so the search for the exact lambda starts within a
        few per cent of it."""
        ss0, rise = self._ss_model(target_ss, share)
        lo, hi = np.log(self.scale) - 40.0, np.log(self.scale) + 40.0
        need = target_ss - ss0
        if rise(np.exp(hi)) <= need:
            return self.scale
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if rise(np.exp(mid)) < need else (lo, mid)
        return float(np.exp(0.5 * (lo + hi)))

    def _ss_model(self, target_ss, share=None):
        r"""(ss0, rise): the residual of the preconditioner's own solution is :math:`ss_0 +
        \mathrm{rise}(\lambda)`, in the basis where :math:`A \otimes A = I` (over every cell; given ``share``,
        that share of it: see :meth:`rms_model`)."""
        Qu, Qv = self.Q
        b, total = self.b, self.total
        if share is not None:
            # the data less its mean: B-splines reproduce constants, so ss(0) is the same in exact arithmetic,
            # and the difference below loses digits against |P - mean|^2 instead of |P|^2 (on a scan some
            # 1e8 times the residual, which it then could not even bound)
            c = self.Zc.reshape(self.dim, -1).mean(axis=1)
            ones_u, ones_v = np.asarray(self.Bu.sum(axis=0)).ravel(), np.asarray(self.Bv.sum(axis=0)).ravel()
            b = b - c[:, None, None] * np.multiply.outer(ones_u, ones_v)
            total = float(np.sum((self.Zc - c[:, None, None]) ** 2))
        bh2 = ((Qu.T @ b) @ Qv) ** 2
        Dk = sum(w * np.multiply.outer(du, dv) for w, du, dv in self.diag)
        # ss(lam) = ss(0) + sum b^2 (1 - 1/D)^2 in the basis where A (x) A = I: the increase over least squares
        # is summed exactly; ss(0) = |P|^2 - sum b^2 is a difference of large numbers, so only bounded
        f = 1.0 if share is None else float(share)
        ss0 = f * min(max(total - float(bh2.sum()), 0.0), 0.9 * target_ss / f)
        rise = lambda lam: f * float(np.sum(bh2 * (lam * Dk / (1.0 + lam * Dk)) ** 2))
        return ss0, rise

    def rms_model(self, target_ss, count, share=None):
        r"""The RMS that the preconditioner's own solution predicts, as a function of :math:`\lambda`.

        :math:`\mathrm{model}(\lambda) = \sqrt{(ss_0 + \mathrm{rise}(\lambda)) / (\mathrm{count} - 1)}`, the
        residual of :meth:`guess_lambda` (the energy kept diagonal in the eigenbases), increasing in
        :math:`\lambda`; O(cells) per call, no solve.  :func:`solve_for_tolerance` calibrates it by the fits it
        makes and steps to where the calibrated model meets the tolerance.

        Parameters
        ----------
        target_ss : float
            The residual sum of squares sought; it bounds :math:`ss_0`, which the model can only bound.
        count : int
            The cells the RMS is over (eq. 15).
        share : float, optional
            With unknown cells (filled before the fit), the measured cells' share of all: the model's
            residual is over every cell, and the measured ones' is taken as that share of it (the filled cells
            are smooth; on face000 the measured residual's growth with :math:`\lambda` is 0.98 of the share's);
            :math:`ss_0` is then computed from the data less its mean.  None: every cell counts (the
            residual over all cells; ``count`` is then theirs).

        Returns
        -------
        callable
            ``model(lam)`` -> float.
        """
        ss0, rise = self._ss_model(target_ss, share)
        return lambda lam: float(np.sqrt((ss0 + rise(lam)) / max(count - 1, 1)))

    def masked_median(self, V, known, judged=None):
        """Median distance from the ``judged`` cells (default: the ``known`` ones) to the surface, and the
        residual sum of squares over the ``known`` cells."""
        R = self.surface_values(np.ascontiguousarray(np.moveaxis(V, 2, 0))) - self.Zc
        d2 = np.einsum("kij,kij->ij", R, R)
        return float(np.sqrt(np.median(d2[known if judged is None else judged]))), float(d2[known].sum())

    def masked_rss(self, V, known):
        """Residual sum of squares over the ``known`` cells for control points V (nu, nv, dim)."""
        R = self.surface_values(np.ascontiguousarray(np.moveaxis(V, 2, 0))) - self.Zc
        R *= known
        return float(np.einsum("kij,kij->", R, R))


def penalty_basis(energy, segments, degree, alpha, beta):
    """The 1-D matrices whose eigenvectors precondition the penalised grid system: the product
    functional's own factors (exact), else each direction's bending (or stretching) matrix.

    Parameters
    ----------
    energy : str
        A name of :data:`fairspline.core.energies.ENERGIES`.
    segments, degree : (int, int)
        Knot spans and degrees along u and v.
    alpha, beta : (float, float)
        The energy's weights along u and v.

    Returns
    -------
    (M_u, M_v)
        Sparse 1-D matrices for :class:`PenalizedGrid`'s ``basis``.
    """
    from .energies import grid_energy_terms

    if energy == "paper":
        ((_, Mu, Mv),) = grid_energy_terms("paper", segments, degree, alpha, beta)
        return Mu, Mv
    return tuple(stiffness(L, p, 2 if bb > 0 else 1) for L, p, bb in zip(segments, degree, beta))


def _qdiag(Q, M):
    """diag(Q^T M Q) without forming the product's off-diagonal part."""
    return np.einsum("ij,ij->j", Q, M @ Q)


def solve_for_tolerance(fit, tol, scale, count, guess=None, measure=None, model=None):
    r"""The :math:`\lambda` whose fit has ``rms_error`` at most ``tol`` and as close to it as a safeguarded
    secant search on :math:`\log\lambda` gets (0.1 % of the tolerance), with the fit.

    ``fit(lam)`` returns (result, rss); rms = sqrt(rss / (count - 1)), eq. (15), grows with lam; or, given
    ``measure``, the value ``measure(second output)`` is what meets ``tol`` (it must grow with lam too).
    ``scale`` is the lambda that weighs the energy like the data (ratio of mean diagonals); the search
    brackets from ``guess`` in steps of 2 when given (a close estimate), else from ``scale`` in steps of 100.  Returns
    (lam, result, rms); lam is the largest tried (relative ``_LAM_MAX_REL``) when even that meets the
    tolerance, and 0 when only the plain least-squares fit does.

    ``model(lam)``, with ``guess``: a cheap prediction of the measured value, increasing in lam
    (:meth:`PenalizedGrid.rms_model`).  The first steps then go where the model, corrected by the fits made
    so far (:func:`_model_steps`), meets the tolerance, instead of steps of 2 from the guess; the search
    ends as without it (the same acceptance), in fewer fits.
    """
    rms = measure or (lambda ss: float(np.sqrt(max(ss, 0.0) / max(count - 1, 1))))
    cache = {}

    def at(x):
        if x not in cache:
            res, ss = fit(float(np.exp(x)) if np.isfinite(x) else 0.0)
            cache[x] = (res, rms(ss))
        return cache[x]

    # judged against the tolerance less a rounding margin: the fit's reported RMS is evaluated anew from its
    # surface, and a lambda the search lands on at the tolerance itself could then read a unit above it
    tol = tol * (1.0 - 1e-9)
    x0 = np.log(scale)
    lo_x = hi_x = None
    x = x0 if guess is None else np.log(guess)
    step = np.log(100.0 if guess is None else 2.0)
    if model is not None and guess is not None:
        g = lambda x: np.log(max(at(x)[1], 1e-300) / tol)
        x, lo_x, hi_x = _model_steps(
            g, model, tol, x, x0 + np.log(_LAM_MIN_REL), x0 + np.log(_LAM_MAX_REL), offset=measure is None
        )
        if lo_x is not None and -g(lo_x) <= _ACCEPT:  # within the acceptance: no bracket needed
            return float(np.exp(lo_x)), *at(lo_x)
    # bracket: rms(lo) <= tol < rms(hi), stepping by factors of 100 from the data's own weight
    while lo_x is None or hi_x is None:
        if at(x)[1] <= tol:
            lo_x = x
            x += step
            if hi_x is None and x > x0 + np.log(_LAM_MAX_REL):  # the energy's own minimiser meets it
                return float(np.exp(lo_x)), *at(lo_x)
        else:
            hi_x = x
            x -= step
            if lo_x is None and x < x0 + np.log(_LAM_MIN_REL):
                raise FairsplineError(
                    f"the tolerance {tol:.3g} cannot be reached on these segments: even without "
                    f"smoothing the RMS error is {at(x + step)[1]:.3g}"
                )
    # Illinois regula falsi on g(x) = log(rms / tol), keeping the bracket
    g = lambda x: np.log(max(at(x)[1], 1e-300) / tol)
    glo, ghi = g(lo_x), g(hi_x)
    side = 0
    for _ in range(60):
        # rms within 0.1 % below the tolerance, or lambda to 0.1 %, or the bracket within 0.1 % above and 1 % below
        if -glo <= _ACCEPT or hi_x - lo_x < 1e-3 or (ghi <= 1e-3 and -glo <= 1e-2):
            break
        x = hi_x - ghi * (hi_x - lo_x) / (ghi - glo) if ghi != glo else 0.5 * (lo_x + hi_x)
        x = min(max(x, lo_x + 1e-3 * (hi_x - lo_x)), hi_x - 1e-3 * (hi_x - lo_x))
        gx = g(x)
        if gx <= 0:
            lo_x, glo = x, gx
            if side == -1:
                ghi *= 0.5
            side = -1
        else:
            hi_x, ghi = x, gx
            if side == 1:
                glo *= 0.5
            side = 1
    return float(np.exp(lo_x)), *at(lo_x)


def _model_steps(g, model, tol, x, x_min, x_max, offset=True, tries=6):
    r"""The first steps of :func:`solve_for_tolerance` on :math:`x = \log\lambda`, guided by a model.

    The measured value v of the fits is taken as :math:`v^2 \approx a + b\,\mathrm{model}(\lambda)^2` (the
    model's residual up to the offset of its least-squares part, which it can only bound, and a scale): after
    one fit b = 1 and a matches it (``offset``, for an RMS; else a = 0 and b matches it: a median is a share
    of the RMS), after two or more (a, b) match the last two (the one-fit form where they give no positive
    scale).  The next x is where that calibrated model is ``_AIM`` below the tolerance in
    :math:`\log(v/\mathrm{tol})`.  Stops at a fit within the acceptance, at a bracket, after ``tries`` fits,
    or where the calibrated model has no such x in [x_min, x_max] (the caller's steps take over).  Returns
    (x, lo, hi): where the caller's steps go on, and the largest meeting and least violating x seen (None if
    none).  ``g(x)`` = :math:`\log(v/\mathrm{tol})` of the fit at x."""
    lo = hi = None
    seen = []  # (x, v^2, model^2)
    q = lambda y: model(float(np.exp(y))) ** 2
    want = (tol * np.exp(_AIM)) ** 2
    for _ in range(tries):
        gx = g(x)
        seen.append((x, (tol * np.exp(gx)) ** 2, q(x)))
        if gx <= 0:
            lo = x if lo is None else max(lo, x)
        else:
            hi = x if hi is None else min(hi, x)
        if (lo is not None and -g(lo) <= _ACCEPT) or (lo is not None and hi is not None):
            break
        b = 1.0 if offset else seen[-1][1] / max(seen[-1][2], 1e-300)
        if len(seen) > 1:
            (_, v1, q1), (_, v2, q2) = seen[-2], seen[-1]
            if q2 != q1 and (v2 - v1) / (q2 - q1) > 0:
                b = (v2 - v1) / (q2 - q1)
        a = seen[-1][1] - b * seen[-1][2]
        h = lambda y, a=a, b=b: a + b * q(y) - want  # increasing in y
        lo_y, hi_y = (x, min(x + 20.0, x_max)) if gx <= 0 else (max(x - 20.0, x_min), x)
        h_lo, h_hi = h(lo_y), h(hi_y)
        if not (h_lo < 0 < h_hi):
            break
        for _ in range(60):  # Illinois on the model: O(cells) per step, no fit
            y = hi_y - h_hi * (hi_y - lo_y) / (h_hi - h_lo)
            hy = h(y)
            if abs(hy) <= 1e-6 * want or hi_y - lo_y < 1e-9:
                break
            if hy < 0:
                lo_y, h_lo = y, hy
                h_hi *= 0.5
            else:
                hi_y, h_hi = y, hy
                h_lo *= 0.5
        if abs(y - x) < 1e-9:
            break
        x = y
    # where the caller's steps of 2 go on: from the bracket's open side
    if lo is not None and hi is None:
        return lo + np.log(2.0), lo, hi
    if hi is not None and lo is None:
        return hi - np.log(2.0), lo, hi
    return x, lo, hi

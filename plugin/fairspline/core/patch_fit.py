# SPDX-License-Identifier: GPL-3.0-or-later
r"""The fair interpolation of a small grid with missing cells in dense numpy: the hole patches' fit.

The same solution as :func:`fairspline.core.solvers.solve_masked_grid` on its direct path (paper eq.
18-24, no inserted rows or columns): the control net is :math:`V = F_u Z F_v^T`, :math:`F` the 1-D fair
interpolation operators (eq. 6-11, the end conditions the free unknowns minimising :math:`V^T K V`), and
the missing cells y of the completed grid Z solve :math:`H_{yy}\, y = -H_{yk}\, z_k`,
:math:`H = \sum w\, (F_u^T M_u F_u) \otimes (F_v^T M_v F_v)`.  Here every matrix is dense: the grids of
a hole patch have some 10-40 lines and at most :data:`MAX_UNKNOWN` missing cells, where the dense
operators cost less than building sparse and banded ones, and the solve needs only numpy's LAPACK
(the Cholesky factorisation) -- no scipy to import for a mesh fill.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bspline import UniformBSplineSurface, _local, check_degree, stiffness_bands
from .energies import _pair, _terms
from .errors import FairsplineError
from .solvers import masked_hessian

__all__ = ["MAX_LINES", "MAX_UNKNOWN", "PatchFit", "cho_solve_dense", "interpolate_patch", "masked_grid_dense"]

#: the most missing cells solved densely (a Cholesky factorisation of n^3 / 3 flops: 1500 is some 1.1 GFlop)
MAX_UNKNOWN = 1500
#: the most grid lines along either axis (the dense KKT system of a line has about 2 N unknowns)
MAX_LINES = 256


def _dense_band(D):
    """The symmetric (n, n) matrix with upper diagonals D (k + 1, n): ``M[j, j + k] = D[k, j]``."""
    n = D.shape[1]
    M = np.diag(D[0].copy())
    for k in range(1, D.shape[0]):
        idx = np.arange(n - k)
        M[idx, idx + k] = D[k, : n - k]
        M[idx + k, idx] = D[k, : n - k]
    return M


def interpolation_operator(N, degree, alpha, beta):
    r"""The dense (N - 1 + p, N) map F from N values at the joints of N - 1 unit segments to the control
    points of their fair interpolation: the saddle point of :math:`V^T K V` (eq. 5, K scaled to a mean
    diagonal of 1, which does not change the minimiser) subject to :math:`B V = P` (eq. 6-11),

    .. math::  \begin{pmatrix} K & B^T \\ B & 0 \end{pmatrix}
               \begin{pmatrix} V \\ \lambda \end{pmatrix} = \begin{pmatrix} 0 \\ P \end{pmatrix},

    solved for :math:`P = I`.

    Parameters
    ----------
    N : int, the values (at least 2).  degree : int, p.  alpha, beta : float, the energy's weights.

    Returns
    -------
    (N - 1 + p, N) array

    Raises
    ------
    FairsplineError
        Where the system is singular.
    """
    p = check_degree(degree)
    L = N - 1
    n = L + p
    KD = alpha * stiffness_bands(L, p, 1) + beta * stiffness_bands(L, p, 2)
    KD = KD / max(float(KD[0].mean()), 1e-300)
    seg, vals = _local(np.arange(N, dtype=float), L, p, 0)
    B = np.zeros((N, n))
    for a in range(p + 1):
        B[np.arange(N), seg + a] = vals[:, a]
    A = np.zeros((n + N, n + N))
    A[:n, :n] = _dense_band(KD)
    A[:n, n:] = B.T
    A[n:, :n] = B
    rhs = np.zeros((n + N, N))
    rhs[n:] = np.eye(N)
    try:
        F = np.linalg.solve(A, rhs)[:n]
    except np.linalg.LinAlgError:
        F = None
    if F is None or not np.all(np.isfinite(F)):
        raise FairsplineError(
            f"fair interpolation of {N} points: the system is singular; give more points, or alpha > 0"
        )
    return F


def cho_solve_dense(C, b, block=64):
    r""":math:`(C C^T)^{-1} b` for a lower Cholesky factor C (numpy's): forward then back substitution
    by blocks of ``block`` rows, each diagonal block solved by LAPACK and the rest of the rows updated by
    one product -- O(n^2) per column of b, where numpy has no triangular solve of its own.

    Parameters
    ----------
    C : (n, n) lower-triangular array, ``np.linalg.cholesky``'s factor.  b : (n, k) or (n,) array.
    block : int, rows per block.

    Returns
    -------
    array shaped like b
    """
    n = C.shape[0]
    y = np.array(b, dtype=float, copy=True)
    for s in range(0, n, block):  # C y = b
        e = min(n, s + block)
        y[s:e] = np.linalg.solve(C[s:e, s:e], y[s:e])
        y[e:] -= C[e:, s:e] @ y[s:e]
    for e in range(n, 0, -block):  # C^T x = y
        s = max(0, e - block)
        y[s:e] = np.linalg.solve(C[s:e, s:e].T, y[s:e])
        y[:s] -= C[s:e, :s].T @ y[s:e]
    return y


def masked_grid_dense(values, known, *, degree, alpha, beta, energy):
    r"""Control net (N_u - 1 + p_u, N_v - 1 + p_v, dim) of the fair interpolation of ``values``
    (N_u, N_v, dim) at its ``known`` cells (see the module's notes), or None where the dense path does
    not apply: more than :data:`MAX_LINES` lines or :data:`MAX_UNKNOWN` missing cells, or a Hessian
    :math:`H_{yy}` that is not definite (the caller then uses the engine's solver).

    Parameters
    ----------
    values : (N_u, N_v, dim) array; cells outside ``known`` are not read.
    known : (N_u, N_v) bool.
    degree, alpha, beta : (u, v) pairs.
    energy : a name of :data:`~fairspline.core.energies.ENERGIES` or an
        :class:`~fairspline.core.energies.Energy`.

    Returns
    -------
    (N_u - 1 + p_u, N_v - 1 + p_v, dim) array or None
    """
    known = np.asarray(known, bool)
    Nu, Nv = known.shape
    unknown = np.flatnonzero(~known.ravel())
    if max(Nu, Nv) > MAX_LINES or unknown.size > MAX_UNKNOWN or min(Nu, Nv) < 2:
        return None
    (pu, pv), (au, av), (bu, bv) = degree, alpha, beta
    Fu, Fv = interpolation_operator(Nu, pu, au, bu), interpolation_operator(Nv, pv, av, bv)
    dense = {}

    def S(axis, d):  # the stiffness matrices K_d of each axis, dense
        if (axis, d) not in dense:
            L, p = (Nu - 1, pu) if axis == 0 else (Nv - 1, pv)
            dense[axis, d] = _dense_band(stiffness_bands(L, p, d))
        return dense[axis, d]

    terms = _terms(energy, S, alpha, beta, True)
    P = [(w, Fu.T @ (Mu @ Fu), Fv.T @ (Mv @ Fv)) for w, Mu, Mv in terms]
    dim = values.shape[2]
    Z = np.ascontiguousarray(np.moveaxis(np.where(known[..., None], values, 0.0), 2, 0), dtype=float)
    if unknown.size:
        # -H_yk z_k: H applied to the grid with its missing cells zero, at the missing cells
        HZ = sum(w * (Pu @ Z @ Pv) for w, Pu, Pv in P).reshape(dim, -1)
        rhs = -HZ[:, unknown].T
        H = masked_hessian(P, unknown, Nv)
        try:
            C = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return None
        x = cho_solve_dense(C, rhs)
        if not np.all(np.isfinite(x)):
            return None
        Z.reshape(dim, -1)[:, unknown] = x.T
    V = np.stack([Fu @ Z[d] @ Fv.T for d in range(dim)], axis=2)
    return np.ascontiguousarray(V)


@dataclass(frozen=True)
class PatchFit:
    """The parts of a :class:`~fairspline.core.surfaces.SurfaceFit` a hole patch reads: ``surface`` and
    ``parameters`` (u of each grid row, v of each grid column: the cell indices, unit knots)."""

    surface: UniformBSplineSurface
    parameters: tuple


def interpolate_patch(grid, mask, *, alpha=(0.01, 0.01), beta=(1.0, 1.0), energy="thin-plate", degree=3):
    """The fair interpolation of a hole patch's grid at its ``mask`` cells, no inserted rows or columns:
    what ``interpolate_surface(grid, mask=mask, adp=False, ...)`` solves, by :func:`masked_grid_dense`
    where it applies, else by that engine call.

    Parameters
    ----------
    grid : (nu, nv, dim) array; cells outside ``mask`` are not read.
    mask : (nu, nv) bool, True where a cell is known.
    alpha, beta, energy, degree
        As for :func:`fairspline.core.surfaces.interpolate_surface`.

    Returns
    -------
    PatchFit or SurfaceFit
        Either has ``surface`` and ``parameters``.
    """
    g = np.asarray(grid, float)
    m = np.asarray(mask, bool)
    a, b = (tuple(float(v) for v in _pair(x, n)) for x, n in ((alpha, "alpha"), (beta, "beta")))
    d = tuple(check_degree(int(v)) for v in _pair(degree, "degree"))
    V = None
    weights = min(a + b) >= 0 and a[0] + b[0] > 0 and a[1] + b[1] > 0  # else the engine says what is wrong
    if weights and g.ndim == 3 and m.shape == g.shape[:2] and m.any() and np.isfinite(g[m]).all():
        V = masked_grid_dense(g, m, degree=d, alpha=a, beta=b, energy=energy)
    if V is None or not np.all(np.isfinite(V)):
        from .surfaces import interpolate_surface  # the engine (and scipy) only where the dense path does not apply

        return interpolate_surface(g, mask=m, adp=False, alpha=alpha, beta=beta, energy=energy, degree=degree)
    u, v = (np.arange(n, dtype=float) for n in m.shape)
    return PatchFit(UniformBSplineSurface(V, d), (u, v))

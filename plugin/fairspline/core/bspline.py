r"""Uniform B-splines of any degree on unit knot spacing.

A degree-:math:`p` spline with :math:`L` segments has the uniform knots :math:`-p, \dots, L+p`, the
domain :math:`[0, L]` and :math:`n = L + p` control points.  Basis function :math:`B_i` is supported on
:math:`[i-p, i+1]`; on segment :math:`s` (:math:`t \in [s, s+1]`) the non-zero ones are
:math:`B_s, \dots, B_{s+p}`, polynomials in the local coordinate :math:`x = t - s` whose coefficients
come exactly (in rational arithmetic) from the truncated-power form of the cardinal B-spline

.. math:: N_p(y) = \frac{1}{p!} \sum_{k=0}^{p+1} (-1)^k \binom{p+1}{k} (y - k)_+^p,
          \qquad B_i(t) = N_p(t - i + p).

The energy matrices are the exact integrals :math:`K_d = \int_0^L B^{(d)} B^{(d)T} dt`; for cubics
``local_stiffness(3, 1)`` and ``local_stiffness(3, 2)`` are the paper's :math:`K_{1s}` and
:math:`K_{2s}` of eq. (4), and ``stiffness`` assembles them over the segments into the band matrices of
eq. (5).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from math import comb, factorial

import numpy as np

from .errors import FairsplineError, require

__all__ = [
    "basis_polynomials",
    "local_stiffness",
    "stiffness",
    "stiffness_bands",
    "collocation",
    "UniformBSpline",
    "UniformBSplineSurface",
    "check_degree",
]

MIN_DEGREE, MAX_DEGREE = 2, 5


def check_degree(degree):
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or not MIN_DEGREE <= degree <= MAX_DEGREE:
        raise FairsplineError(f"degree is {degree!r}; give an integer from {MIN_DEGREE} to {MAX_DEGREE} (3 = cubic)")
    return int(degree)


@lru_cache(maxsize=None)
def _basis_fractions(p):
    """M[j][d]: coefficient of x**d in B_{s+j}(s + x), exact rationals."""
    rows = []
    for j in range(p + 1):
        coef = [Fraction(0)] * (p + 1)
        for k in range(p - j + 1):
            c = Fraction((-1) ** k * comb(p + 1, k), factorial(p))
            a = p - j - k  # (x + a)^p expanded
            for d in range(p + 1):
                coef[d] += c * comb(p, d) * Fraction(a) ** (p - d)
        rows.append(coef)
    return tuple(tuple(r) for r in rows)


def _differentiate(rows, order):
    out = []
    for r in rows:
        r = list(r)
        for _ in range(order):
            r = [r[d + 1] * (d + 1) for d in range(len(r) - 1)] + [Fraction(0)]
        out.append(r)
    return out


@lru_cache(maxsize=None)
def basis_polynomials(degree, deriv=0):
    """(p+1, p+1) array M with ``B_{s+j}^{(deriv)}(s + x) = sum_d M[j, d] x**d`` on any segment s."""
    return np.array(_differentiate(_basis_fractions(degree), deriv), dtype=float)


@lru_cache(maxsize=None)
def _local_stiffness_exact(p, d):
    rows = _differentiate(_basis_fractions(p), d)
    g = [[Fraction(0)] * (p + 1) for _ in range(p + 1)]
    for a in range(p + 1):
        for b in range(p + 1):
            g[a][b] = sum(
                (rows[a][i] * rows[b][k] / (i + k + 1) for i in range(p + 1) for k in range(p + 1)), Fraction(0)
            )
    return g


def local_stiffness(degree, deriv):
    r"""Local matrix :math:`\int_0^1 B_s^{(d)} B_s^{(d)T} dx` of one unit segment, (p+1, p+1).

    ``deriv=0`` is the Gram (mass) matrix; 1 and 2 are the stretching and bending matrices
    :math:`K_{1s}`, :math:`K_{2s}` (paper eq. 4 for cubics).
    """
    p = check_degree(degree)
    return np.array(_local_stiffness_exact(p, int(deriv)), dtype=float)


def stiffness_bands(segments, degree=3, deriv=2):
    r"""Upper diagonals of :math:`K_d`: row k of the (p+1, L+p) result holds :math:`K_d[j, j+k]` at column j.

    Segment s adds the local matrix at (s, s), so :math:`K_d[j, j+k] = \sum_a k_{a, a+k}` over the local
    rows a of the segments s = j - a in 0..L-1 -- O((L + p) p^2) work and no (L, p+1, p+1) index arrays.
    """
    p = check_degree(degree)
    L = int(segments)
    loc = local_stiffness(p, deriv)
    D = np.zeros((p + 1, L + p))
    for k in range(p + 1):
        for a in range(p + 1 - k):
            D[k, a : a + L] += loc[a, a + k]
    return D


def energy_bands(segments, degree, alpha, beta):
    r"""Upper diagonals of :math:`K = \alpha K_1 + \beta K_2` (eq. 5), as :func:`stiffness_bands` but
    from the combined local matrix: one (p+1, L+p) array, not three.

    Parameters
    ----------
    segments : int
        L, the number of unit segments.
    degree : int
        p.
    alpha, beta : float
        Stretching and bending weights.

    Returns
    -------
    (p + 1, L + p) array
        Row k holds :math:`K[j, j + k]` at column j.
    """
    p = check_degree(degree)
    L = int(segments)
    loc = alpha * local_stiffness(p, 1) + beta * local_stiffness(p, 2)
    D = np.zeros((p + 1, L + p))
    for k in range(p + 1):
        for a in range(p + 1 - k):
            D[k, a : a + L] += loc[a, a + k]
    return D


def stiffness(segments, degree=3, deriv=2):
    r"""Global :math:`K_d = \int_0^L B^{(d)} B^{(d)T} dt` over L unit segments (sparse CSR, band 2p+1)."""
    L, p, d = int(segments), check_degree(degree), int(deriv)
    # small ones cached: building the band matrix (scipy's diags) costs a millisecond, a copy some
    # microseconds, and hole fills ask for the same few sizes many times; large ones are built each time
    return _stiffness_small(L, p, d).copy() if L <= 4096 else _stiffness(L, p, d)


@lru_cache(maxsize=256)
def _stiffness_small(segments, degree, deriv):
    return _stiffness(segments, degree, deriv)


def _stiffness(segments, degree, deriv):
    import scipy.sparse as sp

    D = stiffness_bands(segments, degree, deriv)
    p, n = D.shape[0] - 1, D.shape[1]
    diags = [D[abs(k), : n - abs(k)] for k in range(-p, p + 1)]
    return sp.diags(diags, list(range(-p, p + 1)), shape=(n, n), format="csr")


# points per block of the evaluations: bounds their temporaries to some 10 MB
_CHUNK = 1 << 16


def _local(t, segments, degree, deriv):
    """Segment index and the (len(t), p+1) non-zero basis values at t."""
    t = np.asarray(t, dtype=float).ravel()
    seg = np.clip(np.floor(t), 0, segments - 1).astype(np.intp)
    x = t - seg
    M = basis_polynomials(degree, deriv)
    # Horner over the local polynomial, all p+1 basis functions at once
    vals = np.empty((t.size, degree + 1))
    vals[:] = M[:, degree]
    for d in range(degree - 1, -1, -1):
        vals *= x[:, None]
        vals += M[:, d]
    return seg, vals


def collocation(t, segments, degree=3, deriv=0):
    """Sparse (len(t), L+p) matrix of :math:`B_j^{(deriv)}(t_i)`; t outside [0, L] extrapolates."""
    import scipy.sparse as sp

    p = check_degree(degree)
    seg, vals = _local(t, segments, p, deriv)
    rows = np.repeat(np.arange(seg.size), p + 1)
    cols = (seg[:, None] + np.arange(p + 1)).ravel()
    return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(seg.size, segments + p))


def _knots(segments, degree):
    return np.arange(-degree, segments + degree + 1, dtype=float)


@dataclass(frozen=True, eq=False)
class UniformBSpline:
    r"""A curve :math:`w(t) = \sum_i V_i B_i(t)` on unit knots, :math:`t \in [0, L]`.

    ``coefficients`` is (L + degree, dim); a closed curve holds its L periodic control points wrapped.
    Call it with parameters to get (len(t), dim) points.
    """

    coefficients: np.ndarray
    degree: int = 3
    closed: bool = False  #: periodic: coefficients[L + j] == coefficients[j], and t is taken modulo L

    @property
    def segments(self):
        return self.coefficients.shape[0] - self.degree

    @property
    def domain(self):
        return (0.0, float(self.segments))

    @property
    def knots(self):
        return _knots(self.segments, self.degree)

    def __call__(self, t):
        return self.derivative(t, 0)

    def derivative(self, t, order=1):
        """The ``order``-th derivative with respect to t at ``t``, (len(t), dim)."""
        if self.closed:
            t = np.mod(np.asarray(t, dtype=float), self.segments)
        t = np.asarray(t, dtype=float).ravel()
        C = self.coefficients
        out = np.empty((t.size,) + C.shape[1:], np.result_type(C, float))
        for i in range(0, t.size, _CHUNK):  # blocks of points: the temporaries stay O(_CHUNK), not O(len(t))
            sl = slice(i, i + _CHUNK)
            seg, vals = _local(t[sl], self.segments, self.degree, order)
            o = out[sl]
            np.multiply(vals[:, :1], C[seg], out=o)
            for a in range(1, self.degree + 1):  # one block-sized temporary at a time
                o += vals[:, a : a + 1] * C[seg + a]
        return out

    def curvature(self, t):
        """Exact curvature (signed for planar curves) and torsion (space curves) at t."""
        from .curvature import curve_curvature

        d = [self.derivative(t, k) for k in (1, 2, 3)]
        return curve_curvature(*d)

    def to_scipy(self):
        """The same curve as a :class:`scipy.interpolate.BSpline`."""
        from scipy.interpolate import BSpline

        return BSpline(self.knots, self.coefficients, self.degree, extrapolate="periodic" if self.closed else True)


@dataclass(frozen=True, eq=False)
class UniformBSplineSurface:
    r"""A tensor-product surface :math:`w(u, v) = B_u^T V B_v` (paper eq. 17) on unit knots.

    ``coefficients`` is (Lu + pu, Lv + pv, dim); ``degree`` is (pu, pv).  ``surface(u, v)`` evaluates on
    the grid u x v; :meth:`ev` evaluates at scattered (u_i, v_i).
    """

    coefficients: np.ndarray
    degree: tuple = (3, 3)

    @property
    def segments(self):
        return (self.coefficients.shape[0] - self.degree[0], self.coefficients.shape[1] - self.degree[1])

    @property
    def domain(self):
        Lu, Lv = self.segments
        return ((0.0, float(Lu)), (0.0, float(Lv)))

    def __call__(self, u, v):
        return self.derivative(u, v, 0, 0)

    def derivative(self, u, v, du=0, dv=0):
        """Partial derivative d^(du+dv) w / du^du dv^dv on the grid u x v: (len(u), len(v), dim)."""
        (Lu, Lv), (pu, pv) = self.segments, self.degree
        Bu = collocation(u, Lu, pu, du)
        Bv = collocation(v, Lv, pv, dv)
        c = self.coefficients
        tmp = (Bu @ c.reshape(c.shape[0], -1)).reshape(Bu.shape[0], c.shape[1], c.shape[2])
        return np.stack([(Bv @ tmp[:, :, d].T).T for d in range(c.shape[2])], axis=-1)

    def ev(self, u, v, du=0, dv=0):
        """Derivative at scattered points (u_i, v_i): (len(u), dim)."""
        (Lu, Lv), (pu, pv) = self.segments, self.degree
        su, bu = _local(u, Lu, pu, du)
        sv, bv = _local(v, Lv, pv, dv)
        iu = su[:, None] + np.arange(pu + 1)
        iv = sv[:, None] + np.arange(pv + 1)
        c = self.coefficients[iu[:, :, None], iv[:, None, :]]  # (n, pu+1, pv+1, dim)
        return np.einsum("ia,ib,iabd->id", bu, bv, c)

    def normal(self, u, v):
        """Unit normal r_u x r_v / |r_u x r_v| on the grid."""
        n = np.cross(self.derivative(u, v, 1, 0), self.derivative(u, v, 0, 1))
        return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)

    def curvature(self, u, v):
        """Exact Gaussian, mean and principal curvatures (and directions) on the grid u x v."""
        from .curvature import surface_curvature

        d = {k: self.derivative(u, v, *k) for k in ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))}
        return surface_curvature(d[1, 0], d[0, 1], d[2, 0], d[1, 1], d[0, 2])

    def tessellate(self, samples=(50, 50)):
        """Vertices (nu*nv, 3) and triangles of the whole domain sampled on a ``samples`` lattice."""
        from .tessellate import grid_faces

        (u0, u1), (v0, v1) = self.domain
        P = self(np.linspace(u0, u1, samples[0]), np.linspace(v0, v1, samples[1]))
        return P.reshape(-1, P.shape[-1]), grid_faces(np.ones(P.shape[:2], bool), P)

    def to_trimesh(self, samples=(50, 50)):
        """The surface sampled on a lattice as a ``trimesh.Trimesh`` (needs trimesh)."""
        trimesh = require("trimesh", "trimesh", "to_trimesh()")
        v, f = self.tessellate(samples)
        return trimesh.Trimesh(v, f, process=False)

    def to_pyvista(self, samples=(50, 50)):
        """The surface sampled on a lattice as a ``pyvista.PolyData`` (needs pyvista)."""
        pyvista = require("pyvista", "render", "to_pyvista()")
        v, f = self.tessellate(samples)
        return pyvista.PolyData(v, np.c_[np.full(len(f), 3), f].ravel())

    def to_scipy(self):
        """The same surface as a :class:`scipy.interpolate.NdBSpline`."""
        from scipy.interpolate import NdBSpline

        (Lu, Lv), (pu, pv) = self.segments, self.degree
        return NdBSpline((_knots(Lu, pu), _knots(Lv, pv)), self.coefficients, (pu, pv), extrapolate=True)

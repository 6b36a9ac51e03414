r"""The fairness energies: eq. (1) for curves, and for surfaces the paper's product functional (16) and
the thin-plate (Celniker-Gossard) functional, as sums of Kronecker products of 1-D matrices.

A surface energy is a registry entry (:data:`ENERGIES`) that maps the 1-D matrices of each direction,
``S(axis, d)`` for the d-th derivative (d = 0, 1, 2), and the weights to a list of terms
:math:`(w, M_u, M_v)` with :math:`E(V) = \sum_d \mathrm{vec}(V_d)^T \sum w\, M_u \otimes M_v\, \mathrm{vec}(V_d)`.
For the spline, ``S`` gives the exact integrals :math:`K_d = \int B^{(d)} B^{(d)T}` (eq. 4-5); for the
cell lattice (fills and preconditioners) it gives :math:`D_d^T D_d` of finite differences, so the same
entry defines both.  To add an energy, add a function of ``(S, alpha, beta)`` to :data:`ENERGIES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bspline import stiffness
from .errors import FairsplineError

__all__ = [
    "ENERGIES",
    "CURVATURE_VARIATION",
    "Energy",
    "check_energy",
    "check_weights",
    "energy_matrix",
    "grid_energy_terms",
    "grid_energy",
    "lattice_difference",
]


def _paper(S, alpha, beta):
    """The product functional (16): :math:`(\\alpha_u K_{1u} + \\beta_u K_{2u}) \\otimes (\\alpha_v K_{1v} +
    \\beta_v K_{2v})`, i.e. c1..c4 of the Appendix; one term."""
    (au, av), (bu, bv) = alpha, beta
    return [(1.0, au * S(0, 1) + bu * S(0, 2), av * S(1, 1) + bv * S(1, 2))]


def _thin_plate(S, alpha, beta):
    r""":math:`\alpha_u |w_u|^2 + \alpha_v |w_v|^2 + \beta_u |w_{uu}|^2 + 2\sqrt{\beta_u\beta_v} |w_{uv}|^2
    + \beta_v |w_{vv}|^2`, with the Gram matrices (d = 0) for the integrals along the other direction."""
    (au, av), (bu, bv) = alpha, beta
    terms = [
        (au, S(0, 1), S(1, 0)),
        (av, S(0, 0), S(1, 1)),
        (bu, S(0, 2), S(1, 0)),
        (2.0 * np.sqrt(bu * bv), S(0, 1), S(1, 1)),
        (bv, S(0, 0), S(1, 2)),
    ]
    return [t for t in terms if t[0] != 0]


def _curvature_variation(S, alpha, beta):
    r"""Minimum variation of curvature: :math:`\alpha (|w_u|^2 + |w_v|^2) + \beta (|w_{uuu}|^2 +
    3 |w_{uuv}|^2 + 3 |w_{uvv}|^2 + |w_{vvv}|^2)` (the rotation-invariant third-order form)."""
    (au, av), (bu, bv) = alpha, beta
    b = np.sqrt(bu * bv)
    terms = [
        (au, S(0, 1), S(1, 0)),
        (av, S(0, 0), S(1, 1)),
        (bu, S(0, 3), S(1, 0)),
        (3.0 * b, S(0, 2), S(1, 1)),
        (3.0 * b, S(0, 1), S(1, 2)),
        (bv, S(0, 0), S(1, 3)),
    ]
    return [t for t in terms if t[0] != 0]


@dataclass(frozen=True)
class Energy:
    """A surface energy: its terms, and whether it leaves non-constant functions unpenalised on a complete
    grid (the product functional leaves every f(u) + g(v): with missing cells it needs a tie-breaker)."""

    name: str
    terms: object
    help: str
    unique_with_gaps: bool = True


ENERGIES = {
    "thin-plate": Energy(
        "thin-plate",
        _thin_plate,
        "Celniker-Gossard stretching and bending, alpha (|w_u|^2 + |w_v|^2) + beta (|w_uu|^2 + 2 |w_uv|^2 + |w_vv|^2)",
    ),
    "paper": Energy("paper", _paper, "the paper's product functional (16)", unique_with_gaps=False),
}

#: third order, for the hole patches over a disc domain (not a filter's choice: passed as this object)
CURVATURE_VARIATION = Energy(
    "curvature-variation",
    _curvature_variation,
    "minimum variation of curvature, alpha (|w_u|^2 + |w_v|^2) + beta (|w_uuu|^2 + 3 |w_uuv|^2 + "
    "3 |w_uvv|^2 + |w_vvv|^2)",
)


def check_energy(energy):
    if isinstance(energy, Energy):  # an energy outside the registry, given as itself
        return energy
    if energy not in ENERGIES:
        raise FairsplineError(f"energy is {energy!r}; choose one of {', '.join(ENERGIES)}")
    return ENERGIES[energy]


def check_weights(alpha, beta, where=""):
    try:
        a, b = float(alpha), float(beta)
    except (TypeError, ValueError):
        raise FairsplineError(
            f"{where}alpha={alpha!r}, beta={beta!r}: the energy weights must be numbers >= 0 "
            f"(the paper uses alpha = beta = 1)"
        ) from None
    if not (np.isfinite(a) and np.isfinite(b)) or a < 0 or b < 0:
        raise FairsplineError(
            f"{where}alpha={alpha!r}, beta={beta!r}: the energy weights must be finite and "
            f">= 0 (the paper uses alpha = beta = 1)"
        )
    if a == 0 and b == 0:
        raise FairsplineError(
            f"{where}alpha = beta = 0 leaves no energy to minimise; give alpha > 0 or "
            f"beta > 0 (the paper uses alpha = beta = 1)"
        )
    return a, b


def energy_matrix(segments, degree=3, alpha=1.0, beta=1.0):
    r"""K = alpha K_1 + beta K_2 of eq. (5), sparse (L+p, L+p)."""
    return (alpha * stiffness(segments, degree, 1) + beta * stiffness(segments, degree, 2)).tocsc()


def grid_energy_terms(energy, segments, degree, alpha, beta, tie_break=False):
    r"""The 2-D spline energy as a list of (weight, M_u, M_v) (see the module docstring).

    ``tie_break``: for an energy that leaves functions unpenalised (the product functional: every
    :math:`f(u) + g(v)`), add a thin-plate term 1e-6 below it, which selects the smoothest of the
    minimisers where missing cells leave them free.  "Below" by mean diagonal: (16) is quadratic in the
    weights and thin-plate linear, so a fixed factor would make the choice depend on the weights' scale.
    """
    (Lu, Lv), (pu, pv) = segments, degree
    cache = {}

    def S(axis, d):
        if (axis, d) not in cache:
            cache[axis, d] = stiffness(*((Lu, pu) if axis == 0 else (Lv, pv)), d)
        return cache[axis, d]

    return _terms(energy, S, alpha, beta, tie_break)


def _terms(energy, S, alpha, beta, tie_break):
    e = check_energy(energy)
    terms = e.terms(S, alpha, beta)
    if tie_break and not e.unique_with_gaps:
        tp = ENERGIES["thin-plate"].terms(S, alpha, beta)
        mean_diag = lambda ts: sum(w * Mu.diagonal().mean() * Mv.diagonal().mean() for w, Mu, Mv in ts)
        eps = 1e-6 * mean_diag(terms) / mean_diag(tp)
        terms = terms + [(eps * w, Mu, Mv) for w, Mu, Mv in tp]
    return terms


def lattice_difference(n, d):
    """:math:`D_d^T D_d` for the d-th forward differences of n unit-spaced samples (sparse n x n)."""
    import scipy.sparse as sp

    if d == 0:
        return sp.identity(n, format="csr")
    if n <= d:
        return sp.csr_matrix((n, n))
    D = sp.identity(n, format="csr")
    for _ in range(d):
        D = (D[1:] - D[:-1]).tocsr()
    return (D.T @ D).tocsr()


def lattice_terms(energy, shape, alpha, beta, tie_break=False):
    """The energy's terms on the cell lattice of a (nu, nv) grid: finite differences for the derivatives."""
    cache = {}

    def S(axis, d):
        if (axis, d) not in cache:
            cache[axis, d] = lattice_difference(shape[axis], d)
        return cache[axis, d]

    return _terms(energy, S, alpha, beta, tie_break)


def grid_energy(V, terms):
    """Sum over coordinates of vec(V)^T (sum w M_u ⊗ M_v) vec(V), without forming the Kronecker products."""
    total = 0.0
    for d in range(V.shape[2]):
        Vd = V[:, :, d]
        for w, Mu, Mv in terms:
            total += w * float(np.sum(Vd * (Mv @ (Mu @ Vd).T).T))  # trace(V^T M_u V M_v)
    return total


def _kron_energy(terms):
    import scipy.sparse as sp

    return sum(w * sp.kron(Mu, Mv, format="csr") for w, Mu, Mv in terms)


def _pair(x, name):
    """One number for both parameter directions, or a (u, v) pair: (float, float)."""
    try:
        if np.ndim(x) == 0:
            return (float(x), float(x))
        if len(x) != 2:
            raise FairsplineError(f"{name}={x!r}: give one number or a (u, v) pair")
        return (float(x[0]), float(x[1]))
    except (TypeError, ValueError) as e:
        if isinstance(e, FairsplineError):
            raise
        raise FairsplineError(f"{name}={x!r}: give one number or a (u, v) pair of numbers") from None

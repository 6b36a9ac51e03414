r"""The fairness energies: eq. (1) for curves, the paper's product functional (16) and the thin-plate
(Celniker-Gossard) functional for surfaces, as sums of Kronecker products of the exact 1-D matrices
:math:`K_d = \int B^{(d)} B^{(d)T}` (eq. 4-5).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .bspline import stiffness
from .errors import FairsplineError

__all__ = ["ENERGIES", "check_weights", "energy_matrix", "grid_energy_terms", "grid_energy"]

ENERGIES = ("paper", "thin-plate")


def check_weights(alpha, beta, where=""):
    try:
        a, b = float(alpha), float(beta)
    except (TypeError, ValueError):
        raise FairsplineError(f"{where}alpha={alpha!r}, beta={beta!r}: the energy weights must be numbers >= 0 "
                              f"(the paper uses alpha = beta = 1)") from None
    if not (np.isfinite(a) and np.isfinite(b)) or a < 0 or b < 0:
        raise FairsplineError(f"{where}alpha={alpha!r}, beta={beta!r}: the energy weights must be finite and "
                              f">= 0 (the paper uses alpha = beta = 1)")
    if a == 0 and b == 0:
        raise FairsplineError(f"{where}alpha = beta = 0 leaves no energy to minimise; give alpha > 0 or "
                              f"beta > 0 (the paper uses alpha = beta = 1)")
    return a, b


def energy_matrix(segments, degree=3, alpha=1.0, beta=1.0):
    r"""K = alpha K_1 + beta K_2 of eq. (5), sparse (L+p, L+p)."""
    return (alpha * stiffness(segments, degree, 1) + beta * stiffness(segments, degree, 2)).tocsc()


def grid_energy_terms(energy, segments, degree, alpha, beta):
    r"""The 2-D energy as a list of (weight, M_u, M_v): :math:`\mathrm{vec}(V)^T \sum w\, M_u \otimes M_v\, \mathrm{vec}(V)`.

    ``paper``: the product functional (16), :math:`(\alpha_u K_{1u} + \beta_u K_{2u}) \otimes
    (\alpha_v K_{1v} + \beta_v K_{2v})` (c1..c4 of the Appendix).  ``thin-plate``:
    :math:`\alpha_u |w_u|^2 + \alpha_v |w_v|^2 + \beta_u |w_{uu}|^2 + 2\sqrt{\beta_u\beta_v} |w_{uv}|^2
    + \beta_v |w_{vv}|^2`, with the Gram matrices G for the integrals along the other direction.
    """
    (Lu, Lv), (pu, pv) = segments, degree
    (au, av), (bu, bv) = alpha, beta
    S = {(d, ax): stiffness(L, p, d) for ax, (L, p) in enumerate(((Lu, pu), (Lv, pv))) for d in (0, 1, 2)}
    if energy == "paper":
        return [(1.0, au * S[1, 0] + bu * S[2, 0], av * S[1, 1] + bv * S[2, 1])]
    if energy == "thin-plate":
        terms = [(au, S[1, 0], S[0, 1]), (av, S[0, 0], S[1, 1]), (bu, S[2, 0], S[0, 1]),
                 (2.0 * np.sqrt(bu * bv), S[1, 0], S[1, 1]), (bv, S[0, 0], S[2, 1])]
        return [t for t in terms if t[0] != 0]
    raise FairsplineError(f"energy is {energy!r}; choose 'thin-plate' or 'paper'")


def grid_energy(V, terms):
    """Sum over coordinates of vec(V)^T (sum w M_u ⊗ M_v) vec(V), without forming the Kronecker products."""
    total = 0.0
    for d in range(V.shape[2]):
        Vd = V[:, :, d]
        for w, Mu, Mv in terms:
            total += w * float(np.sum(Vd * (Mv @ (Mu @ Vd).T).T))  # trace(V^T M_u V M_v)
    return total


def _masked_terms(energy, segments, degree, alpha, beta):
    """The energy of a masked-grid solve as (w, M_u, M_v) terms."""
    terms = grid_energy_terms(energy, segments, degree, alpha, beta)
    if energy == "paper":
        # the product functional leaves every f(u) + g(v) unpenalised (K_v 1 = 0), so with missing cells
        # its minimiser need not be unique; a thin-plate term 1e-6 below it selects the smoothest one.
        # "Below" by mean diagonal: (16) is quadratic in the weights and thin-plate linear, so a fixed
        # factor would make the choice depend on the weights' scale (alpha = beta = 1e10 or 1e-14)
        tp = grid_energy_terms("thin-plate", segments, degree, alpha, beta)
        mean_diag = lambda ts: sum(w * Mu.diagonal().mean() * Mv.diagonal().mean() for w, Mu, Mv in ts)
        eps = 1e-6 * mean_diag(terms) / mean_diag(tp)
        terms += [(eps * w, Mu, Mv) for w, Mu, Mv in tp]
    return terms


def _kron_energy(terms):
    return sum(w * sp.kron(Mu, Mv, format="csr") for w, Mu, Mv in terms)

"""The lambda search guided by the preconditioner's model (core/smoothing.py, ``model=``): the same acceptance as
the search without it, checked by dense linear algebra on the returned lambda, in fewer fits."""

import numpy as np
import pytest

from fairspline.core.bspline import collocation, stiffness
from fairspline.core.energies import grid_energy_terms
from fairspline.core.smoothing import PenalizedGrid, solve_for_tolerance


def _grid(seed, nu=44, nv=36, L=(14, 11)):
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij")
    z = 0.3 * np.sin(5 * u) * np.cos(4 * v) + 0.02 * rng.standard_normal(u.shape)
    Z = np.dstack([u, v, z])
    tu, tv = np.arange(nu) * L[0] / (nu - 1), np.arange(nv) * L[1] / (nv - 1)
    terms = grid_energy_terms("thin-plate", L, (3, 3), (0.01, 0.01), (1.0, 1.0))
    pg = PenalizedGrid(tu, tv, Z, L, (3, 3), terms, (stiffness(L[0], 3, 2), stiffness(L[1], 3, 2)))
    return pg, Z, tu, tv, L, terms


def _dense_rms(Z, tu, tv, L, terms, lam):
    """The RMS of the penalised fit at lam from the normal equations, densely (no CG, no model)."""
    B = np.kron(collocation(tu, L[0], 3).toarray(), collocation(tv, L[1], 3).toarray())
    K = sum(w * np.kron(Mu.toarray(), Mv.toarray()) for w, Mu, Mv in terms)
    P = Z.reshape(-1, 3)
    V = np.linalg.solve(B.T @ B + lam * K, B.T @ P)
    return float(np.sqrt(np.sum((P - B @ V) ** 2) / (P.shape[0] - 1)))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("share", [0.2, 0.5, 0.8])
def test_the_model_guided_search_meets_the_tolerance_in_fewer_fits(seed, share):
    pg, Z, tu, tv, L, terms = _grid(seed)
    count = Z.shape[0] * Z.shape[1]
    rms0 = _dense_rms(Z, tu, tv, L, terms, 0.0)
    rms_inf = _dense_rms(Z, tu, tv, L, terms, 1e6 * pg.scale)
    tol = rms0 + share * (rms_inf - rms0)
    fits = {"plain": 0, "model": 0}

    def counted(key):
        def fit(lam):
            fits[key] += 1
            pg.V = None  # every fit from scratch: the two searches see the same fits
            V, ss = pg.fit(lam)
            return V, ss

        return fit

    guess = pg.guess_lambda(tol * tol * (count - 1))
    lam_p, _, rms_p = solve_for_tolerance(counted("plain"), tol, pg.scale, count, guess=guess)
    model = pg.rms_model(tol * tol * (count - 1), count)
    lam_m, _, rms_m = solve_for_tolerance(counted("model"), tol, pg.scale, count, guess=guess, model=model)
    for lam, rms in ((lam_p, rms_p), (lam_m, rms_m)):
        dense = _dense_rms(Z, tu, tv, L, terms, lam)
        assert dense == pytest.approx(rms, rel=1e-6)
        assert 0.99 * tol <= dense <= tol * (1 + 1e-6)
    assert fits["model"] <= fits["plain"]


def test_a_median_measure_is_met_too():
    # the measure need not be the RMS the model predicts: the median distance, as tolerance="auto" uses
    pg, Z, tu, tv, L, terms = _grid(4)
    count = Z.shape[0] * Z.shape[1]
    known = np.ones(Z.shape[:2], bool)

    def fit(lam):
        V, _ = pg.fit(lam)
        med, r = pg.masked_median(V, known)
        return (V, r), med

    med0 = fit(0.0)[1]
    tol = 1.6 * med0
    guess = pg.guess_lambda((1.6 * np.sqrt(fit(0.0)[0][1] / (count - 1))) ** 2 * (count - 1))
    model = pg.rms_model(tol * tol * (count - 1), count)
    lam, (V, _), med = solve_for_tolerance(fit, tol, pg.scale, count, guess=guess, measure=lambda x: x, model=model)
    B = np.kron(collocation(tu, L[0], 3).toarray(), collocation(tv, L[1], 3).toarray())
    R = Z.reshape(-1, 3) - B @ V.reshape(-1, 3)
    dense = float(np.sqrt(np.median(np.sum(R * R, axis=1))))  # the median of squared distances, as masked_median
    assert dense == pytest.approx(med, rel=1e-9)
    assert 0.99 * tol <= dense <= tol

# SPDX-License-Identifier: GPL-3.0-or-later
"""Each side of an occlusion step fitted by its own data (core/step_fit.py): the functional against a dense
least-squares solve written from its definition, and a step edge of known position and depths recovered to
the noise level on both sides, where the spline alone ramps."""

import numpy as np
import pytest

from fairspline.app.pipeline import run_surface
from fairspline.core.step_fit import step_correction
from fairspline.scan import step_cuts, step_edges


def _dense_reference(P, S, w, bu, bv, band, domain, lam, h, alpha, beta):
    """The minimiser of sum w |P - Y|^2 + lam E_h(Y) over the band cells (Y = S elsewhere), as one dense
    least-squares problem: every term a row of the design matrix, written cell by cell from the definition."""
    nu, nv, dim = P.shape
    hu, hv = h
    free = [(i, j) for i in range(nu) for j in range(nv) if band[i, j] and domain[i, j]]
    col = {c: k for k, c in enumerate(free)}
    rows, rhs = [], []

    def add(weight, cells, coefs):
        if weight == 0 or not all(domain[c] for c in cells) or not any(c in col for c in cells):
            return
        r, b = np.zeros(len(free)), np.zeros(dim)
        for c, a in zip(cells, coefs):
            if c in col:
                r[col[c]] += a
            else:
                b -= a * S[c]
        rows.append(np.sqrt(weight) * r)
        rhs.append(np.sqrt(weight) * b)

    for c in free:
        if w[c] > 0:
            r = np.zeros(len(free))
            r[col[c]] = np.sqrt(w[c])
            rows.append(r)
            rhs.append(np.sqrt(w[c]) * P[c])
    (au, av), (bbu, bbv) = alpha, beta
    for i in range(nu):
        for j in range(nv):
            if i + 1 < nu and not bu[i, j]:
                add(lam * au * hv / hu, [(i, j), (i + 1, j)], [-1, 1])
            if j + 1 < nv and not bv[i, j]:
                add(lam * av * hu / hv, [(i, j), (i, j + 1)], [-1, 1])
            if 0 < i < nu - 1 and not bu[i - 1, j] and not bu[i, j]:
                add(lam * bbu * hv / hu**3, [(i - 1, j), (i, j), (i + 1, j)], [1, -2, 1])
            if 0 < j < nv - 1 and not bv[i, j - 1] and not bv[i, j]:
                add(lam * bbv * hu / hv**3, [(i, j - 1), (i, j), (i, j + 1)], [1, -2, 1])
            if i + 1 < nu and j + 1 < nv and not (bu[i, j] or bu[i, j + 1] or bv[i, j] or bv[i + 1, j]):
                add(
                    lam * 2 * np.sqrt(bbu * bbv) / (hu * hv),
                    [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)],
                    [1, -1, -1, 1],
                )
    Y = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    out = np.zeros(P.shape)
    for c, k in col.items():
        out[c] = Y[k] - S[c]
    return out


def test_the_functional_is_the_dense_least_squares_one():
    rng = np.random.default_rng(4)
    nu, nv = 9, 8
    P = rng.normal(size=(nu, nv, 3))
    S = rng.normal(size=(nu, nv, 3))
    w = (rng.random((nu, nv)) > 0.2).astype(float)
    bu = rng.random((nu - 1, nv)) > 0.8
    bv = rng.random((nu, nv - 1)) > 0.8
    band = rng.random((nu, nv)) > 0.3
    domain = rng.random((nu, nv)) > 0.1
    args = (w, bu, bv, band, domain, 0.7, (0.6, 0.45), (0.01, 0.02), (1.0, 2.0))
    C = step_correction(P, S, *args)
    ref = _dense_reference(P, S, *args)
    assert np.abs(C - ref).max() < 1e-8 * max(1.0, np.abs(ref).max())
    assert not C[~(band & domain)].any()  # nothing moves outside the band


NU, NV, STEP = 40, 30, 20


def planes(depth=20.0, noise=0.05, seed=0):
    """Two tilted planes (rows < STEP at depth 0, the others at -depth), unit spacing, noise along z."""
    i, j = np.meshgrid(np.arange(NU, dtype=float), np.arange(NV, dtype=float), indexing="ij")
    truth = np.stack([i, j, 0.05 * i + 0.03 * j - depth * (i >= STEP)], -1)
    g = truth.copy()
    g[..., 2] += np.random.default_rng(seed).normal(0, noise, (NU, NV))
    return g, truth


def test_step_edges_are_the_edges_of_the_cut():
    g, _ = planes()
    m = np.ones((NU, NV), bool)
    on_u, on_v = step_edges(g, m)
    cut = step_cuts(g, m)[0]
    assert np.flatnonzero(on_u.any(axis=1)).tolist() == [STEP - 1] and on_u[STEP - 1].all()
    assert not on_v.any()
    assert (cut == (on_u[:, :-1] | on_u[:, 1:])).all()


@pytest.mark.parametrize("seed", [0, 1])
def test_a_step_edge_is_recovered_on_both_sides_without_a_ramp(seed):
    noise = 0.05
    g, truth = planes(noise=noise, seed=seed)
    scan = {"vertices": g.reshape(-1, 3), "faces": None}
    r = run_surface(scan, grid="order", width=NV, min_island=0, curvature="none", robust=False)
    assert r["measures"]["step_band_cells"] > 0
    v = r["layers"][0]["vertices"]
    assert v.shape[0] == NU * NV  # every cell an output vertex, in grid order
    err = np.abs(v.reshape(NU, NV, 3)[..., 2] - truth[..., 2])
    spline = r["fit"].surface(*r["fit"].parameters)[..., 2]
    ramp = np.abs(spline - truth[..., 2])
    rims = [STEP - 1, STEP]  # the last row of each side
    # the spline alone ramps across the step (it is C2): far off on both rims; the output is not
    assert ramp[STEP - 1].max() > 20 * noise and ramp[STEP].max() > 20 * noise
    assert err[rims].max() < 4 * noise
    # both sides to the noise level everywhere, and no better than the fit elsewhere is
    assert np.sqrt(np.mean(err[STEP - 4 : STEP + 4] ** 2)) < 1.5 * noise
    assert np.sqrt(np.mean(err**2)) < noise
    # the normals there are the corrected mesh's: the planes' own normal, not the ramp's
    n = r["layers"][0]["normals"].reshape(NU, NV, 3)[rims, 1:-1]
    truth_n = np.array([-0.05, -0.03, 1.0]) / np.linalg.norm([-0.05, -0.03, 1.0])
    assert np.degrees(np.arccos(np.clip(np.abs(n @ truth_n), -1, 1))).max() < 2.0


def test_bridge_and_interpolation_move_nothing():
    g, _ = planes()
    scan = {"vertices": g.reshape(-1, 3), "faces": None}
    for kw in ({"steps": "bridge"}, {"mode": "interpolate"}):
        r = run_surface(scan, grid="order", width=NV, min_island=0, curvature="none", **kw)
        assert r["measures"]["step_band_cells"] == 0
        v = r["layers"][0]["vertices"]
        fit = r["fit"]
        assert np.allclose(v.reshape(NU, NV, 3), fit.surface(*fit.parameters), atol=1e-9)


def test_bad_shapes_are_refused():
    from fairspline.core.errors import FairsplineError

    z = np.zeros((4, 5, 3))
    with pytest.raises(FairsplineError, match="one value per cell"):
        step_correction(
            z,
            z[:3],
            np.ones((4, 5)),
            np.zeros((3, 5), bool),
            np.zeros((4, 4), bool),
            np.ones((4, 5), bool),
            np.ones((4, 5), bool),
            1.0,
            (1, 1),
        )
    with pytest.raises(FairsplineError, match="blocked edges"):
        step_correction(
            z,
            z,
            np.ones((4, 5)),
            np.zeros((4, 5), bool),
            np.zeros((4, 4), bool),
            np.ones((4, 5), bool),
            np.ones((4, 5), bool),
            1.0,
            (1, 1),
        )


def test_a_rejected_spike_is_no_step():
    """A spike (one cell 10 mm off both neighbours) is an outlier the robust fit rejects, not an occlusion step:
    the steps are found without it, so no hole opens around it and it is filled by the energy."""
    g, truth = planes()
    g[8, 15, 2] += 10.0
    scan = {"vertices": g.reshape(-1, 3), "faces": None}
    r = run_surface(scan, grid="order", width=NV, min_island=0, curvature="none")
    assert r["measures"]["rejected_samples"] >= 1
    assert r["measures"]["steps"] == NV  # the real step's pairs only
    lay = r["layers"][0]
    v, f = lay["vertices"], lay["faces"]
    assert len(f) == 2 * (NV - 1) * (NU - 2)  # every quad but the row across the step
    assert abs(v.reshape(NU, NV, 3)[8, 15, 2] - truth[8, 15, 2]) < 0.1

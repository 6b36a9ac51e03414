"""Surfaces (paper section 3) against dense references written from eq. (18)-(24).

Full grids: the ADP counts along u are the max over the columns (isoparametric curves), along v
the max over the rows; pass 1 solves every column along u with the shared u-system (eq. 24),
pass 2 every row along v (including the rows filled in pass 1), then the tensor interpolation
V = A_u^-1 D A_v^-1 (eq. 18) or the tensor least squares.  Masked grids: a dense KKT solve of
min vec(V)^T K vec(V) subject to interpolation of the measured cells, K the thin-plate functional
built from exact Gram and stiffness matrices (Kronecker products).
"""

import numpy as np
import pytest
import reference_dense as R

import fairspline as fs


def gapped_grid():
    """7 x 6 grid, a wide gap between rows 3 and 4 and between columns 2 and 3."""
    x = np.array([0.0, 1.0, 2.0, 3.0, 7.0, 8.0, 9.0])
    y = np.array([0.0, 1.0, 2.0, 5.0, 6.0, 7.0])
    X, Y = np.meshgrid(x, y, indexing="ij")
    Z = 0.4 * np.sin(0.7 * X) * np.cos(0.5 * Y) + 0.05 * X * Y
    return np.dstack([X, Y, Z])


def test_reference_counts_for_gapped_grid():
    nsu, nsv = R.grid_adp_counts(gapped_grid())
    # gap of 4 in x against a mean chord of ~1.5 -> 3 sub-intervals; gap of 3 in y vs ~1.4 -> 2
    assert list(nsu) == [1, 1, 1, 3, 1, 1]
    assert list(nsv) == [1, 1, 2, 1, 1]


def test_grid_counts_are_max_over_isoparametric_curves():
    # one column alone has a gap: its count must be applied to the whole u direction
    g = gapped_grid()[:, :, :].copy()
    g[:, :, 0] = np.arange(7.0)[:, None]  # remove the x gap ...
    g[4:, 2, 2] += 6.0  # ... but column 2 jumps in z between rows 3, 4
    nsu, _ = R.grid_adp_counts(g)
    per_column = np.array([R.adp_counts(g[:, j]) for j in range(g.shape[1])])
    assert per_column[:, 3].max() > 1 and per_column[:, 3].min() == 1
    sfit = fs.interpolate_surface(g, adp="paper")  # the reference's rule
    assert len(sfit.inserted[0]) == int(np.sum(nsu - 1))


@pytest.mark.parametrize("energy", ["thin-plate", "paper"])
@pytest.mark.parametrize("alpha,beta", [((1.0, 1.0), (1.0, 1.0)), ((1.0, 0.3), (0.5, 1.0))])
def test_interpolate_surface_equals_two_pass_dense(energy, alpha, beta):
    g = gapped_grid()
    ref = R.fair_interpolate_surface(g, alpha=alpha, beta=beta)
    sfit = fs.interpolate_surface(g, alpha=alpha, beta=beta, energy=energy, adp="paper")
    assert tuple(sfit.segments) == ref["L"] == (8, 6)
    np.testing.assert_array_equal(sfit.parameters[0], ref["params"][0])
    np.testing.assert_array_equal(sfit.parameters[1], ref["params"][1])
    np.testing.assert_array_equal(sfit.inserted[0], [4, 5])
    np.testing.assert_array_equal(sfit.inserted[1], [3])
    S = sfit.surface
    assert tuple(map(tuple, S.domain)) == ((0, 8), (0, 6))
    np.testing.assert_allclose(S.coefficients, ref["V"], rtol=0, atol=1e-9)
    u = np.linspace(0, 8, 33)
    v = np.linspace(0, 6, 25)
    np.testing.assert_allclose(S(u, v), R.surface_eval(ref["V"], u, v), rtol=0, atol=1e-9)
    # interpolation: through every measured grid point
    np.testing.assert_allclose(S(*sfit.parameters), g, atol=1e-9)


def test_two_pass_reference_is_order_independent_and_separable():
    # sanity of the reference: u-then-v equals v-then-u (transpose the grid)
    g = gapped_grid()
    a = R.fair_interpolate_surface(g, alpha=(1.0, 0.3), beta=(0.5, 1.0))["V"]
    b = R.fair_interpolate_surface(g.transpose(1, 0, 2), alpha=(0.3, 1.0), beta=(1.0, 0.5))["V"]
    np.testing.assert_allclose(a, b.transpose(1, 0, 2), atol=1e-9)


@pytest.mark.parametrize("Lu,Lv", [(4, 3), (6, 4)])
def test_approximate_surface_equals_two_pass_dense(Lu, Lv):
    g = gapped_grid()
    ref = R.fair_approximate_surface(g, Lu, Lv)
    sfit = fs.approximate_surface(g, segments=(Lu, Lv), adp="paper", alpha=1.0, energy="paper")  # the paper's
    assert tuple(sfit.segments) == (Lu, Lv)
    np.testing.assert_allclose(sfit.parameters[0], ref["params"][0], atol=1e-12)
    np.testing.assert_allclose(sfit.parameters[1], ref["params"][1], atol=1e-12)
    np.testing.assert_allclose(sfit.inserted[0], ref["inserted"][0], atol=1e-12)
    np.testing.assert_allclose(sfit.inserted[1], ref["inserted"][1], atol=1e-12)
    np.testing.assert_allclose(sfit.surface.coefficients, ref["V"], rtol=0, atol=1e-9)
    # surface analogue of eq. (15): sum of squared distances over the m measured points / (m - 1)
    m = g.shape[0] * g.shape[1]
    rms = np.sqrt(np.sum(ref["rms_grid"] ** 2) / (m - 1))
    assert sfit.rms_error == pytest.approx(rms, rel=1e-9)


# --------------------------------------------------------------------------------------------
# Masked cells: the missing cells minimise the 2-D energy of the separable interpolation
# --------------------------------------------------------------------------------------------
def small_masked():
    nu, nv = 6, 5
    X, Y = np.meshgrid(np.arange(nu, dtype=float), np.arange(nv, dtype=float), indexing="ij")
    Z = 0.3 * np.sin(X) + 0.2 * np.cos(1.3 * Y) + 0.05 * X * Y
    g = np.dstack([X, Y, Z])
    mask = np.ones((nu, nv), bool)
    mask[2, 2] = mask[3, 2] = mask[3, 1] = False  # an interior hole
    mask[0, 4] = False  # a missing corner
    return g, mask


@pytest.mark.parametrize("energy", ["thin-plate", "paper"])
def test_masked_interpolation_equals_dense_minimiser(energy):
    g, mask = small_masked()
    nu, nv = mask.shape
    g_in = g.copy()
    g_in[~mask] = 1e3  # must not be read
    sfit = fs.interpolate_surface(g_in, mask=mask, adp=False, energy=energy, alpha=1.0, beta=1.0)
    u, v = (np.asarray(a, float) for a in sfit.parameters)
    np.testing.assert_array_equal(u, np.arange(nu))
    np.testing.assert_array_equal(v, np.arange(nv))
    Lu, Lv = nu - 1, nv - 1
    assert tuple(sfit.segments) == (Lu, Lv)
    K = R.thin_plate_matrix(Lu, Lv) if energy == "thin-plate" else R.paper_energy_matrix(Lu, Lv)
    if energy == "paper":  # the engine's tie-breaker: thin plate 1e-6 below (16) by mean diagonal
        tp = R.thin_plate_matrix(Lu, Lv)
        K = K + 1e-6 * K.diagonal().mean() / tp.diagonal().mean() * tp
    V, Tm = R.masked_interpolation_free_ends(g, mask, K)
    np.testing.assert_allclose(sfit.surface.coefficients, V, rtol=0, atol=1e-9)
    W = sfit.surface(u, v)
    np.testing.assert_allclose(W[mask], g[mask], atol=1e-9)
    # and it is a minimum: any other choice of the missing cells gives more energy
    rng = np.random.default_rng(0)
    vec = V.reshape(-1, 3)
    e0 = np.einsum("id,ij,jd->", vec, K, vec)
    for _ in range(5):
        other = vec + Tm @ rng.normal(size=(Tm.shape[1], 3)) * 0.1
        assert np.einsum("id,ij,jd->", other, K, other) > e0


def test_masked_interpolation_with_all_cells_measured_thin_plate_kkt_vs_two_pass():
    # Not a contract test, an observation: with no missing cell the separable two-pass result
    # (eq. 24) and the joint thin-plate minimiser differ in general; report which one we get.
    g, _ = small_masked()
    mask = np.ones(g.shape[:2], bool)
    sfit = fs.interpolate_surface(g, mask=mask, adp=False, alpha=1.0)
    two_pass = R.fair_interpolate_surface(g, adp=False)["V"]
    np.testing.assert_allclose(sfit.surface.coefficients, two_pass, atol=1e-9)

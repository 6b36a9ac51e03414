# SPDX-License-Identifier: GPL-3.0-or-later
"""The noise estimate behind tolerance="auto" (issue 11 item 4): known shapes with Gaussian noise of known
sigma added (isotropic, or only along the normal), outliers, holes, degenerate input, and the two real
scans (face000, matplotlib's Jacksboro DEM) measured and reported.

The bound asserted is 15% of the true sigma, for curves of 4000 points and grids of 120 x 120: the
estimate is a median over ~4000 (curves) or ~27000 (grids) projected differences, whose sampling SD is
~3% and ~1.3% (measured over 300 and 100 seeds), and its bias on these shapes is below 7% from
sigma = 0.001 to 1 spacing (the worst, 5-7% low, is noise only along the normal at sigma = spacing,
where the estimated normal tilts by the noise), so 15% is about 3 sampling SDs beyond the bias.
"""

import os

import numpy as np
import pytest

from fairspline.core import noise as N
from fairspline.core.errors import FairsplineError

RATIOS = [0.001, 0.01, 0.1, 0.5, 1.0]  # sigma / spacing
TOL = 0.15


# --------------------------------------------------------------------------------------------
# Known shapes
# --------------------------------------------------------------------------------------------
def circle(n):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[10 * np.cos(t), 10 * np.sin(t)]


def sine(n):
    x = np.linspace(0, 4 * np.pi, n)
    return np.c_[x, np.sin(x)]


def spiral(n):  # spacing grows along the curve (t^1.5), curvature falls
    t = np.linspace(0, 1, n) ** 1.5 * 6 * np.pi
    return np.c_[(1 + t / 3) * np.cos(t), (1 + t / 3) * np.sin(t)]


def helix(n):
    t = np.linspace(0, 4 * np.pi, n)
    return np.c_[np.cos(t), np.sin(t), 0.3 * t]


CURVES = {"circle": circle, "sine": sine, "spiral": spiral, "helix": helix}


def curve_normals(P):
    T = np.gradient(P, axis=0)
    T /= np.linalg.norm(T, axis=1)[:, None]
    return np.c_[-T[:, 1], T[:, 0]]


def plane(n=120):
    x = np.linspace(0, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    return np.dstack([X, Y, 0.3 * X - 0.2 * Y])


def sphere(n=120):  # latitude-longitude patch of the unit sphere
    T, F = np.meshgrid(np.linspace(0.3, 2.8, n), np.linspace(0, 2.5, n), indexing="ij")
    return np.dstack([np.sin(T) * np.cos(F), np.sin(T) * np.sin(F), np.cos(T)])


def camera_sphere(n=120):  # rays of a pinhole camera 3 radii away hitting the unit sphere
    a = np.linspace(-0.2, 0.2, n)
    A, B = np.meshgrid(a, a, indexing="ij")
    d = np.dstack([A, B, np.ones_like(A)])
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    o = np.array([0.0, 0.0, -3.0])
    b = d @ -o
    t = b - np.sqrt(b * b - (o @ o - 1))
    return o + t[..., None] * d


def cylinder(n=120):
    T, Z = np.meshgrid(np.linspace(0, 3, n), np.linspace(0, 2, n), indexing="ij")
    return np.dstack([np.cos(T), np.sin(T), Z])


def wavy(n=120):  # a height field with curvature changing everywhere
    x = np.linspace(0, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    return np.dstack([X, Y, 0.2 * np.sin(6 * X) * np.cos(5 * Y)])


SURFACES = {"plane": plane, "sphere": sphere, "camera sphere": camera_sphere, "cylinder": cylinder, "wavy": wavy}


def spacing(G):
    return float(np.median(np.linalg.norm(np.diff(G, axis=0), axis=2)))


def surface_normals(G):
    n = np.cross(np.gradient(G, axis=0), np.gradient(G, axis=1))
    return n / np.linalg.norm(n, axis=2, keepdims=True)


def noisy(shape, normals, sigma, kind, seed):
    """shape plus Gaussian noise of SD sigma: in every coordinate, or only along the normals."""
    rng = np.random.default_rng(seed)
    if kind == "isotropic":
        return shape + rng.normal(scale=sigma, size=shape.shape)
    return shape + rng.normal(scale=sigma, size=shape.shape[:-1])[..., None] * normals


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize(
    "name,kind", [(c, "isotropic") for c in CURVES] + [(c, "normal") for c in ("circle", "sine", "spiral")]
)
def test_curve_noise(name, kind, ratio):
    P = CURVES[name](4000)
    sigma = ratio * float(np.median(np.linalg.norm(np.diff(P, axis=0), axis=1)))
    normals = curve_normals(P) if kind == "normal" else None
    assert N.estimate_noise_curve(noisy(P, normals, sigma, kind, 1)) == pytest.approx(sigma, rel=TOL)


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("kind", ["isotropic", "normal"])
@pytest.mark.parametrize("name", SURFACES)
def test_grid_noise(name, kind, ratio):
    G = SURFACES[name]()
    sigma = ratio * spacing(G)
    normals = surface_normals(G) if kind == "normal" else None
    assert N.estimate_noise_grid(noisy(G, normals, sigma, kind, 3)) == pytest.approx(sigma, rel=TOL)


def test_second_differences_carry_the_curvature_third_do_not():
    """Why order 3: at low noise the second difference's curvature term h^2 kappa (along the normal)
    dominates, on a curve and on a sphere; the projected third difference has none there."""
    P = circle(2000)
    G = sphere()
    for shape, estimate, h in (
        (P, N.estimate_noise_curve, float(np.linalg.norm(P[1] - P[0]))),
        (G, N.estimate_noise_grid, spacing(G)),
    ):
        sigma = 0.001 * h
        Q = shape + np.random.default_rng(5).normal(scale=sigma, size=shape.shape)
        assert estimate(Q, order=2) > 1.5 * sigma
        assert estimate(Q, order=3) == pytest.approx(sigma, rel=TOL)


def test_non_gaussian_noise():
    """Uniform noise (e.g. rounding): the median of the projected differences is turned into an SD
    assuming they are normal; the third difference of uniform noise is lighter-tailed, so the estimate
    is high by the factor median|D3 e| / (0.6745 sqrt(20) SD(e)), computed here by simulation (~1.055)."""
    rng = np.random.default_rng(12)
    e = rng.uniform(-0.5, 0.5, size=2_000_000)
    d3 = e[3:] - 3 * e[2:-1] + 3 * e[1:-2] - e[:-3]
    factor = np.median(np.abs(d3)) / (0.6744897501960817 * np.sqrt(20) / np.sqrt(12))
    G = wavy()
    a = 0.1 * spacing(G) * np.sqrt(3)  # uniform on (-a, a): SD 0.1 spacing
    Q = G + rng.uniform(-a, a, size=G.shape)
    assert N.estimate_noise_grid(Q) == pytest.approx(factor * a / np.sqrt(3), rel=0.05)
    assert factor == pytest.approx(1.055, abs=0.01)


# --------------------------------------------------------------------------------------------
# Robustness: outliers, steps, holes
# --------------------------------------------------------------------------------------------
def test_a_few_outliers_move_the_estimate_little():
    rng = np.random.default_rng(6)
    G = wavy()
    sigma = 0.1 * spacing(G)
    Q = G + rng.normal(scale=sigma, size=G.shape)
    i, j = rng.integers(0, 120, 60), rng.integers(0, 120, 60)  # 0.4% of the cells
    Q[i, j] += rng.normal(scale=50 * sigma, size=(60, 3))
    assert N.estimate_noise_grid(Q) == pytest.approx(sigma, rel=TOL)
    P = sine(4000)
    h = float(np.median(np.linalg.norm(np.diff(P, axis=0), axis=1)))
    Qc = P + rng.normal(scale=0.1 * h, size=P.shape)
    Qc[rng.integers(0, 4000, 16)] += 5 * h  # 0.4% of the points
    assert N.estimate_noise_curve(Qc) == pytest.approx(0.1 * h, rel=TOL)


def test_depth_steps_move_the_estimate_little():
    G = plane()
    sigma = 0.1 * spacing(G)
    Q = G + np.random.default_rng(7).normal(scale=sigma, size=G.shape)
    Q[60:, :, 2] += 0.3  # a cliff across the grid
    Q[:, 80:, 2] -= 0.2
    assert N.estimate_noise_grid(Q) == pytest.approx(sigma, rel=TOL)


def test_masked_cells_are_never_read():
    rng = np.random.default_rng(8)
    G = wavy()
    sigma = 0.1 * spacing(G)
    Q = G + rng.normal(scale=sigma, size=G.shape)
    I, J = np.meshgrid(np.arange(120), np.arange(120), indexing="ij")
    mask = ((I - 40) ** 2 + (J - 70) ** 2 > 15**2) & ((I - 90) ** 2 + (J - 25) ** 2 > 8**2)
    mask &= rng.random(mask.shape) > 0.03  # and scattered dropouts
    complete = N.estimate_noise_grid(Q)
    Q[~mask] = np.nan
    holed = N.estimate_noise_grid(Q, mask)
    assert holed == pytest.approx(sigma, rel=TOL)
    assert holed == pytest.approx(complete, rel=0.05)
    Q[~mask] = 1e300  # garbage, not NaN: same
    assert N.estimate_noise_grid(Q, mask) == holed
    assert N.estimate_noise_grid(Q, np.ones_like(mask)) != holed  # (the garbage is read if unmasked)


def test_units_scale_and_rigid_motions_do_not_matter():
    rng = np.random.default_rng(9)
    G = sphere() + rng.normal(scale=0.003, size=(120, 120, 3))
    P = helix(3000) + rng.normal(scale=0.002, size=(3000, 3))
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    for estimate, X in ((N.estimate_noise_grid, G), (N.estimate_noise_curve, P)):
        s = estimate(X)
        assert estimate(1e3 * X) == pytest.approx(1e3 * s, rel=1e-12)
        assert estimate(X @ R.T + [5.0, -2.0, 1.0]) == pytest.approx(s, rel=1e-9)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------
def test_degenerate_input_raises_fairspline_error():
    few = N.REACH * 2 + 3 + N.MIN_SAMPLES - 1  # one stencil short of enough
    with pytest.raises(FairsplineError, match="needs at least"):
        N.estimate_noise_curve(sine(few))
    noisy = sine(few + 1) + np.random.default_rng(0).normal(scale=1e-3, size=(few + 1, 2))
    assert N.estimate_noise_curve(noisy) > 0  # one more point is enough
    with pytest.raises(FairsplineError, match="too few"):
        N.estimate_noise_grid(plane(6))
    with pytest.raises(FairsplineError, match="too few"):
        m = np.zeros((120, 120), bool)
        m[10:20, 10:13] = True  # measured, but no stencil with neighbours
        N.estimate_noise_grid(plane(), m)
    with pytest.raises(FairsplineError, match="finite"):
        N.estimate_noise_curve(np.r_[sine(50), [[np.nan, 0.0]]])
    G = plane()
    G[3, 4] = np.inf
    with pytest.raises(FairsplineError, match=r"cell \(3, 4\)"):
        N.estimate_noise_grid(G)
    with pytest.raises(FairsplineError, match="shape"):
        N.estimate_noise_grid(plane()[..., :2])
    with pytest.raises(FairsplineError, match="mask has shape"):
        N.estimate_noise_grid(plane(), np.ones((3, 3), bool))
    with pytest.raises(FairsplineError, match="order"):
        N.estimate_noise_curve(sine(100), order=0)
    assert issubclass(FairsplineError, ValueError)


# --------------------------------------------------------------------------------------------
# Real scans: measured and reported
# --------------------------------------------------------------------------------------------
def test_face000_noise(face000_path, capsys):
    from fairspline.io import read_scan
    from fairspline.scan import grid_from_scan

    sg = grid_from_scan(read_scan(face000_path))
    g, m = sg.grid, sg.mask
    h = float(np.median(np.linalg.norm(g[1:, :] - g[:-1, :], axis=2)[m[1:] & m[:-1]]))
    s = {k: N.estimate_noise_grid(g, m, order=k) for k in (2, 3, 5)}
    # a range scanner's noise sits well below its sampling; the estimate must not mistake the lattice
    # spacing or the face's curvature (order 2 keeps some) for noise
    assert 0 < s[3] < 0.2 * h
    assert s[2] > s[3]
    with capsys.disabled():
        print(
            f"\n  face000 noise (normal SD): order 3 {s[3]:.4g} (order 2 {s[2]:.4g}, order 5 {s[5]:.4g}); "
            f"row spacing {h:.4g}; ratio {s[3] / h:.3f}"
        )


def test_jacksboro_dem_noise(capsys):
    matplotlib = pytest.importorskip("matplotlib")
    path = os.path.join(os.path.dirname(matplotlib.__file__), "mpl-data", "sample_data", "jacksboro_fault_dem.npz")
    if not os.path.exists(path):
        pytest.skip("matplotlib does not ship jacksboro_fault_dem.npz")
    out = {}
    for step in (1, 2):  # full grid, and test_holes' [::2, ::2]
        Z = np.load(path)["elevation"].astype(float)[::step, ::step].T
        I, J = np.meshgrid(np.arange(Z.shape[0]), np.arange(Z.shape[1]), indexing="ij")
        out[step] = {k: N.estimate_noise_grid(np.dstack([I * 1.0, J * 1.0, Z]), order=k) for k in (2, 3, 5)}
        assert 0 < out[step][3] < 0.01 * (Z.max() - Z.min())
    with capsys.disabled():
        for step, s in out.items():
            print(
                f"\n  Jacksboro DEM [::{step}] noise (normal SD, elevation units): order 3 {s[3]:.4g} "
                f"(order 2 {s[2]:.4g}, order 5 {s[5]:.4g})",
                end="",
            )
        print()


def test_the_stored_chi2_medians_are_scipys():
    from scipy.special import gammaincinv

    from fairspline.core import noise as N

    for dof, value in N._CHI2_MEDIANS.items():
        assert value == float(2 * gammaincinv(dof / 2, 0.5))
    assert N._chi2_median(3) == float(2 * gammaincinv(1.5, 0.5))

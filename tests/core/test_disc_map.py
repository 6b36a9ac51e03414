# SPDX-License-Identifier: GPL-3.0-or-later
"""The mean-value map of a hole's rings onto a disc: a bijection on random discs (no triangle flipped,
the images tiling the circle's polygon exactly), linear precision of the weights, and refusal where
the rings are no annulus."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from fairspline.core.disc_map import NoDiscMap, disc_map, mean_value_weights
from fairspline.core.meshtopo import boundary_loops


def _signed_areas(P, F):
    a, b, c = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _random_annulus(seed, lift):
    """Random points in the unit disc, Delaunay-triangulated, lifted by ``lift``; the faces within 0.3
    of a random centre cut out (the hole).  Returns V, faces, rim loop."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 2 * np.pi, 400)
    r = np.sqrt(rng.uniform(0, 1, 400))
    xy = np.r_[
        np.c_[r * np.cos(t), r * np.sin(t)],
        np.c_[
            np.cos(np.linspace(0, 2 * np.pi, 60, endpoint=False)), np.sin(np.linspace(0, 2 * np.pi, 60, endpoint=False))
        ],
    ]
    F = Delaunay(xy).simplices
    F[_signed_areas(xy, F) < 0] = F[_signed_areas(xy, F) < 0][:, ::-1]  # counter-clockwise seen from +z
    V = np.c_[xy, lift(xy)]
    c = rng.uniform(-0.2, 0.2, 2)
    F = F[np.linalg.norm(xy[F].mean(1) - c, axis=1) > 0.3]
    (rim,) = [lp for lp in boundary_loops(F, len(V)) if np.linalg.norm(xy[lp] - c, axis=1).max() < 0.8]
    return V, F, rim


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(
    "lift",
    [
        lambda xy: np.zeros(len(xy)),
        lambda xy: 0.8 * np.sin(4 * xy[:, 0]) * np.cos(3 * xy[:, 1]),  # folds steeper than any height field allows
        lambda xy: np.random.default_rng(7).normal(0, 0.3, len(xy)),  # rough: spikes of a third of the disc
    ],
    ids=["flat", "wavy", "rough"],
)
def test_the_disc_map_is_a_bijection_on_random_discs(seed, lift):
    """Every image triangle (ring faces and the stand-in over the hole) is positively oriented, the
    outer boundary lies on the circle, and the images' areas add up to the boundary polygon's area: a
    positively oriented cover of a polygon whose areas sum to its area covers it once (a bijection)."""
    V, F, rim = _random_annulus(seed, lift)
    dm = disc_map(V, rim, F)
    lut = {int(g): i for i, g in enumerate(dm.vertices)}
    local = np.vectorize(lut.__getitem__)(F)
    a = _signed_areas(dm.uv, local)
    assert (a > 0).all()
    assert np.allclose(np.linalg.norm(dm.uv[dm.outer], axis=1), dm.radius, rtol=1e-12)
    # the hole's image: the rim polygon; ring faces plus hole = the circle's inscribed polygon
    outer = dm.uv[dm.outer]
    poly = 0.5 * np.sum(outer[:, 0] * np.roll(outer[:, 1], -1) - np.roll(outer[:, 0], -1) * outer[:, 1])
    rim_area = -0.5 * np.sum(
        dm.rim_uv[:, 0] * np.roll(dm.rim_uv[:, 1], -1) - np.roll(dm.rim_uv[:, 0], -1) * dm.rim_uv[:, 1]
    )
    assert rim_area > 0  # the rim runs clockwise in the domain, as the faces around a hole run
    assert a.sum() + rim_area == pytest.approx(poly, rel=1e-9)


def test_mean_value_weights_have_linear_precision():
    """Floater's weights reproduce a planar vertex from its neighbours: sum_j w_ij (x_j - x_i) = 0 for
    an interior vertex of a planar (tilted) fan, with the angles computed independently here."""
    rng = np.random.default_rng(3)
    k = 7
    ang = 2 * np.pi * np.arange(k) / k + rng.uniform(-0.3, 0.3, k)  # every gap below pi: a star around 0
    rad = rng.uniform(0.5, 2.0, k)
    ring = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    xy = np.r_[[[0.1, -0.05]], ring]
    F = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    P = np.c_[xy, np.zeros(k + 1)] @ q.T
    W = mean_value_weights(P, F).toarray()
    assert (W[0, 1:] > 0).all()
    assert np.allclose(W[0] @ (P - P[0]), 0, atol=1e-12)
    # w_0j from the definition: (tan(d/2) + tan(g/2)) / r, d and g the angles at the centre beside edge 0j
    e = xy[1:] - xy[0]
    th = np.arctan2(e[:, 1], e[:, 0])
    gap = np.mod(np.roll(th, -1) - th, 2 * np.pi)  # angle from spoke j to spoke j + 1
    w = (np.tan(gap / 2) + np.tan(np.roll(gap, 1) / 2)) / np.linalg.norm(e, axis=1)
    assert np.allclose(W[0, 1:], w, rtol=1e-12)


def test_rings_with_a_second_hole_are_no_annulus():
    """A second hole within the rings: three boundary loops, no disc: refused (the caller falls back)."""
    V, F, rim = _random_annulus(0, lambda xy: np.zeros(len(xy)))
    xy = V[:, :2]
    far = np.argmax(
        np.linalg.norm(xy[F].mean(1) - xy[rim].mean(0), axis=1) * (np.linalg.norm(xy[F].mean(1), axis=1) < 0.8)
    )
    F2 = np.delete(F, far, axis=0)
    with pytest.raises(NoDiscMap, match="not an annulus"):
        disc_map(V, rim, F2)

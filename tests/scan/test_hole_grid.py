# SPDX-License-Identifier: GPL-3.0-or-later
"""A hole's neighbourhood as a local height-field grid (fairspline.scan.hole), on surfaces of known
shape: the frame, the sampled heights (against matplotlib's linear interpolation of the same
triangles) and the holes that are no height field (a tube, a fold, an outer border)."""

import numpy as np
import pytest
from matplotlib.tri import LinearTriInterpolator, Triangulation

from fairspline.core.meshtopo import faces_within, mesh_topology, vertex_rings
from fairspline.core.tessellate import grid_faces
from fairspline.scan.hole import MIN_COS, OpenHole, hole_grid


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def sheet_with_hole(n=41, radius=0.25, seed=0, height=lambda x, y: 0.2 * (x * x - 0.5 * y * y) + 0.1 * x):
    x = np.linspace(-1, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    P = np.stack([X, Y, height(X, Y)], -1).reshape(-1, 3)
    F = grid_faces(np.ones((n, n), bool))
    cen = P[F].mean(1)
    F = F[np.hypot(cen[:, 0], cen[:, 1]) > radius]
    R = rotation(seed)
    return P @ R.T + np.array([3.0, -1.0, 2.0]), F, R


def the_hole(V, F):
    loops = mesh_topology(F, len(V)).loops
    return min(loops, key=len)  # the outer border is the longer loop


def rings_of(V, F, loop, k=2):
    d = vertex_rings(F, len(V), loop, k)
    return F[faces_within(F, d)], np.flatnonzero(d > 0)


def test_frame_and_heights_of_a_rotated_sheet():
    V, F, R = sheet_with_hole()
    loop = the_hole(V, F)
    ring, ringv = rings_of(V, F, loop)
    hg = hole_grid(V, loop, ring, ringv, cell=0.04)
    # the sheet's normal at the hole's centre is R @ (-dz/dx, -dz/dy, 1) = R @ (-0.1, 0, 1), normalised;
    # the frame's normal is the best-aligned with every ring face, within a few degrees of it
    n_true = R @ np.array([-0.1, 0.0, 1.0])
    n_true /= np.linalg.norm(n_true)
    assert np.degrees(np.arccos(hg.axes[2] @ n_true)) < 5.0
    np.testing.assert_allclose(hg.axes @ hg.axes.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(hg.axes) > 0 and hg.min_cos > MIN_COS
    # the sampled heights are the mesh's piecewise-linear surface: matplotlib's linear interpolation of
    # the same projected triangles
    local = hg.to_local(V)
    tri = Triangulation(local[:, 0], local[:, 1], ring)
    interp = LinearTriInterpolator(tri, local[:, 2])
    I, J = np.nonzero(hg.mask)
    xy = np.asarray(hg.corner) + hg.cell * np.c_[I, J]
    ref = interp(xy[:, 0], xy[:, 1])
    ok = ~np.ma.getmaskarray(ref)
    assert ok.mean() > 0.95
    np.testing.assert_allclose(hg.heights[I, J, 0][ok], np.asarray(ref)[ok], atol=1e-12)
    # the cells inside the rim are the unknowns, and every one of them is inside the hole's disc
    inside = np.argwhere(hg.hole_cells)
    world = hg.to_world(np.c_[np.asarray(hg.corner) + hg.cell * inside, np.zeros(len(inside))])
    back = (world - np.array([3.0, -1.0, 2.0])) @ R  # sheet coordinates (x, y, .)
    assert np.hypot(back[:, 0], back[:, 1]).max() < 0.25 + 2 * 0.05
    assert not hg.mask[hg.hole_cells].any()
    np.testing.assert_allclose(hg.to_local(hg.to_world(local)), local, atol=1e-12)


def test_a_tube_is_no_height_field(make_samples, tmp_path):
    t = make_samples.make_tube(str(tmp_path))
    V, F = t["vertices"], t["faces"]
    for loop in mesh_topology(F, len(V)).loops:
        ring, ringv = rings_of(V, F, loop)
        with pytest.raises(OpenHole, match="tube, a fold or a wall"):
            hole_grid(V, loop, ring, ringv, cell=0.1)


def test_a_fold_is_no_height_field():
    """A sheet folded over itself like a hairpin, the hole across the bend."""
    s = np.linspace(0, 1, 40)
    t = np.linspace(-0.5, 0.5, 21)
    S, T = np.meshgrid(s, t, indexing="ij")
    ang = np.pi * np.clip((S - 0.35) / 0.3, 0, 1)  # straight, a half-turn of radius 0.1, straight back
    x = np.where(S < 0.35, S, np.where(S > 0.65, 0.35 - (S - 0.65), 0.35 + 0.1 * np.sin(ang)))
    z = np.where(S < 0.35, 0.0, np.where(S > 0.65, 0.2, 0.1 - 0.1 * np.cos(ang)))
    P = np.stack([x, T, z], -1).reshape(-1, 3)
    F = grid_faces(np.ones(S.shape, bool))
    cen = P[F].mean(1)
    F = F[np.hypot(cen[:, 0] - 0.42, cen[:, 1]) > 0.12]
    loop = the_hole(P, F)
    ring, ringv = rings_of(P, F, loop)
    with pytest.raises(OpenHole, match="not a height field"):
        hole_grid(P, loop, ring, ringv, cell=0.02)


def test_an_outer_border_is_no_hole():
    V, F, _ = sheet_with_hole(n=21, radius=0.0)
    loops = mesh_topology(F, len(V)).loops
    assert len(loops) == 1
    ring, ringv = rings_of(V, F, loops[0])
    with pytest.raises(OpenHole, match="bounds the surface"):
        hole_grid(V, loops[0], ring, ringv, cell=0.1)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The hole fill's numpy solvers against independent references: the masked grid fit against the
engine's solver (scipy's banded LU and Cholesky) and a dense least-norm solve of the paper's equations,
the faired triangulation against scipy's sparse LU, the disc map against scipy's sparse LU, and a
fill through the command line that needs every solver and loads no scipy."""

import numpy as np
import pytest

from fairspline.core import disc_map as dm
from fairspline.core import hole_fairing as hf
from fairspline.core.bspline import _local, stiffness_bands
from fairspline.core.energies import CURVATURE_VARIATION
from fairspline.core.patch_fit import PatchFit, cho_solve_dense, interpolate_patch, masked_grid_dense
from fairspline.core.surfaces import interpolate_surface


def _grid(nu=14, nv=12, seed=0, hole=((4, 10), (3, 8)), dim=1):
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij")
    z = np.sin(2.3 * u + 0.4) * np.cos(1.7 * v) + 0.3 * u * v + 0.01 * rng.standard_normal(u.shape)
    g = np.dstack([u, v, z])[..., -dim:] if dim in (1, 3) else None
    mask = np.ones((nu, nv), bool)
    (a, b), (c, d) = hole
    mask[a:b, c:d] = False
    mask[a, c] = True  # an island of data inside the hole
    return g, mask


@pytest.mark.parametrize(
    "energy, alpha, dim", [("thin-plate", 0.01, 1), ("paper", 1.0, 1), (CURVATURE_VARIATION, 0.0, 3)]
)
def test_dense_masked_fit_equals_the_engines(energy, alpha, dim):
    g, mask = _grid(dim=dim)
    opts = dict(alpha=alpha, beta=1.0, energy=energy, degree=3)
    fit = interpolate_patch(g, mask, **opts)
    ref = interpolate_surface(g, mask=mask, adp=False, **opts)
    assert isinstance(fit, PatchFit)
    C, R = fit.surface.coefficients, ref.surface.coefficients
    assert C.shape == R.shape
    assert np.abs(C - R).max() <= 1e-9 * np.abs(R).max()
    for a, b in zip(fit.parameters, ref.parameters):
        assert np.array_equal(a, b)
    # it interpolates the known cells
    u, v = fit.parameters
    assert np.abs(fit.surface(u, v)[mask] - g[mask]).max() < 1e-9


def test_dense_masked_fit_minimises_the_energy_of_the_papers_equations():
    """Independent of both solvers: the control net V = F_u Z F_v^T with F from the KKT system of each
    axis (eq. 6-11) solved by least squares, and the missing cells from the normal equations of the
    thin-plate energy in V, assembled as Kronecker products (eq. 16-24)."""
    g, mask = _grid(nu=9, nv=8, hole=((3, 6), (2, 6)))
    alpha = 0.01

    def F(N):
        L, p = N - 1, 3
        n = L + p
        dense = lambda D: sum(np.diag(D[k, : n - k], k) + (np.diag(D[k, : n - k], -k) if k else 0) for k in range(4))
        K = dense(alpha * stiffness_bands(L, p, 1) + stiffness_bands(L, p, 2))
        K = K / K.diagonal().mean()
        seg, vals = _local(np.arange(N, dtype=float), L, p, 0)
        B = np.zeros((N, n))
        for a in range(4):
            B[np.arange(N), seg + a] = vals[:, a]
        A = np.block([[K, B.T], [B, np.zeros((N, N))]])
        return np.linalg.lstsq(A, np.r_[np.zeros((n, N)), np.eye(N)], rcond=None)[0][:n], n

    (Fu, nu), (Fv, nv) = F(9), F(8)
    dense = lambda L, d: sum(
        np.diag(stiffness_bands(L, 3, d)[k, : L + 3 - k], k)
        + (np.diag(stiffness_bands(L, 3, d)[k, : L + 3 - k], -k) if k else 0)
        for k in range(4)
    )
    K = lambda d, e: np.kron(dense(8, d), dense(7, e))  # u-major vec of the (nu, nv) control net
    # thin plate: alpha (|w_u|^2 + |w_v|^2) + |w_uu|^2 + 2 |w_uv|^2 + |w_vv|^2
    E = alpha * (K(1, 0) + K(0, 1)) + K(2, 0) + 2 * K(1, 1) + K(0, 2)
    T = np.kron(Fu, Fv)  # vec V = (F_u kron F_v) vec Z
    H = T.T @ E @ T
    z = g[..., 0].ravel()
    y, k = ~mask.ravel(), mask.ravel()
    zy = np.linalg.lstsq(H[np.ix_(y, y)], -H[np.ix_(y, k)] @ z[k], rcond=None)[0]
    z_full = z.copy()
    z_full[y] = zy
    V_ref = (T @ z_full).reshape(nu, nv)
    V = masked_grid_dense(g, mask, degree=(3, 3), alpha=(alpha, alpha), beta=(1.0, 1.0), energy="thin-plate")
    assert np.abs(V[..., 0] - V_ref).max() < 1e-8 * np.abs(V_ref).max()


def test_the_dense_path_hands_large_or_bad_grids_to_the_engine():
    g, mask = _grid()
    assert (
        masked_grid_dense(
            g, np.zeros_like(mask) | mask, degree=(3, 3), alpha=(0.01,) * 2, beta=(1.0,) * 2, energy="thin-plate"
        )
        is not None
    )
    big = np.ones((300, 4), bool)
    big[5:290, 1:3] = False
    G = np.zeros((300, 4, 1))
    assert masked_grid_dense(G, big, degree=(3, 3), alpha=(0.01,) * 2, beta=(1.0,) * 2, energy="thin-plate") is None
    fit = interpolate_patch(G, big)
    assert not isinstance(fit, PatchFit) and np.abs(fit.surface.coefficients).max() < 1e-12


def test_blocked_cholesky_solve_matches_a_dense_solve():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((200, 200))
    H = A @ A.T + 200 * np.eye(200)
    b = rng.standard_normal((200, 3))
    x = cho_solve_dense(np.linalg.cholesky(H), b, block=48)
    assert np.abs(x - np.linalg.solve(H, b)).max() < 1e-12 * np.abs(x).max()


def _sphere_hole():
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_sphere(radius=1.0, subdiv=3)
    V, F = ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix().astype(np.int64)
    cen = V[F].mean(1)
    cen /= np.linalg.norm(cen, axis=1, keepdims=True)
    F = F[np.arccos(np.clip(cen @ np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93]), -1, 1)) > 0.45]
    from fairspline.core.meshtopo import boundary_loops

    (loop,) = boundary_loops(F, len(V))
    return V, F, loop


@pytest.mark.parametrize("order", [1, 2, 3])
def test_dense_fairing_equals_the_sparse_lu(order):
    V, F, loop = _sphere_hole()
    poly, _ = hf.rim_domain(V[loop])
    h = float(np.mean(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1)))
    from fairspline.core.triangulate import lattice_points, triangulate_polygon

    pts = lattice_points(poly, h)
    tri = np.asarray(triangulate_polygon(poly, pts), np.int64)
    k = len(pts)
    assert 20 < k <= hf._DENSE_FAIR
    a = hf._fair(V, loop, tri, k, F, order, 2)
    b = hf._fair(V, loop, tri, k, F, order, 2, sparse=True)
    assert np.abs(a - b).max() < 1e-9
    # near the sphere (the membrane through the rim alone sags most)
    assert np.abs(np.linalg.norm(a, axis=1) - 1).max() < (0.15 if order == 1 else 0.05)


def test_dense_disc_map_equals_the_sparse_lu(monkeypatch):
    V, F, loop = _sphere_hole()
    from fairspline.core.meshtopo import faces_within, vertex_adjacency, vertex_rings

    dist = vertex_rings(F, len(V), loop, 2, vertex_adjacency(F, len(V)))
    ring = F[faces_within(F, dist)]
    a = dm.disc_map(V, loop, ring)
    monkeypatch.setattr(dm, "_DENSE_MAP", -1)
    b = dm.disc_map(V, loop, ring)
    assert np.array_equal(a.vertices, b.vertices)
    assert np.abs(a.uv - b.uv).max() < 1e-12 * a.radius


def _hairpin_with_holes(R=0.8, n_s=120, n_y=40):
    """A sheet bent into a hairpin of radius R (straight, half a circle, straight back) with a hole on
    the bend, where no plane sees its rings as a height field (the disc domain's patch)."""
    from fairspline.core.tessellate import grid_faces

    s = np.linspace(-12.0, 12.0 + np.pi * R, n_s)
    y = np.linspace(0.0, 12.0, n_y)
    S, Y = np.meshgrid(s, y, indexing="ij")
    t = np.clip(S, 0.0, np.pi * R) / R
    x = np.where(S < 0, S, np.where(S > np.pi * R, -(S - np.pi * R), R * np.sin(t)))
    z = np.where(S < 0, 0.0, np.where(S > np.pi * R, 2 * R, R * (1 - np.cos(t))))
    V = np.stack([x, Y, z], -1).reshape(-1, 3)
    F = grid_faces(np.ones((n_s, n_y), bool))
    c = np.stack([S, Y], -1).reshape(-1, 2)[F].mean(1)
    return V, F[np.hypot(c[:, 0] - np.pi * R / 2, c[:, 1] - 6.0) > 1.2]


def test_a_fill_that_solves_every_kind_of_patch_loads_no_scipy(tmp_path, fill_in_fresh_process):
    """A hairpin with a hole on its bend (the spline over the disc domain, with its faired stand-in and
    the disc map; the sheet's outer edge is over the largest hole size and stays open): the command
    line closes it as the in-process fill does, and loads no scipy module."""
    from fairspline.app.holes import run_fill
    from fairspline.io import read_scan, write_mesh

    V, F = _hairpin_with_holes()
    res = run_fill({"vertices": V, "faces": F})
    inner = [h for h in res["measures"]["holes"] if h["rim_edges"] < 100]
    assert [h["method"] for h in inner] == ["disc"], inner
    assert all(h["status"] == "closed" and h["patch_vertices"] > 10 for h in inner)
    src = write_mesh(str(tmp_path / "hairpin.ply"), V, F)
    out = tmp_path / "closed.ply"
    rc, mods, r = fill_in_fresh_process(src, out, timeout=300)
    assert rc in ("0", "3", "None") and mods == "[]", (r.stdout, r.stderr)
    closed = read_scan(str(out))
    layer = res["layers"][0]
    assert len(closed["vertices"]) == len(layer["vertices"])
    assert np.abs(closed["vertices"] - layer["vertices"]).max() < 1e-9

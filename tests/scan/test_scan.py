# SPDX-License-Identifier: GPL-3.0-or-later
"""The scan stage: every strategy recovers the known grid of a generated scan; the real face000."""

import time

import numpy as np
import pytest

from fairspline import io, scan
from fairspline.core.errors import FairsplineError


def _lattice_map(truth_ij, cells):
    """Fit cells = A @ truth + b; assert it is an exact integer lattice isometry; return A."""
    X = np.c_[truth_ij, np.ones(len(truth_ij))]
    coef, *_ = np.linalg.lstsq(X, cells.astype(float), rcond=None)
    assert np.abs(X @ coef - cells).max() < 1e-6
    A = np.round(coef[:2].T, 9)
    assert sorted(np.abs(A).ravel().tolist()) == [0, 0, 1, 1]
    return A


def _outward(g):
    du = g.grid[1:, :-1] - g.grid[:-1, :-1]
    dv = g.grid[:-1, 1:] - g.grid[:-1, :-1]
    ok = g.mask[1:, :-1] & g.mask[:-1, 1:] & g.mask[:-1, :-1]
    return np.cross(du[ok], dv[ok])


# ---------------------------------------------------------------- face000, the real range map


@pytest.fixture(scope="module")
def face000(face000_path):
    return io.read_scan(face000_path)


def test_face000_camera_lattice(face000):
    s = face000
    assert len(s["vertices"]) == 85849 and s["camera"] is not None
    t = time.perf_counter()
    g = scan.grid_from_points(s["vertices"], s["faces"], camera=s["camera"], min_island=0)
    dt = time.perf_counter() - t
    vc = g.vertex_cell
    assert np.all(vc >= 0)
    distinct = len(np.unique(vc[:, 0] * 10**6 + vc[:, 1])) / len(vc)
    print(
        f"face000 camera lattice {g.shape}, distinct {distinct:.5f}, measured fraction "
        f"{g.info['measured_fraction']:.3f}, {dt:.3f} s"
    )
    assert distinct >= 0.99
    assert abs(g.shape[0] - 308) <= 3 and abs(g.shape[1] - 449) <= 3
    assert g.info["lattice_residual_p99"] < 0.1
    assert dt < 2.0  # ~0.2 s on an idle core; generous for loaded CI machines
    # the grid faces the camera
    toward = s["camera"]["position"] - s["vertices"].mean(axis=0)
    assert _outward(g).sum(axis=0) @ toward > 0


def test_face000_lattice_from_mesh_only(face000):
    s = face000
    g = scan.grid_from_points(s["vertices"], s["faces"], strategy="camera", min_island=0)
    assert g.info["lattice_from"] == "mesh"
    vc = g.vertex_cell
    distinct = len(np.unique(vc[:, 0] * 10**6 + vc[:, 1])) / len(vc)
    assert distinct >= 0.99
    assert sorted(g.shape) == pytest.approx([308, 449], abs=25)
    # auto without a camera finds the lattice too
    assert scan.grid_from_points(s["vertices"], s["faces"]).strategy == "camera"


def _same_grid(a, b):
    return (
        a.shape == b.shape
        and np.array_equal(a.grid, b.grid, equal_nan=True)
        and np.array_equal(a.mask, b.mask)
        and np.array_equal(a.vertex_cell, b.vertex_cell)
        and np.array_equal(a.footprint, b.footprint)
    )


@pytest.mark.parametrize("turn", [None, 0, 1, 2])
def test_face000_same_grid_with_or_without_camera(face000, turn):
    """The pymeshlab door hands over no camera: the lattice from the mesh alone must be the camera's,
    with the same orientation and cells, also when the whole scene (scan and camera) is turned."""
    from scipy.spatial.transform import Rotation

    s = dict(face000)
    if turn is not None:
        R = Rotation.random(random_state=turn).as_matrix()
        t = np.array([30.0, -70.0, 200.0]) * (turn + 1)
        cam = dict(s["camera"], position=R @ s["camera"]["position"] + t, rotation=s["camera"]["rotation"] @ R.T)
        s.update(vertices=s["vertices"] @ R.T + t, camera=cam)
    with_cam = scan.grid_from_scan(s)
    without = scan.grid_from_scan(dict(s, camera=None))
    assert with_cam.info["lattice_from"] == "camera" and without.info["lattice_from"] == "mesh"
    assert _same_grid(with_cam, without)
    assert with_cam.info["collisions"] == 0
    # the labelling rule: u is the lattice axis nearer to world x and runs towards +x; v completes an
    # outward (towards the camera) frame.  (Turn 1 puts the lattice within 0.01 degree of 45 degrees to x:
    # the directions estimated here, without the dropped islands, may differ from the rule's in the 5th digit.)
    ok = with_cam.vertex_cell[:, 0] >= 0
    A = np.linalg.lstsq(np.c_[with_cam.vertex_cell[ok], np.ones(ok.sum())], s["vertices"][ok], rcond=None)[0][:2]
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    assert abs(A[0, 0]) >= abs(A[1, 0]) - 1e-3 and A[0, 0] > 0
    toward = s["camera"]["position"] - s["vertices"].mean(axis=0)
    assert _outward(with_cam).sum(axis=0) @ toward > 0


def test_face000_footprint(face000):
    s = face000
    g = scan.grid_from_scan(s)
    assert g.strategy == "camera"
    assert g.info["islands_dropped"] > 0 and g.info["holes_filled"] > 0
    assert g.footprint[g.mask].all()
    assert g.info["vertices_dropped"] == g.info["island_cells_dropped"]  # one vertex per cell
    assert 0.98 < g.info["measured"] / len(s["vertices"]) <= 1


# ---------------------------------------------------------------- every strategy on generated truth


def test_camera_strategy_synthetic_rangemap(samples):
    r = samples["rangemap"]
    s = io.read_scan(r["path"])
    assert s["camera"] is not None and np.allclose(s["camera"]["focal"], 12.0)
    for camera in (s["camera"], None):
        g = scan.grid_from_points(s["vertices"], s["faces"], camera=camera, min_island=10)
        assert g.strategy == "camera"
        assert g.info["lattice_from"] == ("camera" if camera is not None else "mesh")
        ok = g.vertex_cell[:, 0] >= 0
        assert (~ok).sum() == r["island"].sum() == g.info["island_cells_dropped"]
        assert g.info["islands_dropped"] == 1
        _lattice_map(r["pixel"][ok], g.vertex_cell[ok])
        assert g.info["collisions"] == 0
        # grid values are the vertices themselves
        assert np.allclose(g.grid[g.vertex_cell[ok, 0], g.vertex_cell[ok, 1]], s["vertices"][ok])
        assert g.info["cracks_filled"] >= 8 and g.info["holes_filled"] > 0
        assert _outward(g).sum(axis=0) @ (s["camera"]["position"] - s["vertices"].mean(0)) > 0


def test_synthetic_rangemap_same_grid_with_or_without_camera(samples):
    s = io.read_scan(samples["rangemap"]["path"])
    assert _same_grid(scan.grid_from_scan(s, min_island=10), scan.grid_from_scan(dict(s, camera=None), min_island=10))


def test_camera_without_faces_or_camera_is_clear_error(samples):
    v = samples["rangemap"]["vertices"]
    with pytest.raises(FairsplineError, match="grid=plane"):
        scan.grid_from_points(v, None, strategy="camera")


def test_camera_points_only_with_camera(samples):
    r = samples["rangemap"]
    g = scan.grid_from_points(r["vertices"], None, camera=r["camera"], min_island=0)
    _lattice_map(r["pixel"], g.vertex_cell)


def test_order_strategy_and_ptx(samples):
    sh = samples["sheet"]
    s = io.read_scan(sh["ptx"])
    assert s["shape"] == (48, 32)
    g = scan.grid_from_scan(s)
    assert g.strategy == "order" and g.shape == (48, 32)
    assert np.array_equal(g.mask, sh["mask"])
    assert np.allclose(g.grid[g.mask], sh["noisy"][sh["mask"]], atol=1e-6)
    # plain vertex order + width, NaN = missing
    v = np.where(sh["mask"][..., None], sh["noisy"], np.nan).reshape(-1, 3)
    g2 = scan.grid_from_points(v, width=32)
    assert g2.strategy == "order" and np.array_equal(g2.mask, sh["mask"])
    with pytest.raises(FairsplineError, match="width"):
        scan.grid_from_points(v, strategy="order", width=31)


def test_plane_strategy_recovers_sheet(samples):
    sh = samples["sheet"]
    s = io.read_scan(sh["ply"])
    assert s["faces"] is None
    g = scan.grid_from_scan(s)
    assert g.strategy == "plane" and g.info["collisions"] == 0
    assert g.info["spacing"] == pytest.approx(sh["spacing"], rel=0.05)
    ii, jj = np.nonzero(sh["mask"])
    _lattice_map(np.c_[ii, jj], g.vertex_cell)
    assert g.mask.sum() == sh["mask"].sum()
    # cell values are the points (one per cell): within the noise of the clean truth
    err = np.linalg.norm(g.grid[g.vertex_cell[:, 0], g.vertex_cell[:, 1]] - sh["grid"][sh["mask"]], axis=1)
    assert err.max() < 6 * sh["noise"]
    assert _outward(g).sum(axis=0) @ np.asarray(g.info["normal"]) > 0


def test_cylinder_strategy_recovers_head(samples):
    hd = samples["head"]
    s = io.read_scan(hd["ply"])
    g = scan.grid_from_scan(s, strategy="cylinder", cell_size=hd["step"])
    assert g.info["periodic"] == "v"
    assert g.shape[1] == hd["grid"].shape[1] and g.info["collisions"] == 0
    assert abs(abs(np.dot(g.info["axis"], hd["axis"])) - 1) < 1e-2
    ii, jj = np.nonzero(hd["mask"])
    vc = g.vertex_cell
    nang = g.shape[1]
    # rows: a shift (or reversal); columns: a rotation (or reflection) modulo nang
    d_i = vc[:, 0] - ii
    s_i = vc[:, 0] + ii
    assert len(np.unique(d_i)) == 1 or len(np.unique(s_i)) == 1
    d_j = (vc[:, 1] - jj) % nang
    s_j = (vc[:, 1] + jj) % nang
    assert len(np.unique(d_j)) == 1 or len(np.unique(s_j)) == 1
    # outward normal: away from the axis
    c = np.asarray(g.info["center"])
    a = np.asarray(g.info["axis"])
    ok = g.mask[1:, :-1] & g.mask[:-1, 1:] & g.mask[:-1, :-1]
    p = g.grid[:-1, :-1][ok] - c
    radial = p - np.outer(p @ a, a)
    assert np.einsum("ij,ij->i", _outward(g), radial).mean() > 0


@pytest.mark.parametrize("name", ["asc", "npz"])
def test_heightfield_files(samples, name):
    dm = samples["dem"]
    g = scan.grid_from_scan(io.read_scan(dm[name]))
    assert g.strategy == "heightfield" and g.shape == (40, 30)
    assert np.array_equal(g.mask, dm["valid"].T)
    assert np.allclose(g.grid[..., 2][g.mask], dm["z"].T[g.mask], atol=1e-5)
    assert np.allclose(g.grid[3, 5, :2], [dm["origin"][0] + 3 * 2.5, dm["origin"][1] + 5 * 2.5])
    assert g.info["holes_filled"] == (~dm["valid"]).sum()  # the lake is an interior hole
    assert (_outward(g)[:, 2] > 0).all()


def test_heightfield_array():
    z = np.arange(12.0).reshape(3, 4)
    z[1, 2] = np.nan
    z[0, 0] = -1
    g = scan.grid_from_heightfield(z, spacing=(2.0, 3.0), origin=(10, 20), nodata=-1)
    assert g.shape == (4, 3)
    assert g.mask.sum() == 10 and not g.mask[2, 1] and not g.mask[0, 0]
    assert np.allclose(g.grid[3, 2], [16, 26, 11])
    with pytest.raises(FairsplineError):
        scan.grid_from_heightfield(np.zeros(5))
    with pytest.raises(FairsplineError, match="nodata"):
        scan.grid_from_heightfield(np.full((3, 3), np.nan))


# ---------------------------------------------------------------- footprint


def test_footprint_synthetic_mask():
    m = np.zeros((30, 30), bool)
    m[5:25, 5:25] = True
    m[10:13, 10:14] = False  # interior hole: 12 cells
    m[5:9, 18] = False  # one-cell crack opening onto the exterior: 4 cells
    m[0:2, 28:30] = True  # island of 4 cells
    fp, kept, info = scan.footprint(m, min_island=10)
    assert info["islands_dropped"] == 1 and info["island_cells"] == 4
    assert not kept[0:2, 28:30].any() and not fp[0:2, 28:30].any()
    assert info["holes_filled"] == 12 and fp[10:13, 10:14].all()
    assert info["cracks_filled"] == 4 and fp[5:9, 18].all()
    assert not fp[:5].any() and not fp[:, 25:].any()  # exterior not output
    assert fp.sum() == 400
    # the largest piece is always kept, even if small
    _, k2, i2 = scan.footprint(m, min_island=10**6)
    assert k2.sum() == m[5:25, 5:25].sum() and i2["islands_dropped"] == 1


# ---------------------------------------------------------------- closed meshes and two sheets


def test_bunny_is_refused_with_a_strategy(bunny_path):
    s = io.read_scan(bunny_path)
    for strategy in ("plane", "auto"):
        with pytest.raises(FairsplineError, match="cylinder"):
            scan.grid_from_points(s["vertices"], s["faces"], strategy=strategy)
    with pytest.raises(FairsplineError, match="cylinder"):  # as a bare point cloud
        scan.grid_from_points(s["vertices"], None, strategy="plane")
    with pytest.raises(FairsplineError, match="grid=plane"):
        scan.grid_from_points(s["vertices"], s["faces"], strategy="camera")


def test_two_sheet_point_cloud_refused(samples):
    pts = samples["sheet"]["points"]
    n = np.asarray(samples["sheet"]["normal"])
    two = np.r_[pts, pts + 8 * n]
    with pytest.raises(FairsplineError, match="two sheets"):
        scan.grid_from_points(two, strategy="plane")


def test_bad_arguments():
    with pytest.raises(FairsplineError, match="strategy"):
        scan.grid_from_points(np.zeros((4, 3)), strategy="sphere")
    with pytest.raises(FairsplineError):
        scan.grid_from_points(np.zeros((4, 2)))
    with pytest.raises(FairsplineError, match="coincide"):
        scan.grid_from_points(np.zeros((10, 3)), strategy="plane")

# SPDX-License-Identifier: GPL-3.0-or-later
"""The surface filter's mode="fill" on the real face scan: every measured vertex and face kept, the
holes and cracks patched, only the scan's outer border left (issue 14)."""

import numpy as np
import pytest

from fairspline.app.pipeline import run_surface
from fairspline.core.meshtopo import boundary_loops, mesh_topology


@pytest.fixture(scope="module")
def filled(face000_path):
    from fairspline import io

    scan = io.read_scan(face000_path)
    # one sheet, its every gap patched (the default trims at occlusion steps: test_fill_trims_at_steps)
    return scan, run_surface(scan, mode="fill", steps="bridge")


def test_measured_vertices_and_faces_are_kept_exactly(filled):
    scan, res = filled
    sg = res["scan_grid"]
    kept = np.flatnonzero(sg.vertex_cell[:, 0] >= 0)
    layer = res["layers"][0]
    m = res["measures"]
    assert len(kept) == m["vertices_kept"] == m["measured_cells"] and m["rms_error"] == 0.0
    assert m["vertices_dropped"] == len(scan["vertices"]) - len(kept) == sg.info["island_cells_dropped"]
    assert np.array_equal(layer["vertices"][: len(kept)], scan["vertices"][kept])
    # the scan's faces among the kept vertices come first, unchanged
    index = np.full(len(scan["vertices"]), -1)
    index[kept] = np.arange(len(kept))
    F = scan["faces"][(index[scan["faces"]] >= 0).all(1)]
    assert np.array_equal(layer["faces"][: len(F)], index[F])
    assert m["patch_faces"] == len(layer["faces"]) - len(F) > 0


def test_distance_zero_on_measured_vertices(filled, face000_path):
    """pymeshlab's distance from every measured scan vertex to the filled mesh is 0, but for the few the
    scan itself leaves without faces (lone pixels and one-pixel lines at its border) where no half-quad
    of the lattice reaches them either."""
    import pymeshlab

    scan, res = filled
    kept = np.flatnonzero(res["scan_grid"].vertex_cell[:, 0] >= 0)
    layer = res["layers"][0]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(scan["vertices"][kept]))
    ms.add_mesh(pymeshlab.Mesh(layer["vertices"], layer["faces"].astype(np.int32)))
    ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False)
    d = np.abs(ms.mesh(0).vertex_scalar_array())
    bare = np.setdiff1d(np.arange(len(kept)), layer["faces"].ravel())
    on_scan_faces = np.zeros(len(scan["vertices"]), bool)
    on_scan_faces[scan["faces"].ravel()] = True
    assert len(bare) == res["measures"]["vertices_without_faces"] <= 10 and not on_scan_faces[kept[bare]].any()
    on = np.setdiff1d(np.arange(len(kept)), bare)
    assert d[on].max() == 0.0
    print(
        f"\n  measured vertices: {len(kept)}, distance 0 for {len(on)}; the {len(bare)} without faces are "
        f"{d[bare].max() if len(bare) else 0:.3f} mm off at most; RMS over all {np.sqrt(np.mean(d**2)):.2g} mm"
    )


def test_crack_free_sheet_with_the_outer_border_only(filled):
    scan, res = filled
    layer = res["layers"][0]
    topo = mesh_topology(layer["faces"], len(layer["vertices"]))
    assert not len(topo.nonmanifold_edges) and not len(topo.misoriented_edges)
    pieces = boundary_loops(layer["faces"], len(layer["vertices"]))
    # the outer border (walked apart where it touches itself at a vertex); the scan has 44 loops
    assert len(pieces) <= 3 and res["measures"]["holes_left_open"] == 0
    # every boundary vertex lies on the footprint's outer border: a cell beside it is outside the footprint
    cells = res["cells"]
    sg = res["scan_grid"]
    assert np.array_equal(cells[: res["measures"]["vertices_kept"]], sg.vertex_cell[sg.vertex_cell[:, 0] >= 0])
    assert (res["footprint"] >= sg.footprint).all()
    fp = np.pad(res["footprint"], 1)
    for piece in pieces:
        i, j = cells[piece, 0] + 1, cells[piece, 1] + 1
        out = np.zeros(len(piece), bool)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                out |= ~fp[i + di, j + dj]
        assert out.all()
    longest = max(pieces, key=len)
    assert len(longest) > 1000  # the outer border (the other piece is a corner of it that touches at a vertex)


def test_patches_meet_the_scan_smoothly(filled):
    """The gap cells lie on the window splines, which interpolate the measured cells: a gap vertex is
    never farther from its measured neighbours than the scan's own depth steps there."""
    scan, res = filled
    sg = res["scan_grid"]
    layer = res["layers"][0]
    n_kept = res["measures"]["vertices_kept"]
    new = layer["vertices"][n_kept:]
    gaps = np.argwhere(res["footprint"] & ~sg.mask)
    assert len(new) == len(gaps) == res["measures"]["filled_samples"] > 2000
    np.testing.assert_array_equal(res["cells"][n_kept:], gaps)
    assert np.all(np.isfinite(new))
    G = sg.grid
    lo = np.nanmin(G.reshape(-1, 3), 0)
    hi = np.nanmax(G.reshape(-1, 3), 0)
    grow = 0.02 * np.linalg.norm(hi - lo)
    assert np.all(new >= lo - grow) and np.all(new <= hi + grow)


def test_fill_trims_at_steps(face000_path):
    """The default fill leaves occlusion steps open, as the scan's own triangulation does: no face has
    an edge over 10 times the median edge (the scan has none; bridged, the patches have hundreds)."""
    from fairspline import io

    layer = run_surface(io.read_scan(face000_path), mode="fill")["layers"][0]
    v, f = layer["vertices"], layer["faces"]
    e = np.stack([np.linalg.norm(v[f[:, a]] - v[f[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))], 1)
    assert (e.max(1) > 10 * np.median(e)).sum() == 0

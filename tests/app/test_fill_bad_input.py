# SPDX-License-Identifier: GPL-3.0-or-later
"""Bad input to the hole filler gets a clear error, or a clear note (issue 14): a mesh without holes,
a point cloud, non-manifold edges, flipped faces, bad parameters, and the surface filter's mode=fill on
scans it cannot keep vertex for vertex."""

import numpy as np
import pytest

from fairspline import FairsplineError, FairsplineWarning
from fairspline.app.holes import run_fill
from fairspline.app.pipeline import run_surface
from fairspline.core.tessellate import grid_faces


def _clear(excinfo, *words):
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, ValueError) and len(msg) > 30 and "\n" not in msg, msg
    for w in words:
        assert w.lower() in msg.lower(), (w, msg)


@pytest.fixture(scope="module")
def bunny(bunny_path):
    from fairspline.io import read_scan

    s = read_scan(bunny_path)
    return s["vertices"], s["faces"]


def sheet(n=12):
    x = np.arange(n, dtype=float)
    X, Y = np.meshgrid(x, x, indexing="ij")
    return np.stack([X, Y, 0.02 * X * Y], -1).reshape(-1, 3), grid_faces(np.ones((n, n), bool))


def test_a_mesh_without_holes_is_copied_with_a_note(bunny):
    V, F = bunny
    with pytest.warns(FairsplineWarning, match="no holes"):
        res = run_fill({"vertices": V, "faces": F})
    m = res["measures"]
    assert (m["holes_found"], m["holes_closed"], m["holes_left_open"], m["patch_faces"]) == (0, 0, 0, 0)
    assert "no holes" in m["note"]
    layer = res["layers"][0]
    assert np.array_equal(layer["vertices"], V) and np.array_equal(layer["faces"], F)
    assert not layer["face_selection"].any()


def test_a_point_cloud_is_refused(bunny):
    V, _ = bunny
    for faces in (None, np.zeros((0, 3), np.int64)):
        with pytest.raises(FairsplineError) as e:
            run_fill({"vertices": V, "faces": faces})
        _clear(e, "point cloud", "no faces", "reconstruct")


def test_a_non_manifold_edge_is_refused(bunny):
    V, F = bunny
    fin = np.array([[F[0, 0], F[0, 1], F[500, 2]]])  # a third face on an edge of face 0
    with pytest.raises(FairsplineError) as e:
        run_fill({"vertices": V, "faces": np.r_[F[1:], F[:1], fin]})
    _clear(e, "non-manifold edge", "repair", "meshing_repair_non_manifold_edges")


def test_flipped_faces_are_refused():
    V, F = sheet()
    cells = V[F][:, :, :2].mean(1)
    F = F[np.hypot(cells[:, 0] - 5.5, cells[:, 1] - 5.5) > 2.5].copy()
    F[10] = F[10, ::-1]
    with pytest.raises(FairsplineError) as e:
        run_fill({"vertices": V, "faces": F})
    _clear(e, "not consistently oriented", "re-orient")


@pytest.mark.parametrize(
    "bad,words",
    [
        (dict(rings=0), ("rings", "at least 1")),
        (dict(max_hole_size=-1), ("max_hole_size", "at least 0")),
        (dict(resolution=0), ("resolution", "at least")),
        (dict(energy="soap"), ("energy", "thin-plate")),
        (dict(alpha=0, beta=0), ("alpha = beta = 0", "no energy")),
        (dict(tolerance=1), ("unknown parameter", "tolerance")),
    ],
)
def test_bad_parameters(bad, words):
    V, F = sheet()
    with pytest.raises(FairsplineError) as e:
        run_fill({"vertices": V, "faces": F}, **bad)
    _clear(e, *words)


def test_an_open_sheet_keeps_its_border_and_closes_its_hole():
    V, F = sheet(30)
    cells = V[F][:, :, :2].mean(1)
    F = F[np.hypot(cells[:, 0] - 14.5, cells[:, 1] - 14.5) > 3]
    m = run_fill({"vertices": V, "faces": F})["measures"]
    assert (m["holes_found"], m["holes_closed"], m["holes_left_open"]) == (2, 1, 1)
    assert "max_hole_size" in m["left_open"][0]["reason"]
    m = run_fill({"vertices": V, "faces": F}, max_hole_size=0)["measures"]  # no size limit: still refused
    assert m["holes_left_open"] == 1 and "bounds the surface" in m["left_open"][0]["reason"]
    m = run_fill({"vertices": V, "faces": F}, max_hole_edges=10)["measures"]
    assert m["holes_closed"] == 0 and all("max_hole_edges" in h["reason"] for h in m["left_open"])


def test_a_patch_through_other_surface_is_said_to_cross():
    """A separate closed spike (a tetrahedron) standing up through the hole: every patch would cut it.
    The hole is closed all the same (by the membrane through the rim), and the hole's record and the
    summary say that the patch crosses the surface."""
    V, F = sheet(30)
    cells = V[F][:, :, :2].mean(1)
    F = F[np.hypot(cells[:, 0] - 14.5, cells[:, 1] - 14.5) > 3.5]
    tet = np.array([[13.5, 14.0, 0.0], [15.5, 14.0, 0.0], [14.5, 15.5, 0.0], [14.5, 14.5, 9.0]])  # the sheet: z ~ 4
    n = len(V)
    V2 = np.r_[V, tet]
    F2 = np.r_[F, n + np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])]
    m = run_fill({"vertices": V2, "faces": F2})["measures"]
    assert m["holes_found"] == 2 and m["holes_closed"] == 1
    hole = min(m["holes"], key=lambda h: h["rim_edges"])
    assert hole["status"] == "closed" and hole["method"] == "faired" and hole["crosses_faces"] > 0
    assert "cut through" in hole["spline_refused"] and "cut through the surface" in m["summary"]
    assert m["holes_crossing"] == [hole["hole"]]
    m = run_fill({"vertices": V, "faces": F})["measures"]  # without the spike the spline closes it, clear
    assert m["holes_closed"] == 1 and not m["holes_crossing"] and m["methods"]["spline"] == 1


def test_mode_fill_needs_one_vertex_per_cell(samples):
    """A point cloud binned by grid=plane puts several vertices into a cell: mode=fill cannot keep each."""
    from fairspline import io

    scan = io.read_scan(samples["sheet"]["ply"])
    with pytest.raises(FairsplineError) as e:
        run_surface(scan, mode="fill", grid="plane", cell_size=3.0)
    _clear(e, "mode=fill", "share a cell", "cell_size")
    with pytest.raises(FairsplineError) as e:
        run_surface(io.read_scan(samples["rangemap"]["path"]), mode="fill", control_net_layer=True)
    _clear(e, "control net", "mode=interpolate")

# SPDX-License-Identifier: GPL-3.0-or-later
"""Occlusion steps are boundaries: a range map of two planes at different depths, with a known step."""

import numpy as np
import pytest

from fairspline.app.pipeline import run_surface
from fairspline.core.meshtopo import boundary_loops
from fairspline.scan import step_cuts, step_edges

NU, NV, STEP = 40, 30, 20  # rows 0..19 on the near plane, 20.. on the far one


def planes(depth=20.0, gap=0, noise=0.0, seed=0):
    """Two planes z = 0 (rows < STEP) and z = -depth (rows >= STEP + gap), unit spacing, gently tilted
    so neither is a coordinate plane; rows STEP .. STEP + gap - 1 unmeasured (the occlusion shadow)."""
    i, j = np.meshgrid(np.arange(NU, dtype=float), np.arange(NV, dtype=float), indexing="ij")
    z = 0.05 * i + 0.03 * j - depth * (i >= STEP)
    g = np.stack([i, j, z], -1) + np.random.default_rng(seed).normal(0, noise, (NU, NV, 3))
    m = np.ones((NU, NV), bool)
    m[STEP : STEP + gap] = False
    g[~m] = np.nan
    return g, m


def quads_across(cut):
    rows = np.flatnonzero(cut.any(axis=1))
    return rows, cut[rows].all(axis=1)


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_step_between_neighbours_cut_on_the_step(noise):
    g, m = planes(noise=noise)
    cut, gap, info = step_cuts(g, m)
    rows, full = quads_across(cut)
    # the quads between rows 19 and 20, every one of them, and nothing else: the trim is on the step
    assert rows.tolist() == [STEP - 1] and full.all()
    assert not gap.any() and info["steps"] == NV


def test_shadow_between_steps_leaves_the_footprint():
    g, m = planes(depth=20.0, gap=3)  # 20 spacings over 4 lattice steps: > 6 + 2 x 3
    cut, gap, _ = step_cuts(g, m)
    assert np.flatnonzero(cut.any(axis=1)).tolist() == list(range(STEP - 1, STEP + 3))
    assert cut[STEP - 1 : STEP + 3].all()
    assert (gap == ~m).all()  # exactly the shadow's cells


@pytest.mark.parametrize("gap", [0, 3])
def test_the_edges_step_cuts_returns_are_step_edges(gap):
    g, m = planes(depth=20.0, gap=gap, noise=0.05)
    cut, gaps, info, (on_u, on_v) = step_cuts(g, m, edges=True)
    want_u, want_v = step_edges(g, m)
    assert np.array_equal(on_u, want_u) and np.array_equal(on_v, want_v)
    # the edges on the step lie along u between the planes' rows, one per column on each lattice segment
    assert on_u[STEP - 1 : STEP + gap].all() and on_u.sum() == NV * (gap + 1) and not on_v.any()
    cut0, gaps0, info0 = step_cuts(g, m)
    assert np.array_equal(cut, cut0) and np.array_equal(gaps, gaps0) and info == info0


@pytest.mark.parametrize("slope", [0.0, 4.0])
def test_holes_in_a_smooth_region_are_not_steps(slope):
    """A paraboloid (and one seen at a grazing angle: spacings 4x along u) with a disc hole: no cut."""
    i, j = np.meshgrid(np.arange(NU, dtype=float), np.arange(NV, dtype=float), indexing="ij")
    z = slope * i + ((i - 20) ** 2 + (j - 15) ** 2) / 60
    g = np.stack([i, j, z], -1)
    m = (i - 18) ** 2 + (j - 14) ** 2 > 25
    g[~m] = np.nan
    cut, gap, info = step_cuts(g, m)
    assert not cut.any() and not gap.any() and info["steps"] == 0


@pytest.mark.parametrize("gap", [0, 3])
def test_surface_filter_trims_at_the_step_and_bridges_on_request(gap):
    g, m = planes(gap=gap)
    scan = {"vertices": np.where(m[..., None], g, np.nan).reshape(-1, 3), "faces": None}
    kw = dict(grid="order", width=NV, min_island=0, segments_u=12, segments_v=9, curvature="none")
    trim = run_surface(scan, **kw)
    bridge = run_surface(scan, steps="bridge", **kw)
    for out, sheets in ((trim, 2), (bridge, 1)):
        lay = out["layers"][0]
        v, f = lay["vertices"], lay["faces"]
        x = v[f][..., 0].mean(1)  # x: the row of the range map; faces in the quads from row 19 to row 20 + gap
        across = (x > STEP - 1) & (x < STEP + gap)
        assert len(boundary_loops(f)) == sheets
        if sheets == 2:
            assert not across.any()
            # every quad on either side is there: the trim is within a cell of the step
            assert len(f) == 2 * (NV - 1) * ((STEP - 1) + (NU - STEP - gap - 1))
            assert out["measures"]["steps"] == NV
        else:
            # one sheet: the quads across the step (a shadow reaching the grid border is filled only
            # as far as the footprint's crack closing goes)
            assert across.sum() == 2 * (NV - 1) if gap == 0 else across.sum() > 2 * (NV - 1) * gap
            assert out["measures"]["steps"] == 0


def test_fill_mode_adds_no_triangle_across_the_step():
    g, m = planes()
    scan = {"vertices": g.reshape(-1, 3), "faces": None}
    kw = dict(grid="order", width=NV, min_island=0, mode="fill", curvature="none")
    for steps, expected in (("trim", 0), ("bridge", 2 * (NV - 1))):
        f = run_surface(scan, steps=steps, **kw)["layers"][0]
        x = f["vertices"][f["faces"]][..., 0].mean(1)
        assert ((x > STEP - 1) & (x < STEP)).sum() == expected


def test_grid_filter_shows_the_cut():
    from fairspline.app.pipeline import run_grid

    g, m = planes()
    scan = {"vertices": g.reshape(-1, 3), "faces": None}
    for steps, expected in (("trim", 0), ("bridge", 2 * (NV - 1))):
        lay = run_grid(scan, grid="order", width=NV, min_island=0, steps=steps)["layers"][0]
        x = lay["vertices"][lay["faces"]][..., 0].mean(1)
        assert ((x > STEP - 1) & (x < STEP)).sum() == expected


def test_height_fields_are_never_cut():
    """A DEM samples its cliffs (z is a function of x, y): no occlusion, so no trim."""
    g, _ = planes()
    scan = {"vertices": None, "faces": None, "heightfield": {"z": g[..., 2].T, "spacing": 1.0}}
    out = run_surface(scan, segments_u=12, segments_v=9, curvature="none")
    assert out["measures"]["steps"] == 0
    assert len(boundary_loops(out["layers"][0]["faces"])) == 1


def test_bad_input_says_what_to_do():
    from fairspline.core.errors import FairsplineError

    g, m = planes()
    with pytest.raises(FairsplineError, match="spacings > 1"):
        step_cuts(g, m, ratio=1.0)
    with pytest.raises(FairsplineError, match="mask"):
        step_cuts(g, m[:-1])


def _steps_by_full_median(g, m, ratio, allowance):
    """The step rule with the local spacing from scipy's median filter over the whole lattice."""
    from scipy import ndimage

    line, a = np.nonzero(m.T)
    same = line[1:] == line[:-1]
    a, b, line = a[:-1][same], a[1:][same], line[:-1][same]
    d = np.linalg.norm(g[b, line] - g[a, line], axis=1)
    adjacent = b - a == 1
    spacing = np.full(m.shape, float(np.median(d[adjacent])))
    spacing[a[adjacent], line[adjacent]] = d[adjacent]
    local = ndimage.median_filter(spacing, size=9, mode="nearest")
    h = np.maximum(local[a, line], local[b, line])
    step = d > (ratio + 2.0 * (b - a - 1)) * h + allowance
    return line[step], a[step], b[step]


def test_medians_at_the_candidates_are_the_full_filters(face000_path):
    """The local spacing taken only where a pair could be a step gives the steps of the full median filter
    (face000's real lattice, planted planes with a shadow, and pure noise, which takes the full filter)."""
    from fairspline import io, scan
    from fairspline.scan.footprint import _line_steps

    face = scan.grid_from_scan(io.read_scan(face000_path))
    rng = np.random.default_rng(3)
    cases = [
        (face.grid, face.mask),
        planes(gap=3, noise=0.01),
        (rng.normal(size=(30, 40, 3)), rng.random((30, 40)) > 0.3),
    ]
    found = 0
    for g, m in cases:
        for ax in (0, 1):
            ga, ma = np.moveaxis(np.asarray(g, float), ax, 0), np.moveaxis(m, ax, 0)
            for allowance in (0.0, 0.05):
                got = _line_steps(ga, ma, 6.0, allowance)
                want = _steps_by_full_median(ga, ma, 6.0, allowance)
                assert all(np.array_equal(x, y) for x, y in zip(got, want)), (ga.shape, ax, allowance)
                found += len(want[0])
    assert found > 1000  # the cases have steps to find

# SPDX-License-Identifier: GPL-3.0-or-later
"""A filter's behaviour in the doors is a property of its catalogue entry (what its fit is, edge
output, the PNG, the success line, face marks, batch), not a check of which filter it is: a filter
with the same properties behaves the same."""

import dataclasses

import pytest

from fairspline import FairsplineError
from fairspline.app import catalogue as filters
from fairspline.app import jobs


def test_success_lines_from_the_catalogue():
    s = filters.SURFACE.describe({"segments": [3, 4], "rms_error": 0.012345}, {"vertices": 12345, "faces": 20})
    assert s == "12,345 vertices, 20 faces, 3 x 4 segments, rms 0.0123"
    assert filters.SURFACE.describe({}, {"vertices": 1, "faces": 0}) == "1 vertices, 0 faces, ? x ? segments, rms n/a"
    c = filters.CURVE.describe(
        {"segments": 7, "points": 9, "source": "edges", "inserted": 2, "rms_error": None}, {"vertices": 113}
    )
    assert c == "a curve of 7 segments through 9 points (edges, 2 inserted), 113 vertices, rms n/a"
    g = filters.GRID.describe(
        {"grid_shape": [5, 6], "grid_strategy": "camera", "measured_cells": 1000, "filled_samples": 3},
        {"vertices": 30},
    )
    assert g == "the 5 x 6 parameter grid (camera): 1,000 measured and 3 filled cells, 30 vertices"
    assert filters.FILL.describe({"summary": "closed 3 holes"}, {"vertices": 1}) == "closed 3 holes"


def test_properties_of_the_entries():
    assert [f.short for f in filters.FILTERS if f.spline == "surface"] == ["surface"]
    assert [f.short for f in filters.FILTERS if f.edges] == ["curve"]
    assert {f.short: f.render for f in filters.FILTERS} == {
        "surface": "mesh",
        "curve": "curve",
        "grid": "",
        "fill": "fill",
    }
    assert [f.short for f in filters.FILTERS if f.face_marks] == ["fill"]
    assert [f.short for f in filters.FILTERS if not f.batch] == ["grid"]


def test_edge_output_refuses_stl_whichever_filter_has_it(sheet, tmp_path):
    edgy = dataclasses.replace(filters.SURFACE, name="generate_edgy_surface", edges=True)
    with pytest.raises(FairsplineError, match="STL cannot hold a curve"):
        jobs.run_file(edgy, sheet, str(tmp_path / "x.stl"))
    with pytest.raises(FairsplineError, match="makes no spline surface to save"):
        jobs.run_file(dataclasses.replace(filters.SURFACE, spline=""), sheet, str(tmp_path / "x.ply"), spline="x.npz")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ask", [{"spline": "s.npz"}, {"params": {"mode": "fill", "cad": ["s.step"]}}])
def test_mode_fill_refuses_the_one_spline_in_one_wording(sheet, tmp_path, ask):
    kw = {"params": {"mode": "fill"}, **ask}
    kw = {k: (str(tmp_path / v) if k == "spline" else v) for k, v in kw.items()}
    if "cad" in kw["params"]:
        kw["params"] = dict(kw["params"], cad=[str(tmp_path / "s.step")])
    with pytest.raises(
        FairsplineError, match=r"mode=fill makes no one spline surface .* \(it solves one window per gap\); drop"
    ):
        jobs.run_file("surface", sheet, str(tmp_path / "x.ply"), **kw)


@pytest.fixture(scope="module")
def sheet(make_samples, tmp_path_factory):
    return make_samples.make_sheet(str(tmp_path_factory.mktemp("props")), nu=24, nv=16)["ply"]

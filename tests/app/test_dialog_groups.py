# SPDX-License-Identifier: GPL-3.0-or-later
"""Which parameters a dialog shows up front (Filter.basic) and which it folds away as advanced: a
property of the catalogue, so a parameter added later lands among the advanced ones and the MeshLab
dialog keeps fitting a 1280 x 800 screen (tests/meshlab/test_gui_screenshot.py measures the dialog)."""

import dataclasses
import json

import pytest

from fairspline.app import catalogue as filters

#: MeshLab 2025.07 draws about 26 px per row; with the info text, the advanced-parameters button and
#: the buttons below, more than this many up-front rows would not fit 800 px.
MOST_BASIC_ROWS = 12


@pytest.mark.parametrize("filt", filters.FILTERS, ids=lambda f: f.short)
def test_basic_names_real_parameters_and_few_rows(filt):
    names = [p.name for p in filt.params]
    assert set(filt.basic) <= set(names), set(filt.basic) - set(names)
    shown = [p for p in filt.params if not filt.is_advanced(p)]
    rows = sum(2 if p.unit == "mesh units" else 1 for p in shown)  # a length takes two lines
    assert rows <= MOST_BASIC_ROWS, [p.name for p in shown]
    if "tolerance" in names:  # what every user sets stays in sight
        assert not filt.is_advanced("tolerance")


def test_a_parameter_added_later_is_advanced():
    extra = filters.Param("new_knob", "int", 1, "A parameter another change adds.")
    surf = dataclasses.replace(filters.SURFACE, params=filters.SURFACE.params + (extra,))
    assert surf.is_advanced(extra) and surf.is_advanced("new_knob")
    assert not surf.is_advanced("tolerance") and not surf.is_advanced("mode")
    with pytest.raises(KeyError):
        surf.is_advanced("no_such")
    every = dataclasses.replace(filters.GRID, basic=())
    assert not any(every.is_advanced(p) for p in every.params)  # no basic list: everything up front


def test_the_plugin_reads_the_grouping_from_the_catalogue_json():
    dump = {f["name"]: f for f in json.loads(filters.catalogue_json())}
    for filt in filters.FILTERS:
        got = {p["name"]: p["advanced"] for p in dump[filt.name]["params"]}
        assert got == {p.name: filt.is_advanced(p) for p in filt.params}
    surface = dump[filters.SURFACE.name]["params"]
    assert [p["name"] for p in surface if not p["advanced"]] == list(filters.SURFACE.basic)

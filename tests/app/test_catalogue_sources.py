# SPDX-License-Identifier: GPL-3.0-or-later
"""Every choice list of the filter catalogue is the registry that implements it: grid strategies
(scan), parameterizations and energies (core), curvature fields (app/fields.py), file formats (io).
The catalogue writes the names out (so that the doors' help imports no numpy); here they are checked
name for name against the registries, every choice runs, and a registry entry added without its
catalogue choice fails the check."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fairspline import FairsplineError, io, scan
from fairspline.app import catalogue, fields, pipeline
from fairspline.app.fields import CURVATURE_FIELDS
from fairspline.core import acp, curves, energies, parameterize
from fairspline.core.acp import DOFS
from fairspline.core.curves import SMOOTHING
from fairspline.core.energies import ENERGIES
from fairspline.core.parameterize import METHODS
from fairspline.doors import cli


def sources():
    """(filter, parameter, registry names, extra choices the catalogue adds), the registries read now."""
    return [
        (catalogue.SURFACE, "grid", scan.STRATEGIES, ()),
        (catalogue.GRID, "grid", scan.STRATEGIES, ()),
        (catalogue.SURFACE, "parameterization", parameterize.METHODS, ()),
        (catalogue.CURVE, "parameterization", parameterize.METHODS, ()),
        (catalogue.SURFACE, "smoothing", curves.SMOOTHING, ()),
        (catalogue.CURVE, "smoothing", curves.SMOOTHING, ()),
        (catalogue.CURVE, "dof", acp.DOFS, ()),
        (catalogue.SURFACE, "energy", tuple(energies.ENERGIES), ()),
        (catalogue.SURFACE, "curvature", tuple(fields.CURVATURE_FIELDS), ("none",)),
    ]


def mismatches():
    """The catalogue's lists that differ from their registries (by name, or by order for the written
    lists, whose order is the registry's)."""
    bad = [
        f"{filt.name}.{name}"
        for filt, name, names, extra in sources()
        if set(filt.param(name).choices) != set(names) | set(extra)
    ]
    written = {
        "STRATEGIES": scan.STRATEGIES,
        "PARAMETERIZATIONS": parameterize.METHODS,
        "SMOOTHING": curves.SMOOTHING,
        "DOFS": acp.DOFS,
        "ENERGIES": tuple(energies.ENERGIES),
        "CURVATURE_FIELDS": tuple(fields.CURVATURE_FIELDS),
        "SCAN_FORMATS": tuple(io.READERS),
        "MESH_FORMATS": tuple(io.WRITERS),
    }
    return bad + [n for n, names in written.items() if getattr(catalogue, n) != tuple(names)]


@pytest.mark.parametrize("filt, name, names, extra", sources(), ids=[f"{s[0].name}.{s[1]}" for s in sources()])
def test_choices_are_the_registry(filt, name, names, extra):
    p = filt.param(name)
    assert set(p.choices) == set(names) | set(extra) and len(p.choices) == len(set(p.choices))
    assert p.choices[0] == p.default  # MeshLab's dialog and its .mlx store an enum by index
    assert scan.STRATEGIES == ("auto", *scan.GRIDDERS)


def test_the_written_lists_are_the_registries():
    assert mismatches() == []


def test_formats_are_the_io_registry():
    assert catalogue.SCAN_FORMATS == tuple(io.READERS) and catalogue.MESH_FORMATS == tuple(io.WRITERS)
    assert io.SCAN_FORMATS == catalogue.SCAN_FORMATS and io.MESH_FORMATS == catalogue.MESH_FORMATS
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    fmt = next(a for a in sub["batch"]._actions if a.dest == "format")
    assert tuple(fmt.choices) == io.MESH_FORMATS
    help_text = next(a for a in sub["surface"]._actions if a.dest == "input").help
    assert all(ext in help_text for ext in io.SCAN_FORMATS)


def test_a_registry_entry_without_its_choice_fails_the_check():
    """Extend each registry in a fresh interpreter: the check names that list, and only it."""
    code = f"""
import importlib.util
spec = importlib.util.spec_from_file_location("sources", {str(Path(__file__))!r})
t = importlib.util.module_from_spec(spec)
spec.loader.exec_module(t)
import fairspline.scan as scan, fairspline.core.energies as en, fairspline.core.parameterize as pa
import fairspline.app.fields as fi, fairspline.core.curves as cu, fairspline.core.acp as acp
import fairspline.io as io
from fairspline.app.catalogue import SURFACE, CURVE, GRID
S, C, G = SURFACE.name, CURVE.name, GRID.name
assert t.mismatches() == [], t.mismatches()
cases = [
    (cu, "SMOOTHING", cu.SMOOTHING + ("gcv",), [S + ".smoothing", C + ".smoothing", "SMOOTHING"]),
    (acp, "DOFS", acp.DOFS + ("knots",), [C + ".dof", "DOFS"]),
    (scan, "STRATEGIES", scan.STRATEGIES + ("sphere",), [S + ".grid", G + ".grid", "STRATEGIES"]),
    (en, "ENERGIES", dict(en.ENERGIES, membrane=None), [S + ".energy", "ENERGIES"]),
    (pa, "METHODS", pa.METHODS + ("affine",),
     [S + ".parameterization", C + ".parameterization", "PARAMETERIZATIONS"]),
    (fi, "CURVATURE_FIELDS", dict(fi.CURVATURE_FIELDS, shape_index=None), [S + ".curvature", "CURVATURE_FIELDS"]),
    (io, "READERS", dict(io.READERS, **{{".xyz": None}}), ["SCAN_FORMATS"]),
    (io, "WRITERS", dict(io.WRITERS, **{{".3mf": None}}), ["MESH_FORMATS"]),
]
for mod, name, extended, expected in cases:
    old = getattr(mod, name)
    setattr(mod, name, extended)
    assert t.mismatches() == expected, (name, t.mismatches())
    setattr(mod, name, old)
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


@pytest.fixture(scope="module")
def sheet():
    """A bumpy sheet with a hole, as a scan dict on a 24 x 20 lattice."""
    i, j = np.meshgrid(np.arange(24.0), np.arange(20.0), indexing="ij")
    z = np.sin(i / 5) * np.cos(j / 4) + 0.02 * i * j / 20
    keep = (i - 12) ** 2 + (j - 9) ** 2 > 9
    return {"vertices": np.stack([i, j, z], -1)[keep], "faces": None}


def test_every_grid_strategy_runs(samples):
    scans = {
        "camera": io.read_scan(samples["rangemap"]["path"]),
        "order": io.read_scan(samples["sheet"]["ptx"]),
        "plane": io.read_scan(samples["sheet"]["ply"]),
        "cylinder": io.read_scan(samples["head"]["ply"]),
    }
    assert set(scans) == set(scan.GRIDDERS)
    for name, s in scans.items():
        g = scan.grid_from_scan(s, strategy=name, min_island=0)
        assert g.strategy == name and g.mask.any()


@pytest.mark.parametrize("energy", list(ENERGIES))
def test_every_energy_runs(sheet, energy):
    out = pipeline.run_surface(sheet, energy=energy, tolerance=0.05)
    assert out["measures"]["energy_name"] == energy and out["measures"]["rms_error"] <= 0.05


@pytest.mark.parametrize("smoothing", SMOOTHING)
def test_every_smoothing_runs(sheet, smoothing):
    out = pipeline.run_surface(sheet, smoothing=smoothing, tolerance=0.05)
    assert out["measures"]["rms_error"] <= 0.05 * (1 + 1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_every_parameterization_runs(sheet, method):
    out = pipeline.run_surface(sheet, parameterization=method, adp=True, tolerance=0.05)
    assert out["measures"]["rms_error"] <= 0.05
    pts = np.c_[np.arange(8.0), np.sin(np.arange(8.0)), np.zeros(8)]
    assert pipeline.run_curve({"vertices": pts, "faces": None}, parameterization=method)["measures"]["rms_error"] < 1e-9


@pytest.mark.parametrize("dof", DOFS)
def test_every_dof_runs(dof):
    pts = np.c_[np.arange(8.0), np.sin(np.arange(8.0)), np.zeros(8)]
    m = pipeline.run_curve({"vertices": pts, "faces": None}, dof=dof)["measures"]
    assert m["rms_error"] < 1e-9 and m["segments"] == (21 if dof == "acp" else 7)
    with pytest.raises(FairsplineError, match="mode=interpolate"):
        pipeline.run_curve({"vertices": pts, "faces": None}, dof="acp", mode="approximate", segments=4)
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command").choices
    dof = next(a for a in sub["curve"]._actions if a.dest == "dof")
    assert tuple(dof.choices) == catalogue.CURVE.param("dof").choices and dof.default in (None, "adp")


def test_every_curvature_field_runs_with_its_sign(sheet):
    for name, f in CURVATURE_FIELDS.items():
        m = pipeline.run_surface(sheet, curvature=name, tolerance=0.05)["measures"]
        lo, hi = m["curvature_range"]
        assert m["curvature"] == name
        assert (lo == -hi) if f.signed else (lo >= 0), (name, lo, hi)  # signed: a range symmetric about 0

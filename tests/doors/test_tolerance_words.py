# SPDX-License-Identifier: GPL-3.0-or-later
"""``tolerance="auto"`` in every door (0 stays its synonym), and NaN refused in the pymeshlab door's
words, as the command line refuses it."""

import os
import subprocess
import sys

import numpy as np
import pymeshlab
import pytest

import fairspline
import fairspline.meshlab  # noqa: F401  (adds the filters to pymeshlab)
from fairspline.app import catalogue, jobs
from fairspline.doors import pymeshlab as door


@pytest.fixture(scope="module")
def sheet(make_samples, tmp_path_factory):
    return make_samples.make_sheet(str(tmp_path_factory.mktemp("tol_words")), nu=24, nv=16)["ply"]


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def test_the_catalogue_takes_the_word_for_its_value():
    p = catalogue.SURFACE.param("tolerance")
    assert p.check("auto") == 0.0 and p.check(" AUTO ") == 0.0 and p.check(0) == 0.0
    assert catalogue.CURVE.param("tolerance").check("auto") == 0.0
    with pytest.raises(fairspline.FairsplineError, match="must be a number, not 'automatic'"):
        p.check("automatic")
    with pytest.raises(fairspline.FairsplineError, match="must be a number, not 'auto'"):
        catalogue.SURFACE.param("alpha").check("auto")  # only parameters that name a value in words


def test_cli_tolerance_auto_is_tolerance_0(tmp_path, sheet):
    for tol in ("auto", "0"):
        r = cli("-q", "surface", sheet, "-o", tmp_path / f"{tol}.ply", "--tolerance", tol)
        assert r.returncode == 0, r.stderr
    assert (tmp_path / "auto.ply").read_bytes() == (tmp_path / "0.ply").read_bytes()
    r = cli("surface", sheet, "-o", tmp_path / "x.ply", "--tolerance", "aut")
    assert r.returncode == 2 and "must be a number, not 'aut'" in r.stderr
    assert "(default: auto, at least 0.0)" in " ".join(cli("surface", "--help").stdout.split())


def test_batch_and_the_job_runner_take_auto(tmp_path, sheet):
    r = cli("-q", "batch", sheet, "-o", tmp_path / "b", "--tolerance", "auto", "--workers", "1")
    assert r.returncode == 0, r.stderr
    rep = jobs.run_file("surface", sheet, str(tmp_path / "j.ply"), params={"tolerance": "auto"})
    assert rep["params"]["tolerance"] == 0.0
    assert (tmp_path / "j.ply").read_bytes() == (tmp_path / "b" / "sheet.ply").read_bytes()


@pytest.fixture(params=["python", "native"])
def either_door(request):
    before = door.door()[0]
    try:
        door.install(request.param)
    except fairspline.FairsplineError as exc:  # the native plugin is not built for this pymeshlab
        door.install(before or "auto")
        if os.environ.get("FAIRSPLINE_REQUIRE_MESHLAB") == "1":
            pytest.fail(str(exc))
        pytest.skip(f"{exc} (scripts/install-meshlab-plugin --pymeshlab)")
    if door.door()[0] != request.param:
        door.install(before or "auto")
        pytest.skip(f"the {request.param} door is not available here (the native plugin is not built)")
    yield request.param
    door.install(before or "auto")


def test_pymeshlab_door_takes_auto(sheet, either_door):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(sheet)
    a = ms.generate_fair_bspline_surface(tolerance="auto")
    ms.set_current_mesh(0)
    b = ms.generate_fair_bspline_surface(tolerance=0.0)
    assert a["rms_error"] == b["rms_error"] and a["segments"] == b["segments"]
    assert np.array_equal(ms.mesh(a["layer_ids"][0]).vertex_matrix(), ms.mesh(b["layer_ids"][0]).vertex_matrix())


@pytest.mark.parametrize("value", [float("nan"), float("inf"), pymeshlab.PureValue(float("nan"))])
def test_pymeshlab_door_refuses_nan_in_the_cli_words(sheet, value, either_door):
    """The check comes before either door runs (the native one would pass NaN on as a missing value)."""
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(sheet)
    with pytest.raises(fairspline.FairsplineError, match=r"parameter 'tolerance' must be a finite number, not ") as e:
        ms.generate_fair_bspline_surface(tolerance=value)
    assert "None" not in str(e.value)
    with pytest.raises(fairspline.FairsplineError, match=r"parameter 'alpha' must be a finite number, not nan"):
        ms.generate_fair_bspline_surface(alpha=float("nan"))
    assert ms.mesh_number() == 1


def test_the_cli_says_the_same_of_nan():
    r = cli("surface", os.devnull, "-o", "x.ply", "--tolerance", "nan")
    assert r.returncode == 2 and "parameter 'tolerance' must be a finite number, not nan" in r.stderr

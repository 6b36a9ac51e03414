# SPDX-License-Identifier: GPL-3.0-or-later
"""The cad parameter through the doors that read the catalogue unchanged: pymeshlab's MeshSet and the MeshLab
bridge (``python -m fairspline.doors.bridge``) write the CAD file too, under the same output policy."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pymeshlab = pytest.importorskip("pymeshlab")
pytest.importorskip("OCP", reason="needs the [cad] extra")
import fairspline.meshlab  # noqa: E402,F401
from fairspline import FairsplineError  # noqa: E402
from fairspline.io import cad  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_pymeshlab_writes_the_step_file(samples, tmp_path):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(samples["sheet"]["ply"])
    out = ms.generate_fair_bspline_surface(tolerance=0.05, cad=str(tmp_path / "s.step"))
    assert out["cad"] == [str(tmp_path / "s.step")] and ms.mesh_number() == 2
    shape = cad.read_cad(tmp_path / "s.step")
    assert len(cad.sub_shapes(shape, "face")) == 1
    # an existing file is refused before any work and the MeshSet is left as it was
    with pytest.raises(FairsplineError, match="already exists"):
        ms.generate_fair_bspline_surface(tolerance=0.05, cad=str(tmp_path / "s.step"))
    assert ms.mesh_number() == 2
    with pytest.raises(FairsplineError, match=r"\.dwg"):
        ms.generate_fair_bspline_surface(tolerance=0.05, cad=str(tmp_path / "s.dwg"))
    assert ms.mesh_number() == 2 and sorted(os.listdir(tmp_path)) == ["s.step"]


def test_bridge_writes_the_3dm_file(samples, tmp_path):
    rhino3dm = pytest.importorskip("rhino3dm")
    params = tmp_path / "params.json"
    params.write_text(json.dumps({"tolerance": 0.05, "cad": str(tmp_path / "s.3dm"), "cad_units": "m"}))
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "plugin"))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "fairspline.doors.bridge",
            "generate_fair_bspline_surface",
            "--input",
            samples["sheet"]["ply"],
            "--output",
            tmp_path / "out.ply",
            "--params",
            params,
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    model = cad.read_cad(tmp_path / "s.3dm")
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Meters
    (srf,) = [o.Geometry for o in model.Objects if isinstance(o.Geometry, rhino3dm.NurbsSurface)]
    assert np.isfinite(srf.PointAt(1.0, 1.0).X)

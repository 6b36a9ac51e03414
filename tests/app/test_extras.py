# SPDX-License-Identifier: GPL-3.0-or-later
"""Heavy dependencies that only one door needs are extras: setup.cfg and app/extras.py agree, the
package runs without them, and a door that needs a missing one says which extra to install before it
does any work.  A missing module is simulated the way Python itself sees one: ``sys.modules[name] =
None`` in a fresh interpreter makes ``import name`` raise ImportError."""

import configparser
import os
import subprocess
import sys

import numpy as np
import pytest

from fairspline.app.extras import EXTRAS, MissingExtraError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HEAVY = ("pyvista", "matplotlib", "trimesh", "tqdm")


def _requirement_names(block):
    import re

    return {
        re.split(r"[<>=!\[ ;]", line.strip(), maxsplit=1)[0].lower()
        for line in block.strip().splitlines()
        if line.strip() and not line.strip().startswith("#")
    }


def test_setup_cfg_extras_are_the_ones_the_code_names():
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, "setup.cfg"))
    required = _requirement_names(cfg["options"]["install_requires"])
    extras = cfg["options.extras_require"]
    for extra, modules in EXTRAS.items():
        assert _requirement_names(extras[extra]) == set(modules), extra
    assert not required & set(HEAVY), "heavy door-only dependencies must not be installed by default"
    with open(os.path.join(ROOT, "scripts", "setup-env")) as fh:  # the README's two commands get them all
        setup_env = fh.read()
    assert setup_env.split("[")[-1].split("]")[0] == "all"  # every extra (the union, checked below)


def _cli(args, block=(), cwd=None):
    code = (
        f"import sys\nfor m in {list(block)!r}:\n    sys.modules[m] = None\n"
        f"from fairspline.doors.cli import main\nsys.exit(main({[str(a) for a in args]!r}))"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def sheet(make_samples, tmp_path_factory):
    d = tmp_path_factory.mktemp("extras")
    s = make_samples.make_sheet(str(d))
    p = make_samples.make_profile(str(d))
    return {"sheet": s["ply"], "profile": p["ply"]}


def test_the_doors_run_without_any_extra(sheet, tmp_path):
    r = _cli(["surface", sheet["sheet"], "-o", tmp_path / "s.ply", "--tolerance", "0.5"], block=HEAVY)
    assert r.returncode == 0, r.stderr
    r = _cli(["curve", sheet["profile"], "-o", tmp_path / "c.ply"], block=HEAVY)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "s.ply").stat().st_size > 0 and (tmp_path / "c.ply").stat().st_size > 0


@pytest.mark.parametrize("filt, module", [("surface", "pyvista"), ("curve", "matplotlib")])
def test_png_without_the_render_extra_is_one_line_before_any_work(sheet, tmp_path, filt, module):
    src = sheet["sheet" if filt == "surface" else "profile"]
    r = _cli(
        [filt, src, "-o", tmp_path / "out.ply", "--png", tmp_path / "out.png", "--report", tmp_path / "out.json"],
        block=[module],
    )
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "pip install fairspline[render]" in lines[0] and module in lines[0], r.stderr
    assert os.listdir(tmp_path) == []  # nothing written: the mesh is not left without its picture


def test_to_trimesh_and_to_pyvista_name_their_extras(monkeypatch):
    import fairspline as fs

    g = np.stack([*np.meshgrid(np.arange(6.0), np.arange(5.0), indexing="ij"), np.zeros((6, 5))], -1)
    surface = fs.interpolate_surface(g).surface
    for module, extra, call in (("trimesh", "trimesh", surface.to_trimesh), ("pyvista", "render", surface.to_pyvista)):
        monkeypatch.setitem(sys.modules, module, None)
        with pytest.raises(MissingExtraError, match=rf"pip install fairspline\[{extra}\]") as e:
            call()
        assert isinstance(e.value, ImportError) and isinstance(e.value, ValueError)


def test_the_all_extra_is_the_union_of_the_others():
    """setup-env, CI and the README install ``fairspline[all]``: it must hold every other extra."""
    import configparser
    import pathlib

    cfg = configparser.ConfigParser()
    cfg.read(pathlib.Path(__file__).resolve().parents[2] / "setup.cfg")
    extras = {k: set(v.split()) for k, v in cfg["options.extras_require"].items()}
    every = extras.pop("all")
    assert every == set().union(*extras.values()), every ^ set().union(*extras.values())

"""``pip install fairspline`` users get the native pymeshlab plugin with one command: a wheel built from
this checkout, installed into a fresh virtual environment (its dependencies from pip's cache or PyPI),
then ``python -m fairspline.meshlab --install``, then pymeshlab runs our filter natively."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from conftest import CACHE, REPO, missing

#: builds a wheel and installs it into a fresh virtual environment: minutes
pytestmark = pytest.mark.slow


def _run(cmd, timeout, **env):
    p = subprocess.run(
        [str(c) for c in cmd],
        check=False,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, **env),
        cwd="/",
    )
    assert p.returncode == 0, f"{cmd}: exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p


def test_one_command_gives_the_native_door(tmp_path):
    src = os.environ.get("MESHLAB_SRC") or str(CACHE / "meshlab-2025.07-d876376" / "src")
    if not os.path.exists(src):
        missing("no MeshLab 2025.07 sources (MESHLAB_SRC, or scripts/install-meshlab-plugin --pymeshlab first)")
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", wheels, REPO], 600)
    (wheel,) = wheels.glob("fairspline-*.whl")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], 300)
    py = venv / "bin" / "python"
    _run([py, "-m", "pip", "install", "-q", wheel], 1200)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FAIRSPLINE_PYTHON", "PYTHONPATH"))}
    p = subprocess.run(
        [str(py), "-m", "fairspline.meshlab", "--install"],
        check=False,
        capture_output=True,
        text=True,
        timeout=1200,
        cwd="/",
        env=dict(env, MESHLAB_SRC=src, FAIRSPLINE_NO_APT="1"),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert "import fairspline.meshlab -> door: native" in p.stderr
    check = (
        "import os, pymeshlab, fairspline.meshlab as fm\n"
        "assert fm.door() == ('native', None), fm.door()\n"
        "assert 'generate_fair_bspline_surface' in pymeshlab.filter_list()\n"
        "ms = pymeshlab.MeshSet()\n"
        "ms.load_new_mesh(os.path.join(os.path.dirname(pymeshlab.__file__), 'tests', 'sample_meshes', "
        "'rangemaps', 'face000.ply'))\n"
        "out = ms.apply_filter('generate_scan_parameter_grid')\n"
        "print(out['grid_strategy'], out['grid_shape'], fm.plugin_path())\n"
    )
    p = subprocess.run(
        [str(py), "-c", check], check=False, capture_output=True, text=True, timeout=600, cwd="/", env=env
    )
    assert p.returncode == 0, p.stderr[-3000:]
    strategy, *_, path = p.stdout.split()
    assert strategy == "camera" and path.startswith(str(venv))

"""Fixtures for the tests of the C++ door: real meshlabserver (Debian's MeshLab 2020.09) under xvfb-run.

Every test here skips cleanly when meshlabserver or xvfb-run is not installed; CI installs them with
``scripts/install-meshlab-plugin``, which also builds and installs the plugin from this checkout.
"""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PLUGIN_PY = REPO / "plugin"
MESHLAB_DIR = REPO / "plugin" / "meshlab"
EXAMPLE_MLX = MESHLAB_DIR / "examples" / "fair_surface.mlx"
PLUGIN_SO = "libfilter_fairspline.so"
if str(PLUGIN_PY) not in sys.path:  # this checkout's package, installed or not
    sys.path.insert(0, str(PLUGIN_PY))


def _load_gen_catalogue():
    spec = importlib.util.spec_from_file_location("gen_catalogue", MESHLAB_DIR / "gen_catalogue.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


gen_catalogue = _load_gen_catalogue()


def catalogue():
    """The catalogue as the plugin's generator sees it (JSON from ``python -m fairspline.app.catalogue``)."""
    env = dict(os.environ, PYTHONPATH=str(PLUGIN_PY) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-m", "fairspline.app.catalogue"], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out)


def plugin_dir():
    """MeshLab's plugin folder (next to libmeshlab-common.so), or None."""
    for d in ("/usr/lib/x86_64-linux-gnu/meshlab/plugins", "/usr/lib/aarch64-linux-gnu/meshlab/plugins",
              "/usr/lib/meshlab/plugins"):
        if os.path.isdir(d):
            return d
    try:
        files = subprocess.run(["dpkg", "-L", "meshlab"], capture_output=True, text=True).stdout.split()
    except OSError:
        return None
    for f in files:
        if f.endswith("/libmeshlab-common.so"):
            return os.path.join(os.path.dirname(f), "plugins")
    return None


@pytest.fixture(scope="session")
def meshlab():
    """Skips unless meshlabserver, xvfb-run and the installed plugin are there."""
    if not shutil.which("meshlabserver"):
        pytest.skip("meshlabserver is not installed (run scripts/install-meshlab-plugin)")
    if not shutil.which("xvfb-run"):
        pytest.skip("xvfb-run is not installed (run scripts/install-meshlab-plugin)")
    d = plugin_dir()
    if not d or not os.path.isfile(os.path.join(d, PLUGIN_SO)):
        pytest.fail(f"meshlabserver is installed but {PLUGIN_SO} is not in MeshLab's plugin folder {d}: "
                    "run scripts/install-meshlab-plugin")
    return d


def bridge_env(**extra):
    """Environment for a run: this checkout's package and this interpreter (numpy, pymeshlab)."""
    env = dict(os.environ)
    env.pop("FAIRSPLINE_BRIDGE_SELFTEST", None)
    env["PYTHONPATH"] = str(PLUGIN_PY) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["FAIRSPLINE_PYTHON"] = sys.executable
    env.update({k: str(v) for k, v in extra.items()})
    return env


def run_meshlabserver(args, timeout=300, **env):
    """``xvfb-run -a meshlabserver ARGS``; returns the CompletedProcess (stdout+stderr in .stdout)."""
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "meshlabserver", *map(str, args)]
    p = subprocess.run(cmd, env=bridge_env(**env), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       timeout=timeout, cwd=str(REPO))
    p.stdout = p.stdout.decode("utf-8", "replace")
    return p


@pytest.fixture(scope="session")
def face000():
    pymeshlab = pytest.importorskip("pymeshlab")
    path = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "rangemaps" / "face000.ply"
    if not path.is_file():
        pytest.skip(f"{path} is not shipped by this pymeshlab")
    return path


@pytest.fixture
def small_mesh(tmp_path):
    """A small grid mesh (ASCII PLY) that any reader takes."""
    n = 12
    verts = [(i, j, 0.1 * ((i - 5) ** 2 + (j - 5) ** 2)) for j in range(n) for i in range(n)]
    faces = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            faces += [(a, a + 1, a + n + 1), (a, a + n + 1, a + n)]
    path = tmp_path / "small.ply"
    with open(path, "w") as fh:
        fh.write(f"ply\nformat ascii 1.0\nelement vertex {len(verts)}\nproperty float x\nproperty float y\n"
                 f"property float z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\n"
                 "end_header\n")
        fh.writelines(f"{x} {y} {z}\n" for x, y, z in verts)
        fh.writelines(f"3 {a} {b} {c}\n" for a, b, c in faces)
    return path


def write_mlx(path, filter_name="generate_fair_bspline_surface", **overrides):
    """A FilterScript with every parameter (catalogue defaults, ``overrides`` as given).

    An override may be a raw string (written as is, e.g. an out-of-range enum index).
    """
    cat = catalogue()
    raw = {k: v for k, v in overrides.items() if isinstance(v, str) and v.startswith("raw:")}
    text = gen_catalogue.filterscript(cat, [filter_name],
                                      {filter_name: {k: v for k, v in overrides.items() if k not in raw}})
    for k, v in raw.items():
        import re

        text = re.sub(rf'(<Param name="{k}" type="\w+" value=")[^"]*"', rf'\g<1>{v[4:]}"', text)
    Path(path).write_text(text)
    return path


def load_ply(path):
    """(vertex count, has colour, has quality, quality array) of a PLY, read with pymeshlab."""
    pymeshlab = pytest.importorskip("pymeshlab")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    m = ms.current_mesh()
    q = m.vertex_scalar_array() if m.has_vertex_scalar() else None
    return m.vertex_number(), m.has_vertex_color(), m.has_vertex_scalar(), q


def assert_clean_failure(p, *needles):
    """meshlabserver failed by itself (exit code, no signal), with our error line in the log."""
    assert p.returncode != 0, p.stdout[-3000:]
    assert p.returncode not in (134, 136, 139) and p.returncode > 0, f"crashed: {p.returncode}\n{p.stdout[-3000:]}"
    assert "Segmentation fault" not in p.stdout and "core dumped" not in p.stdout
    assert "fairspline error:" in p.stdout, p.stdout[-3000:]
    assert "Problem with filter: Fair B-spline Surface from Scan Grid" in p.stdout
    for n in needles:
        assert n in p.stdout, f"{n!r} not in log:\n{p.stdout[-3000:]}"

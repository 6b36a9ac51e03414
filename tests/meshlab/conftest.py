"""Fixtures for the tests of the C++ plugin in its three hosts, all real:

* Debian's MeshLab 2020.09 (``meshlabserver`` and the GUI under Xvfb), plugin installed by
  ``scripts/install-meshlab-plugin``;
* the pymeshlab 2025.7.post1 wheel with the double flavour (``--pymeshlab``);
* MeshLab 2025.07 built from source (the GUI under Xvfb, and ``fairspline-meshlab-run``, a meshlabserver
  that loads plugins through that build's own PluginManager), single flavour (``--build-meshlab DIR``).

A host that is not installed skips its tests, unless ``FAIRSPLINE_REQUIRE_MESHLAB=1`` (CI), where a
missing host is a failure.  Failure paths of the plumbing (a crash, a hang, garbage output, a Python
exception) are reached through :func:`fake_python`: an executable the plugin runs instead of Python
(``FAIRSPLINE_PYTHON``), written by the test.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PLUGIN_PY = REPO / "plugin"
MESHLAB_DIR = REPO / "plugin" / "meshlab"
EXAMPLES = sorted((MESHLAB_DIR / "examples").glob("*.mlx"))
EXAMPLE_MLX = MESHLAB_DIR / "examples" / "fair_surface.mlx"
PLUGIN_SO = "libfilter_fairspline.so"
CACHE = Path(os.environ.get("FAIRSPLINE_CACHE", "/var/cache/fairspline"))
#: the MeshLab 2025.07 build tree .ci/run makes (scripts/install-meshlab-plugin --build-meshlab DIR)
MESHLAB_2025 = Path(os.environ.get("FAIRSPLINE_MESHLAB_2025", CACHE / "meshlab-2025.07-d876376" / "build"))


def _load_gen_catalogue():
    spec = importlib.util.spec_from_file_location("gen_catalogue", MESHLAB_DIR / "gen_catalogue.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


gen_catalogue = _load_gen_catalogue()


def missing(why):
    """Skip, or fail where the hosts are required (CI)."""
    if os.environ.get("FAIRSPLINE_REQUIRE_MESHLAB") == "1":
        pytest.fail(why)
    pytest.skip(why)


def catalogue():
    """The catalogue as the plugin's generator sees it (JSON from ``python -m fairspline.app.catalogue``)."""
    out = subprocess.run(
        [sys.executable, "-m", "fairspline.app.catalogue"], env=bridge_env(), check=True, capture_output=True, text=True
    ).stdout
    return json.loads(out)


def plugin_dir():
    """Debian MeshLab's plugin folder (next to libmeshlab-common.so), or None."""
    for d in (
        "/usr/lib/x86_64-linux-gnu/meshlab/plugins",
        "/usr/lib/aarch64-linux-gnu/meshlab/plugins",
        "/usr/lib/meshlab/plugins",
    ):
        if os.path.isdir(d):
            return d
    return None


@pytest.fixture(scope="session")
def meshlab():
    """Debian's meshlabserver 2020.09 with the plugin installed."""
    if not shutil.which("meshlabserver"):
        missing("meshlabserver is not installed (run scripts/install-meshlab-plugin)")
    if not shutil.which("xvfb-run"):
        missing("xvfb-run is not installed (run scripts/install-meshlab-plugin)")
    d = plugin_dir()
    if not d or not os.path.isfile(os.path.join(d, PLUGIN_SO)):
        pytest.fail(
            f"meshlabserver is installed but {PLUGIN_SO} is not in MeshLab's plugin folder {d}: "
            "run scripts/install-meshlab-plugin"
        )
    return d


def bridge_env(**extra):
    """Environment for a run: this checkout's package and this interpreter (numpy, pymeshlab)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(PLUGIN_PY) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["FAIRSPLINE_PYTHON"] = sys.executable
    env["FAIRSPLINE_PYTHONPATH"] = str(PLUGIN_PY)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def run_meshlabserver(args, timeout=300, **env):
    """``xvfb-run -a meshlabserver ARGS``; returns the CompletedProcess (stdout+stderr in .stdout)."""
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "meshlabserver", *map(str, args)]
    p = subprocess.run(
        cmd,
        check=False,
        env=bridge_env(**env),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        timeout=timeout,
        cwd=str(REPO),
    )
    p.stdout = p.stdout.decode("utf-8", "replace")
    return p


FAKE = '''\
#!{python}
"""A stand-in for the interpreter the MeshLab plugin runs: it behaves as {mode!r} (tests/meshlab/conftest.py)."""
import json, os, signal, sys, time
args = sys.argv[1:]
def arg(name):
    return args[args.index(name) + 1]
with open({pidfile!r}, "w") as fh:
    fh.write(str(os.getpid()))
mode = {mode!r}
if mode == "crash":
    sys.stdout.flush()
    os.kill(os.getpid(), signal.SIGSEGV)
if mode == "hang":
    print("PROGRESS 10 pretending to fit", flush=True)
    while True:
        time.sleep(3600)
if mode == "raise":
    raise RuntimeError("a Python error inside the engine")
if mode == "garbage":
    with open(arg("--output"), "wb") as fh:
        head = b"ply\\nformat binary_little_endian 1.0\\nelement vertex 1000\\nproperty float x\\nend_header\\n"
        fh.write(head + os.urandom(64))
    with open(arg("--report"), "w") as fh:
        fh.write('{{"layers": [{{"name": "garbage", "file": "output.ply", "vert')
    print("garbage written", flush=True)
if mode == "garbage_ply":
    with open(arg("--output"), "wb") as fh:
        fh.write(b"this is not a PLY file\\n" + os.urandom(256))
    with open(arg("--report"), "w") as fh:
        json.dump({{"layers": [{{"name": "garbage", "file": "output.ply", "vertices": 1000}}], "measures": {{}}}}, fh)
'''


@pytest.fixture
def fake_python(tmp_path):
    """``fake_python(mode)`` -> (path of an executable to give as FAIRSPLINE_PYTHON, path of its pid file).

    Modes: ``crash`` (SIGSEGV), ``hang`` (one progress line, then sleeps), ``raise`` (a Python traceback,
    exit 1, no ERROR line), ``garbage`` (a truncated report, exit 0), ``garbage_ply`` (a valid report
    naming a file that is not a PLY).
    """

    def make(mode):
        pidfile = tmp_path / f"fake-{mode}.pid"
        path = tmp_path / f"fake-python-{mode}"
        path.write_text(FAKE.format(python=sys.executable, mode=mode, pidfile=str(pidfile)))
        path.chmod(0o755)
        return path, pidfile

    return make


def process_gone(pidfile, timeout=10.0):
    """True once the process whose pid ``pidfile`` holds no longer exists (zombies count as gone)."""
    import time

    pid = int(Path(pidfile).read_text())
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
        except FileNotFoundError:
            return True
        if state == "Z":
            return True
        time.sleep(0.1)
    return False


@pytest.fixture(scope="session")
def face000():
    pymeshlab = pytest.importorskip("pymeshlab")
    path = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "rangemaps" / "face000.ply"
    if not path.is_file():
        pytest.skip(f"{path} is not shipped by this pymeshlab")
    return path


@pytest.fixture(scope="session")
def cli_face000(face000, tmp_path_factory):
    """The CLI's fair surface of face000 at tolerance 0.5 (the reference every door must give)."""
    out = tmp_path_factory.mktemp("cli") / "fair.ply"
    p = subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", "surface", str(face000), "-o", str(out), "--tolerance", "0.5"],
        check=False,
        env=bridge_env(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr
    return out


def read_mesh(path):
    """A mesh file read with pymeshlab (its current mesh; the MeshSet is kept alive with it)."""
    pymeshlab = pytest.importorskip("pymeshlab")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    read_mesh.keep = ms
    return ms.current_mesh()


def mesh_arrays(path):
    """(vertices float64, faces int) of a mesh file, read with pymeshlab."""
    m = read_mesh(path)
    return m.vertex_matrix().copy(), m.face_matrix().copy()


def script_filter(mlx):
    """The MeshLab name of the (first) filter a FilterScript applies."""
    import xml.etree.ElementTree as ET

    return ET.parse(mlx).getroot().find("filter").get("name")


HOLE_FILLER = "Close Holes with Fair B-spline Patches"


@pytest.fixture(scope="session")
def holed_bunny(make_samples, bunny_path, tmp_path_factory):
    """pymeshlab's bunny with four holes cut out (sample_scans/make_samples.py): input for the hole filler."""
    return make_samples.make_holed_bunny(str(tmp_path_factory.mktemp("holes")), bunny_path, seed=1)


@pytest.fixture
def example_input(face000, holed_bunny):
    """``example_input(mlx)`` -> (the mesh an example FilterScript is meant for, what its layer must show):
    the hole filler closes holes in a mesh, the scan filters take face000."""

    def pick(mlx):
        if script_filter(mlx) == HOLE_FILLER:
            return Path(holed_bunny["path"]), "closed"
        return face000, "coloured"

    return pick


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
        fh.write(
            f"ply\nformat ascii 1.0\nelement vertex {len(verts)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\n"
            "end_header\n"
        )
        fh.writelines(f"{x} {y} {z}\n" for x, y, z in verts)
        fh.writelines(f"3 {a} {b} {c}\n" for a, b, c in faces)
    return path


def write_mlx(path, filter_name="generate_fair_bspline_surface", **overrides):
    """A FilterScript with every parameter (catalogue defaults, ``overrides`` as given).

    An override may be a raw string (written as is, e.g. an out-of-range enum index).
    """
    cat = catalogue()
    raw = {k: v for k, v in overrides.items() if isinstance(v, str) and v.startswith("raw:")}
    text = gen_catalogue.filterscript(
        cat, [filter_name], {filter_name: {k: v for k, v in overrides.items() if k not in raw}}
    )
    for k, v in raw.items():
        text = re.sub(rf'(<Param name="{k}" type="\w+" value=")[^"]*"', rf'\g<1>{v[4:]}"', text)
    Path(path).write_text(text)
    return path


def load_ply(path):
    """(vertex count, has colour, has quality, quality array) of a PLY, read with pymeshlab."""
    m = read_mesh(path)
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


# --- MeshLab 2025.07 (built from source) ----------------------------------------------------------


@pytest.fixture(scope="session")
def meshlab2025():
    """The MeshLab 2025.07 build tree with the single flavour and fairspline-meshlab-run installed."""
    distrib = MESHLAB_2025 / "src" / "distrib"
    need = [
        distrib / "meshlab",
        distrib / "plugins" / PLUGIN_SO,
        distrib / "plugins" / "libio_base.so",
        distrib / "fairspline-meshlab-run",
    ]
    absent = [str(p) for p in need if not p.exists()]
    if absent:
        missing(
            f"MeshLab 2025.07 is not built with the plugin ({', '.join(absent)} missing): run "
            f"scripts/install-meshlab-plugin --build-meshlab {MESHLAB_2025}"
        )
    return distrib


def run_host(distrib, args, timeout=900, **env):
    """``fairspline-meshlab-run --plugins <distrib>/plugins ARGS`` -> (returncode, summary dict, stderr)."""
    cmd = [str(distrib / "fairspline-meshlab-run"), "--plugins", str(distrib / "plugins"), *map(str, args)]
    p = subprocess.run(cmd, check=False, env=bridge_env(**env), capture_output=True, text=True, timeout=timeout)
    try:
        summary = json.loads(p.stdout)
    except ValueError:
        summary = None
    assert summary is not None or p.returncode == 2, f"no JSON summary (exit {p.returncode}):\n{p.stderr[-3000:]}"
    return p.returncode, summary, p.stderr

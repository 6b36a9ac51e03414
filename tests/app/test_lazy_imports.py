# SPDX-License-Identifier: GPL-3.0-or-later
"""Start-up loads what it uses: ``import fairspline`` and ``fairspline --help`` do not import scipy's
sparse, ndimage or spatial packages, numpy.f2py, pymeshlab or pyvista, and the command line's parser
and help import no numpy at all (checked in a fresh interpreter's ``sys.modules``, not by timing),
while the public API is still reached from ``import fairspline``."""

import json
import subprocess
import sys

import pytest

HEAVY = ("scipy.sparse", "scipy.ndimage", "scipy.spatial", "numpy.f2py", "pymeshlab", "pyvista")

_PROBE = """
import contextlib, io, json, sys
{body}
heavy = {heavy!r}
print(json.dumps(sorted(m for m in sys.modules if m in heavy or m.startswith(tuple(h + "." for h in heavy)))))
"""

_HELP = """
from fairspline.doors import cli
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        cli.main({argv!r})
    except SystemExit as exc:
        assert exc.code == 0, exc.code
assert out.getvalue().startswith(("usage", "fairspline ")), out.getvalue()[:200]
"""


def _loaded(body, heavy=HEAVY):
    code = _PROBE.format(body=body, heavy=heavy)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_import_fairspline_loads_none_of_the_heavy_packages():
    assert _loaded("import fairspline") == []


@pytest.mark.parametrize("argv", [["--help"], ["surface", "--help"], ["fill", "--help"], ["--version"]])
def test_cli_help_loads_none_of_the_heavy_packages(argv):
    assert _loaded(_HELP.format(argv=argv)) == []


HELP_ARGV = [["--help"], ["surface", "--help"], ["curve", "--help"], ["fill", "--help"], ["batch", "--help"]]


@pytest.mark.parametrize("argv", [*HELP_ARGV, ["--version"]])
def test_cli_help_loads_no_numpy(argv):
    """The parser's choice lists are the catalogue's written names, not the registries (which import numpy)."""
    assert _loaded(_HELP.format(argv=argv), heavy=("numpy", "scipy")) == []


def test_the_probe_sees_numpy():
    """The numpy check can fail: reading a scan's format registry loads numpy."""
    assert "numpy" in _loaded("import fairspline.io", heavy=("numpy",))


def test_the_probe_sees_a_heavy_import():
    """The check can fail: a fit does load scipy.sparse."""
    fit = "import fairspline; fairspline.interpolate_curve([[0, 0], [1, 1], [2, 0], [3, 1]])"
    assert "scipy.sparse" in _loaded(fit)


def test_public_api_from_the_package():
    code = (
        "import fairspline as fs\n"
        "missing = [n for n in fs.__all__ if not hasattr(fs, n)]\n"
        "assert not missing, missing\n"
        "assert set(fs.__all__) <= set(dir(fs))\n"
        "fit = fs.interpolate_curve([[0, 0], [2, 0.5], [3, 6.5], [4, 7.6]])\n"
        "assert abs(fit.curve(fit.parameters) - [[0, 0], [2, 0.5], [3, 6.5], [4, 7.6]]).max() < 1e-9\n"
        "from fairspline import UniformBSplineSurface, read_scan, bspline\n"
        "assert bspline.UniformBSplineSurface is UniformBSplineSurface\n"
        "try:\n    fs.no_such_name\nexcept AttributeError:\n    pass\n"
        "else:\n    raise SystemExit('no AttributeError')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_the_one_thread_blas_limit_reaches_scipys_blas():
    """scipy loads on a fit's first need, so the job runner loads it before limiting BLAS to one thread
    (threadpoolctl limits only the libraries already loaded): every BLAS the fits use is limited."""
    code = (
        "import json\nfrom threadpoolctl import threadpool_info\nfrom fairspline.app import jobs\n"
        "blas = lambda: {i['filepath']: i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'}\n"
        "with jobs._one_blas_thread():\n    inside = blas()\n"
        "import scipy.linalg, scipy.sparse.linalg\n"
        "print(json.dumps([inside, sorted(blas())]))\n"
    )
    import os

    from fairspline.app.jobs import ONE_THREAD_ENV

    # without the variables the command line sets (an in-process cli.main earlier in the session sets them)
    env = {k: v for k, v in os.environ.items() if k not in ONE_THREAD_ENV}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    inside, every = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(every) <= set(inside), (every, inside)
    assert all(n == 1 for n in inside.values()), inside


def test_blas_told_by_the_environment_needs_no_scipy_up_front():
    """With every BLAS family told to start on one thread (as the command line does), the job runner does
    not load scipy to limit it, and a scipy loaded later inside the job still runs its BLAS on one thread;
    without the variables it loads scipy first (the test above)."""
    import os

    from fairspline.app.jobs import ONE_THREAD_ENV

    code = (
        "import json, sys\nfrom threadpoolctl import threadpool_info\nfrom fairspline.app import jobs\n"
        "import numpy\n"
        "with jobs._one_blas_thread():\n    before = 'scipy' in sys.modules\n"
        "    import scipy.linalg\n"
        "    inside = {i['filepath']: i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'}\n"
        "print(json.dumps([before, inside]))\n"
    )
    env = dict(os.environ, **{v: "1" for v in ONE_THREAD_ENV})
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    before, inside = json.loads(r.stdout.strip().splitlines()[-1])
    assert before is False
    assert any("scipy" in path for path in inside) and all(n == 1 for n in inside.values()), inside


def test_fill_of_holes_without_new_vertices_loads_no_scipy(tmp_path, fill_in_fresh_process):
    """A fill whose holes need no solve (two triangles cut from a cube's surface: each closed by its rim
    alone) runs without loading scipy at all, through the command line."""
    import numpy as np

    from fairspline.io import write_mesh

    # a cube's surface, 2 triangles a side, with two faces removed (two triangular holes)
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    F = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    src = write_mesh(str(tmp_path / "cube.ply"), V, np.delete(F, [0, 7], axis=0))
    out = tmp_path / "closed.ply"
    rc, mods, r = fill_in_fresh_process(src, out, "--max-hole-size", "0")
    assert r.returncode == 0, r.stderr
    assert rc in ("0", "None") and mods == "[]", r.stdout
    from fairspline.io import read_scan

    closed = read_scan(str(out))
    assert len(closed["faces"]) == len(F) and np.array_equal(closed["vertices"], V)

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
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    inside, every = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(every) <= set(inside), (every, inside)
    assert all(n == 1 for n in inside.values()), inside

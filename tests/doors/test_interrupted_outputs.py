# SPDX-License-Identifier: GPL-3.0-or-later
"""Ctrl-C while the CLI writes: the mesh, spline, PNG and report appear all together or not at all.

The interrupt is a real SIGINT at a chosen moment of the real command: a ``sitecustomize`` on the
CLI's PYTHONPATH (nothing in fairspline) installs an audit hook that sends the process SIGINT once,
either when the spline file is opened for writing (mid-write) or when the first output is renamed
into place (mid-commit).
"""

import json
import os
import signal
import subprocess
import sys

import pytest

from fairspline import io

NAMES = ("fair.ply", "fair.npz", "fair.png", "fair.json")

INTERRUPTER = """# written by tests/doors/test_interrupted_outputs.py
import os, signal, sys

_when = os.environ.get("INTERRUPT_AT")
_done = []


def _interrupt(event, args):
    if _done:
        return
    if _when == "spline-write" and event == "open" and isinstance(args[1], str) and "w" in args[1] \\
            and str(args[0]).endswith(".npz"):
        _done.append(1)
        os.kill(os.getpid(), signal.SIGINT)
    elif _when == "commit" and event == "os.rename" and os.path.basename(str(args[1])) == "fair.ply":
        _done.append(1)
        os.kill(os.getpid(), signal.SIGINT)


sys.addaudithook(_interrupt)
"""


@pytest.fixture(scope="module")
def interrupter(tmp_path_factory):
    d = tmp_path_factory.mktemp("interrupter")
    (d / "sitecustomize.py").write_text(INTERRUPTER)
    return str(d)


@pytest.fixture(scope="module")
def scan(make_samples, tmp_path_factory):
    return make_samples.make_sheet(str(tmp_path_factory.mktemp("interrupt_scan")), nu=24, nv=16)["ply"]


def run(folder, scan, *extra, interrupt=None, sitedir=None):
    env = dict(os.environ)
    if sitedir:  # its sitecustomize interrupts the CLI (fairspline itself is installed)
        env["PYTHONPATH"] = sitedir
    if interrupt:
        env["INTERRUPT_AT"] = interrupt
    args = [
        "surface",
        scan,
        "-o",
        folder / "fair.ply",
        "--spline",
        folder / "fair.npz",
        "--png",
        folder / "fair.png",
        "--report",
        folder / "fair.json",
        "--tolerance",
        "0.05",
        *extra,
    ]
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def contents(folder):
    return {n: (folder / n).read_bytes() for n in NAMES if (folder / n).exists()}


def consistent(folder):
    """The four files belong to one run: the report describes the mesh and the spline beside it."""
    rep = json.loads((folder / "fair.json").read_text())
    mesh = io.read_scan(folder / "fair.ply")
    assert rep["layers"][0]["vertices"] == len(mesh["vertices"]) and rep["layers"][0]["faces"] == len(mesh["faces"])
    assert list(io.load_spline(folder / "fair.npz").segments) == rep["measures"]["segments"]
    assert (folder / "fair.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return rep


def no_temporaries(folder):
    left = [f for f in os.listdir(folder) if ".tmp." in f]
    assert left == [], left


def test_ctrl_c_while_writing_leaves_none_of_the_outputs(tmp_path, scan, interrupter):
    r = run(tmp_path, scan, interrupt="spline-write", sitedir=interrupter)
    assert r.returncode == 130, r.stderr
    assert "interrupted" in r.stderr and "Traceback" not in r.stderr
    assert contents(tmp_path) == {}
    no_temporaries(tmp_path)


def test_ctrl_c_while_replacing_old_outputs_keeps_them_all(tmp_path, scan, interrupter):
    assert run(tmp_path, scan).returncode == 0
    consistent(tmp_path)
    before = contents(tmp_path)
    assert len(before) == 4
    r = run(tmp_path, scan, "--overwrite", "--curvature", "gaussian", interrupt="spline-write", sitedir=interrupter)
    assert r.returncode == 130, r.stderr
    assert contents(tmp_path) == before  # the old set, untouched
    no_temporaries(tmp_path)


def test_ctrl_c_during_the_renames_is_held_until_all_are_in_place(tmp_path, scan, interrupter):
    assert run(tmp_path, scan).returncode == 0
    before = contents(tmp_path)
    r = run(tmp_path, scan, "--overwrite", "--curvature", "gaussian", interrupt="commit", sitedir=interrupter)
    assert r.returncode == 130 and "interrupted" in r.stderr, r.stderr
    after = contents(tmp_path)
    assert len(after) == 4 and all(after[n] != before[n] for n in ("fair.ply", "fair.json"))  # the new set
    assert consistent(tmp_path)["measures"]["curvature"] == "gaussian"
    no_temporaries(tmp_path)


def test_the_interrupter_really_interrupts(tmp_path, scan, interrupter):
    """The hook fires in a plain Python process too: SIGINT ends it with KeyboardInterrupt."""
    code = "import os\nopen(os.path.join(%r, 'x.npz'), 'wb').close()\nprint('not reached')" % str(tmp_path)
    env = dict(os.environ, PYTHONPATH=interrupter, INTERRUPT_AT="spline-write")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "KeyboardInterrupt" in r.stderr and "not reached" not in r.stdout
    assert r.returncode == -signal.SIGINT or "KeyboardInterrupt" in r.stderr

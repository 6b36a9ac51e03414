# SPDX-License-Identifier: GPL-3.0-or-later
"""Every command on damaged files: a short seeded campaign of scripts/fuzz (mutations of small seeds of
every scan format through ``surface``, ``curve``, ``fill`` and ``grid``), the regression files of
every case that ever failed (tests/data/fuzz/), and the pymeshlab door on the crafted files.

Each case must exit 0 (or 3 from fill: some holes left open, said in one line) with an output that
loads, or exit 2 with one line and nothing written; never a signal, exit 1, a timeout or a changed
input (the script checks each and counts).  The long campaign is ``scripts/fuzz`` (docs/GUIDE.md,
"Untrusted files": its command and counts).
"""

import glob
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fairspline import io

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "fuzz")
FUZZ = os.path.join(ROOT, "tests", "data", "fuzz")


def _fuzz(*args, timeout=240):
    r = subprocess.run([sys.executable, SCRIPT, "--json", *args], capture_output=True, text=True, timeout=timeout)
    assert r.stdout.strip(), f"scripts/fuzz printed nothing (rc {r.returncode}): {r.stderr[-800:]}"
    counts = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == (1 if counts["BAD"] else 0)
    return counts


def test_seeded_campaign_of_every_format_and_command():
    c = _fuzz("--cases", "168", "--seed", "0", "--face000", "0")
    assert c["bad"] == [] and c["BAD"] == 0
    assert c["cases"] == 168 and c["ok"] + c["refused"] == 168
    assert len(c["by_seed"]) >= 14 and set(c["by_command"]) == {"surface", "curve", "fill", "grid"}
    assert c["ok"] >= 10 and c["refused"] >= 10  # the mutations leave some files usable, and break others


def test_every_case_that_ever_failed_stays_fixed():
    files = sorted(glob.glob(os.path.join(FUZZ, "*")))
    assert len(files) >= 8
    c = _fuzz("--files", *files)
    assert c["bad"] == [] and c["cases"] == 8 * len(files)  # each command, to .ply and .stl


def test_pymeshlab_door_refuses_crafted_files_without_a_signal(tmp_path):
    """Through the pymeshlab door: the crafted files loaded into a MeshSet by our readers
    (``fairspline.meshlab.load_scan``) are one clean error each and leave the MeshSet as it was; a good
    scan loads beside them and our filters run on it.  In a subprocess, so that a crash is a signal."""
    pytest.importorskip("pymeshlab")
    crafted = sorted(glob.glob(os.path.join(FUZZ, "off_*.off")))
    assert crafted
    code = (
        "import json, sys, warnings\n"
        "import numpy as np, pymeshlab\n"
        "warnings.simplefilter('ignore')\n"
        "import fairspline.meshlab as fm\n"
        "from fairspline import io\n"
        "ms = pymeshlab.MeshSet()\n"
        "errors = []\n"
        "for p in sys.argv[2:]:\n"
        "    try:\n"
        "        fm.load_scan(ms, p)\n"
        "    except fm.FairsplineMeshLabError as e:\n"
        "        assert isinstance(e, pymeshlab.PyMeshLabException)\n"
        "        errors.append(str(e))\n"
        "assert ms.mesh_number() == 0\n"
        "fm.load_scan(ms, sys.argv[1])\n"
        "s = io.read_scan(sys.argv[1])\n"
        "assert np.array_equal(ms.current_mesh().vertex_matrix(), s['vertices'])\n"
        "assert np.array_equal(ms.current_mesh().face_matrix(), s['faces'])\n"
        "out = ms.generate_fair_bspline_surface(tolerance=0.05)\n"
        "print(json.dumps({'errors': errors, 'layers': ms.mesh_number(), 'segments': out['segments']}))\n"
    )
    i, j = np.meshgrid(np.arange(14.0), np.arange(12.0), indexing="ij")
    v = np.c_[i.ravel(), j.ravel(), 0.2 * np.sin(i.ravel() / 2) * np.cos(j.ravel() / 3)]
    k = np.array([a * 12 + b for a in range(13) for b in range(11)])
    f = np.r_[np.c_[k, k + 12, k + 1], np.c_[k + 1, k + 12, k + 13]]
    good = io.write_mesh(tmp_path / "sheet.obj", v, f)
    r = subprocess.run([sys.executable, "-c", code, good, *crafted], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"rc {r.returncode} (negative: a signal): {r.stderr[-800:]}"
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(out["errors"]) == len(crafted)
    for p, e in zip(crafted, out["errors"]):
        assert e.startswith(p + ": ") and "\n" not in e
    assert out["layers"] == 2 and len(out["segments"]) == 2

# SPDX-License-Identifier: GPL-3.0-or-later
"""The MeshLab bridge's Python side on the job runner: the protocol lines the C++ plugin reads
(PROGRESS forward to one 'done', notices as their own lines), the report it parses, and the input
left as it was.  (The C++ plumbing itself: tests/meshlab.)"""

import json
import os
import subprocess
import sys

import numpy as np

from fairspline import io


def bridge(*args):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.bridge", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_progress_notices_and_report(tmp_path):
    t = np.linspace(0, 3, 30)
    v = np.c_[t, np.sin(t), 0 * t]
    v = np.insert(v, 10, v[10], axis=0)  # a repeated point: a FairsplineWarning
    src = io.write_mesh(tmp_path / "in.ply", v, None, edges=np.c_[np.arange(len(v) - 1), np.arange(1, len(v))])
    before = open(src, "rb").read()
    r = bridge("generate_fair_bspline_curve", "--input", src, "--output", tmp_path / "out.ply")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # no Python warning prints: ERROR lines only, and there is none
    lines = r.stdout.splitlines()
    progress = [ln for ln in lines if ln.startswith("PROGRESS ")]
    assert all(ln.startswith(("PROGRESS ", "notice: ")) for ln in lines), lines
    percents = [int(ln.split()[1]) for ln in progress]
    assert percents == sorted(percents) and percents[0] == 0 and percents[-1] == 100
    assert [ln.split(" ", 2)[2] for ln in progress].count("done") == 1 and progress[-1] == "PROGRESS 100 done"
    assert [ln for ln in lines if ln.startswith("notice: ")] == [
        "notice: dropped 1 repeated consecutive point(s) (first at index 11)"
    ]
    rep = json.loads((tmp_path / "out.json").read_text())
    assert rep["filter"] == "generate_fair_bspline_curve" and rep["notices"] == [lines[-1][len("notice: ") :]]
    assert rep["layers"] == [
        {
            "name": "fair_bspline_curve",
            "file": "out.ply",
            "vertices": len(io.read_scan(tmp_path / "out.ply")["vertices"]),
            "faces": 0,
            "edges": len(io.read_scan(tmp_path / "out.ply")["edges"]),
        }
    ]
    assert set(rep["measures"]) >= {"rms_error", "segments", "inserted"}
    assert open(src, "rb").read() == before


def test_bad_input_is_one_error_line_and_no_output(tmp_path):
    r = bridge("generate_fair_bspline_surface", "--input", tmp_path, "--output", tmp_path / "out.ply")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"ERROR {tmp_path}: is a folder, not a scan file; give a scan file inside it"
    ]
    assert sorted(os.listdir(tmp_path)) == []

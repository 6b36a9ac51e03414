# SPDX-License-Identifier: GPL-3.0-or-later
"""The file doors share one job runner, so they write the same bytes: the CLI, the MeshLab bridge's
Python side and the batch runner's local pool, for the same scan and parameters (the layer files too).
Batch on Dask against the local pool: tests/doors/test_batch.py; every door on face000, the pymeshlab
door included: the door-equality test.
"""

import json
import os
import subprocess
import sys

import pytest

from fairspline.app import catalogue as filters
from fairspline.doors import batch

PARAMS = {"tolerance": 0.3, "inserted_layer": True, "curvature": "gaussian", "alpha": 0.05}


def _run(module, *args):
    env = dict(os.environ)
    r = subprocess.run(
        [sys.executable, "-m", module, *map(str, args)], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    return r


@pytest.mark.parametrize("which", ["rangemap", "sheet"])
def test_cli_bridge_and_batch_write_the_same_bytes(samples, tmp_path, which):
    src = samples[which]["ply"] if which == "sheet" else samples[which]["path"]
    flags = []
    for k, v in PARAMS.items():
        flags += [f"--{k.replace('_', '-')}"] if v is True else [f"--{k.replace('_', '-')}", v]
    (tmp_path / "cli").mkdir()
    _run("fairspline.doors.cli", "-q", "surface", src, "-o", tmp_path / "cli" / "scan.ply", *flags)
    (tmp_path / "bridge").mkdir()
    (tmp_path / "params.json").write_text(json.dumps(PARAMS))
    _run(
        "fairspline.doors.bridge",
        filters.SURFACE.name,
        "--input",
        src,
        "--output",
        tmp_path / "bridge" / "scan.ply",
        "--params",
        tmp_path / "params.json",
    )
    bridge_report = json.loads((tmp_path / "bridge" / "scan.json").read_text())
    recs = batch.run([src], tmp_path / "batch", params=PARAMS, workers=1, progress=False)
    assert recs[0]["status"] == "ok", recs[0]["error"]
    os.rename(recs[0]["output"], tmp_path / "batch" / "scan.ply")  # batch names by the input's stem
    stem = os.path.splitext(os.path.basename(src))[0]
    os.rename(tmp_path / "batch" / f"{stem}_inserted_points.ply", tmp_path / "batch" / "scan_inserted_points.ply")

    files = [layer["file"] for layer in bridge_report["layers"]]
    assert files == ["scan.ply", "scan_inserted_points.ply"]  # one naming rule for every door
    for f in files:
        got = {door: (tmp_path / door / f).read_bytes() for door in ("cli", "bridge", "batch")}
        assert got["cli"] == got["bridge"] == got["batch"], f
        assert len(got["cli"]) > 1000

# SPDX-License-Identifier: GPL-3.0-or-later
"""The wheel carries the MeshLab plugin's sources (setup.cfg's ``[options.data_files]``) for ``python -m
fairspline.meshlab --install``: every file git tracks under plugin/meshlab is listed, each in the folder of
its own path under ``share/fairspline/src``, and nothing listed is missing (a source added to the plugin
and not listed there broke that command's cmake step)."""

import configparser
import os
import shutil
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PREFIX = "share/fairspline/src"


def _data_files():
    """{installed path relative to the prefix: source path} from setup.cfg."""
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, "setup.cfg"))
    out = {}
    for target, block in cfg["options.data_files"].items():
        for src in block.split():
            out[os.path.join(target, os.path.basename(src))] = src
    return out


def test_every_tracked_plugin_file_is_in_the_wheel():
    if not shutil.which("git") or not os.path.exists(os.path.join(ROOT, ".git")):
        pytest.skip("not a git checkout")
    tracked = subprocess.run(
        ["git", "ls-files", "plugin/meshlab", "scripts/install-meshlab-plugin"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert "plugin/meshlab/CMakeLists.txt" in tracked
    listed = _data_files()
    missing = [f for f in tracked if os.path.join(PREFIX, os.path.dirname(f), os.path.basename(f)) not in listed]
    assert not missing, f"add these to setup.cfg's [options.data_files]: {missing}"
    for installed, src in listed.items():
        assert installed == os.path.join(PREFIX, src), (installed, src)  # the sources keep their layout
        assert os.path.isfile(os.path.join(ROOT, src)), src

"""``import fairspline.meshlab`` adds the catalogue's filters to ``pymeshlab`` (see
:mod:`fairspline.doors.pymeshlab`): through the native plugin when it is installed for this pymeshlab,
else through the Python door, with one warning saying why.

``python -m fairspline.meshlab --install`` builds the native plugin for this environment's pymeshlab
wheel and installs it where this import finds it; ``--status`` says which door is in use.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from .doors.pymeshlab import (
    FairsplineMeshLabError,
    apply,
    door,
    install,
    layer_to_mesh,
    load_scan,
    plugin_install_dir,
    plugin_path,
    scan_from_mesh,
)

__all__ = [
    "FairsplineMeshLabError",
    "apply",
    "door",
    "install",
    "layer_to_mesh",
    "load_scan",
    "main",
    "plugin_install_dir",
    "plugin_path",
    "plugin_sources",
    "scan_from_mesh",
]


def plugin_sources():
    """The folder holding ``scripts/install-meshlab-plugin`` and ``plugin/meshlab`` (the C++ sources):
    this checkout, or the copy a ``pip install`` puts under ``<prefix>/share/fairspline/src``.

    Returns
    -------
    pathlib.Path or None
    """
    here = Path(__file__).resolve()
    candidates = [
        here.parents[2],  # a checkout: <repo>/plugin/fairspline/meshlab.py
        Path(sys.prefix) / "share" / "fairspline" / "src",
        here.parents[4] / "share" / "fairspline" / "src",
    ]  # <prefix>/lib/pythonX.Y/site-packages/...
    for c in candidates:
        if (c / "scripts" / "install-meshlab-plugin").is_file() and (c / "plugin/meshlab/CMakeLists.txt").is_file():
            return c
    return None


def main(argv=None):
    """``python -m fairspline.meshlab [--install | --status]``.

    Parameters
    ----------
    argv : list of str, optional

    Returns
    -------
    int
        The exit code.
    """
    ap = argparse.ArgumentParser(prog="python -m fairspline.meshlab", description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument(
        "--install",
        action="store_true",
        help="build the native plugin for this environment's pymeshlab and install it (needs a C++ "
        "compiler, CMake, Qt 5 and Eigen headers; MESHLAB_SRC or a network for MeshLab's sources)",
    )
    g.add_argument("--status", action="store_true", help="say which door `import fairspline.meshlab` uses")
    args = ap.parse_args(argv)
    if args.install:
        src = plugin_sources()
        if src is None:
            print("fairspline.meshlab: the plugin's sources are not installed with this fairspline", file=sys.stderr)
            return 2
        env = dict(os.environ, FAIRSPLINE_PYTHON=sys.executable)
        return subprocess.call(["bash", str(src / "scripts" / "install-meshlab-plugin"), "--pymeshlab"], env=env)
    used = install()
    _, reason = door()
    print(f"door: {used}" + (f" ({plugin_path()})" if used == "native" else f" ({reason})" if reason else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
else:
    DOOR = install()

"""Where the real sample scans are: pymeshlab ships them in its package, so we reach them there."""

from __future__ import annotations

import os

from ..core.errors import FairsplineError

__all__ = ["pymeshlab_sample", "face000_path"]


def pymeshlab_sample(relpath):
    """Path of a file under the installed pymeshlab's ``tests/sample_meshes`` folder (reached there,
    never copied into this repository).

    Parameters
    ----------
    relpath : str
        E.g. ``"bunny.obj"`` or ``"rangemaps/face000.ply"``.

    Returns
    -------
    str
    """
    try:
        import pymeshlab
    except ImportError:
        raise FairsplineError("pymeshlab is not installed; pip install pymeshlab to reach its sample scans") from None
    path = os.path.join(os.path.dirname(pymeshlab.__file__), "tests", "sample_meshes", relpath)
    if not os.path.exists(path):
        raise FairsplineError(f"{path}: this pymeshlab does not ship {relpath}; give a scan file instead")
    return path


def face000_path():
    """The real range scan of a head (85,849 vertices on a camera lattice) that pymeshlab ships.

    Returns
    -------
    str
        The path of ``face000.ply``.
    """
    return pymeshlab_sample(os.path.join("rangemaps", "face000.ply"))

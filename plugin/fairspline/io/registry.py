# SPDX-License-Identifier: GPL-3.0-or-later
"""The registry of readers and writers, one module per format family.  Reading scans and writing meshes:
numpy arrays in and out, every user error a FairsplineError.

:func:`read_scan` returns a dict::

    vertices  (n, 3) float64   NaN rows for missing samples of organised inputs (PTX, height fields,
                               organised PLY point clouds)
    faces     (k, 3) int64 or None      edges (e, 2) int64 or None
    camera    dict or None     PLY ``camera`` element (VCG/MeshLab range maps): position (3,),
                               rotation (3, 3) rows = camera x, y, z axes, focal, pixel_size (2,),
                               center (2,), viewport (2,), distortion (4,)
    shape     (a, b) or None   organised scans: ``vertices.reshape(a, b, 3)`` is the grid
                               (PTX: a = columns, b = rows of the header, as PTX stores columns;
                               PLY: rows and columns from ``obj_info num_rows/num_cols`` or PCL's
                               focal-less camera viewport, when they account for every vertex)
    heightfield dict or None   height fields: z (ny, nx), spacing (sx, sy), origin (x0, y0), nodata
    valid     (n,) bool        measured vertices
    path, format

Formats: PLY (ASCII and binary, parsed here with numpy so that the header counts are checked, the
camera element is read and edge elements kept; polygons are fan-triangulated), OBJ, OFF and STL
(ASCII and binary; parsed here, every count and index checked, so that no file reaches a native
loader unchecked), PTX (parsed here: the header's columns and
rows must match the body; the header's 4x4 transform is applied; (0, 0, 0) points are missing),
``.npy`` / ``.npz`` height fields (npz arrays ``z`` or ``heights``, optional ``spacing``, ``origin``,
``nodata``) and ESRI ASCII grids (``.asc``).

:func:`write_mesh` writes PLY (binary, with colour, quality and extra float vertex properties), OBJ or
STL, atomically, and refuses to overwrite its inputs.
"""

from __future__ import annotations

import os

import numpy as np

from ..core.errors import FairsplineError
from . import heightfield, obj, off, ply, ptx, stl
from .base import _CORRUPT, _err

__all__ = ["READERS", "WRITERS", "SCAN_FORMATS", "MESH_FORMATS", "read_scan"]

#: extension -> reader(path) returning the scan dict (see :func:`read_scan`)
READERS = {
    ".ply": ply._read_ply,
    ".obj": obj._read_obj,
    ".stl": stl._read_stl,
    ".off": off._read_off,
    ".ptx": ptx._read_ptx,
    ".npy": lambda p: heightfield._read_numpy(p, ".npy"),
    ".npz": lambda p: heightfield._read_numpy(p, ".npz"),
    ".asc": heightfield._read_asc,
}
#: extension -> writer(fh, vertices, faces, colours, quality, attributes, edges)
WRITERS = {".ply": ply._write_ply, ".obj": obj._write_obj, ".stl": stl._write_stl}
SCAN_FORMATS = tuple(READERS)
MESH_FORMATS = tuple(WRITERS)


def read_scan(path):
    """Read a scan file into numpy arrays, with the reader :data:`READERS` has for its extension.

    Every problem with the file (missing, empty, truncated, corrupt, the wrong format) is a
    FairsplineError that names the file and says what to do; nothing is written.

    Parameters
    ----------
    path : str or PathLike
        A file with one of :data:`SCAN_FORMATS`.

    Returns
    -------
    dict
        ``vertices``, ``faces``, ``edges``, ``camera``, ``shape``, ``heightfield``, ``valid``, ``path``,
        ``format`` and per-format extras (see the module docstring).
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if os.path.isdir(path):  # before the extension: a folder is not a file of an unknown format
        raise FairsplineError(f"{path}: is a folder, not a scan file; give a scan file inside it")
    if ext not in SCAN_FORMATS:
        raise FairsplineError(
            f"{path}: unknown scan format {ext or '(no extension)'!r}; use one of {', '.join(SCAN_FORMATS)}"
        )
    if not os.path.exists(path):
        raise FairsplineError(f"{path}: no such file; check the path")
    try:
        size = os.path.getsize(path)
    except OSError as e:
        raise _err(path, f"cannot be read ({e.strerror})", "check the permissions") from None
    if size == 0:
        raise _err(path, "is empty (0 bytes)", "re-export or re-copy the scan")
    try:
        out = READERS[ext](path)
    except FairsplineError:
        raise
    except _CORRUPT as e:
        raise _err(
            path,
            f"could not be read as {ext[1:].upper()} ({type(e).__name__}: {e})",
            "check that the file is complete and in that format",
        ) from None
    except MemoryError:
        raise _err(
            path,
            "declares more data than fits in memory, so its header is corrupt or the scan is too large",
            "check the file, or crop or subsample the scan",
        ) from None
    out.setdefault("faces", None)
    out.setdefault("edges", None)
    out.setdefault("camera", None)
    out.setdefault("shape", None)
    out.setdefault("heightfield", None)
    v = out["vertices"]
    out.setdefault("valid", np.all(np.isfinite(v), axis=1))
    if not out["valid"].any():
        raise _err(path, "holds no valid vertices", "check that the scan is not empty")
    out["path"] = path
    out["format"] = ext[1:]
    return out

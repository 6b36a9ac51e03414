# SPDX-License-Identifier: GPL-3.0-or-later
"""Files in and out: scans read into numpy arrays, meshes, reports and splines written under one policy.

A reader or a writer is one entry of :mod:`fairspline.io.registry`; the output policy (atomic writes,
never onto an input) is :mod:`fairspline.io.output`.
"""

from .output import (
    OutputExistsError,
    atomic_path,
    check_holds,
    check_output,
    jsonable,
    mesh_arrays,
    staged_outputs,
    write_json,
    write_mesh,
)
from .ply import vcg_layer_scan
from .registry import MESH_FORMATS, READERS, SCAN_FORMATS, WRITERS, read_scan
from .spline import load_spline, save_spline

__all__ = [
    "read_scan",
    "write_mesh",
    "mesh_arrays",
    "vcg_layer_scan",
    "write_json",
    "jsonable",
    "save_spline",
    "load_spline",
    "check_output",
    "check_holds",
    "atomic_path",
    "staged_outputs",
    "OutputExistsError",
    "SCAN_FORMATS",
    "MESH_FORMATS",
    "READERS",
    "WRITERS",
]

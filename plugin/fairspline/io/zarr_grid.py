# SPDX-License-Identifier: GPL-3.0-or-later
"""Zarr height fields (``.zarr``, a folder): a 2-D array, read by windows and written chunk by chunk.

Needs the ``zarr`` extra.  The array is the store's root array, or its array ``z`` (or ``heights``) in a
group; its attributes ``nodata``, ``spacing`` and ``origin`` are read as in ``.npz`` height fields.
"""

from __future__ import annotations

from ..core.errors import require
from .base import _CORRUPT, _err

__all__ = ["open_zarr", "create_zarr"]


def _zarr(what):
    return require("zarr", "zarr", what)


def open_zarr(path):
    """Open a zarr height field lazily.

    Parameters
    ----------
    path : str

    Returns
    -------
    array : zarr.Array
        (rows, cols), read by slicing.
    meta : dict
        ``nodata``, ``spacing``, ``origin`` from the array's attributes (None, 1, 0 without them).
    """
    zarr = _zarr(f"{path}: reading zarr")
    try:
        obj = zarr.open(path, mode="r")
        if not hasattr(obj, "shape"):  # a group
            key = next((k for k in ("z", "heights") if k in obj), None)
            if key is None:
                raise _err(
                    path,
                    f"is a zarr group with {sorted(obj.keys())} but no array 'z' or 'heights'",
                    "store the heights as the root array or as 'z'",
                )
            obj = obj[key]
        attrs = dict(obj.attrs)
    except _CORRUPT as e:
        raise _err(path, f"is not a readable zarr store ({type(e).__name__}: {e})", "check the folder") from None
    meta = {
        "nodata": None if attrs.get("nodata") is None else float(attrs["nodata"]),
        "spacing": tuple(attrs.get("spacing", (1.0, 1.0))),
        "origin": tuple(attrs.get("origin", (0.0, 0.0))),
        "geotags": (),
    }
    return obj, meta


def create_zarr(path, shape, dtype, chunks, attrs=None):
    """Create a zarr array at ``path`` (a new folder) for chunk-by-chunk writing.

    Parameters
    ----------
    path : str
    shape, chunks : (int, int)
    dtype : numpy dtype
    attrs : dict, optional
        Stored as the array's attributes (spacing, origin).

    Returns
    -------
    zarr.Array
    """
    zarr = _zarr(f"{path}: writing zarr")
    arr = zarr.open_array(path, mode="w", shape=tuple(shape), chunks=tuple(chunks), dtype=dtype)
    if attrs:
        arr.attrs.update(attrs)
    return arr

# SPDX-License-Identifier: GPL-3.0-or-later
"""Height fields: ``.npy`` / ``.npz`` arrays (``z`` or ``heights``, optional ``spacing``, ``origin``,
``nodata``) and ESRI ASCII grids (``.asc``)."""

from __future__ import annotations

import re

import numpy as np

from .base import _ABSURD, _CORRUPT, _err


def _real(path, name, a):
    """``a`` as an array of real numbers; complex, text, structured and other dtypes refused by name
    (numpy would drop an imaginary part with only a warning)."""
    a = np.asarray(a)
    if a.dtype.kind not in "biuf":
        raise _err(
            path,
            f"holds {name} of dtype {a.dtype} ({'complex' if a.dtype.kind == 'c' else 'not real'} numbers)",
            f"save {name} as real numbers (for complex data choose the part you mean: .real, .imag or abs())",
        )
    return a


def _heightfield(path, z, spacing=1.0, origin=(0.0, 0.0), nodata=None):
    z = _real(path, "the height field", z)
    spacing, origin = _real(path, "spacing", spacing), _real(path, "origin", origin)
    if z.ndim != 2 or min(z.shape) < 2 or not np.issubdtype(z.dtype, np.number):
        raise _err(
            path,
            f"height field must be a numeric 2-D array (ny, nx) of at least 2 x 2, got shape {z.shape} ({z.dtype})",
            "save z as a 2-D array",
        )
    z = z.astype(np.float64)
    sp = np.asarray(spacing, np.float64).reshape(-1)
    if sp.size == 1:
        sp = np.repeat(sp, 2)
    og = np.asarray(origin, np.float64).reshape(-1)
    if sp.size != 2 or not np.all(np.isfinite(sp)) or np.any(sp <= 0):
        raise _err(path, f"spacing must be a positive number or (sx, sy), got {spacing!r}", "fix the file")
    if og.size != 2 or not np.all(np.isfinite(og)):
        raise _err(path, f"origin must be (x0, y0), got {origin!r}", "fix the file")
    valid = np.isfinite(z)
    if nodata is not None:
        valid &= z != float(nodata)
    if valid.any() and np.abs(z[valid]).max() > _ABSURD:
        raise _err(path, f"holds absurdly large heights (> {_ABSURD:.0e}), so its data is corrupt", "re-export it")
    ny, nx = z.shape
    X, Y = np.meshgrid(og[0] + np.arange(nx) * sp[0], og[1] + np.arange(ny) * sp[1])
    v = np.stack([X, Y, np.where(valid, z, np.nan)], axis=-1).reshape(-1, 3)
    v[~valid.ravel()] = np.nan
    return {
        "vertices": v,
        "valid": valid.ravel(),
        "heightfield": {
            "z": np.where(valid, z, np.nan),
            "spacing": (float(sp[0]), float(sp[1])),
            "origin": (float(og[0]), float(og[1])),
            "nodata": None if nodata is None else float(nodata),
        },
    }


def _read_numpy(path, ext):
    try:
        obj = np.load(path, allow_pickle=False)
    except _CORRUPT as e:
        raise _err(path, f"is not a readable numpy {ext} file ({e})", "save it with numpy.save / numpy.savez") from None
    if ext == ".npy":
        return _heightfield(path, obj)
    with obj:
        keys = set(obj.files)
        zk = "z" if "z" in keys else ("heights" if "heights" in keys else None)
        if zk is None:
            raise _err(
                path,
                f"holds arrays {sorted(keys)} but no height field: expected an array named 'z' or "
                "'heights' (optional: 'spacing', 'origin', 'nodata')",
                "save it with numpy.savez(path, z=...)",
            )
        try:
            z = obj[zk]
            spacing = obj["spacing"] if "spacing" in keys else 1.0
            origin = obj["origin"] if "origin" in keys else (0.0, 0.0)
            nodata = float(_real(path, "nodata", obj["nodata"]).reshape(-1)[0]) if "nodata" in keys else None
        except (NotImplementedError, RuntimeError) as e:  # zipfile: a flipped flag bit reads as encrypted/patched
            raise _err(path, f"holds a damaged zip entry ({e})", "save it again with numpy.savez") from None
    return _heightfield(path, z, spacing, origin, nodata)


def _read_asc(path):
    with open(path, "rb") as fh:
        raw = fh.read()
    if b"\0" in raw[:4096]:
        raise _err(path, "holds binary data, not an ESRI ASCII grid", "check the file or its extension")
    tok = raw.decode("ascii", errors="replace").split()
    hdr, i = {}, 0
    while i + 1 < len(tok) and re.match(r"[A-Za-z_]", tok[i]):
        hdr[tok[i].lower()] = tok[i + 1]
        i += 2
    try:
        ncols, nrows = int(hdr["ncols"]), int(hdr["nrows"])
        cs = float(hdr["cellsize"])
        if "xllcenter" in hdr:
            x0 = float(hdr["xllcenter"])
        else:
            x0 = float(hdr["xllcorner"]) + cs / 2
        if "yllcenter" in hdr:
            y0 = float(hdr["yllcenter"])
        else:
            y0 = float(hdr["yllcorner"]) + cs / 2
        nodata = float(hdr["nodata_value"]) if "nodata_value" in hdr else None
    except (KeyError, ValueError) as e:
        raise _err(
            path,
            f"has a bad ESRI ASCII grid header ({type(e).__name__}: {e}); it needs ncols, nrows, "
            "xllcorner (or xllcenter), yllcorner (or yllcenter), cellsize and optionally NODATA_value",
            "fix the header",
        ) from None
    vals = tok[i:]
    if ncols <= 0 or nrows <= 0 or len(vals) != ncols * nrows:
        raise _err(
            path,
            f"header declares {nrows} rows x {ncols} columns = {ncols * nrows} values but the file holds {len(vals)}",
            "check the header or re-export the grid",
        )
    z = np.array(vals, dtype=np.float64).reshape(nrows, ncols)[::-1]  # file rows run north to south
    out = _heightfield(path, z, cs, (x0, y0), nodata)
    out["asc_header"] = dict(hdr)
    return out


def open_npy(path):
    """A ``.npy`` height field as a read-only memory map (nothing is read until it is sliced).

    Parameters
    ----------
    path : str

    Returns
    -------
    array : numpy.memmap
        (rows, cols) as stored.
    meta : dict
        ``nodata`` None, ``spacing`` (1, 1), ``origin`` (0, 0): a bare array carries no georeferencing.
    """
    try:
        z = np.load(path, mmap_mode="r", allow_pickle=False)
    except _CORRUPT as e:
        raise _err(path, f"is not a readable numpy .npy file ({e})", "save it with numpy.save") from None
    return z, {"nodata": None, "spacing": (1.0, 1.0), "origin": (0.0, 0.0), "geotags": ()}

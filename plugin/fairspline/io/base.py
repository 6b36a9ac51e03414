# SPDX-License-Identifier: GPL-3.0-or-later
"""What the readers and writers share: the exceptions a corrupt file raises, and the checks of meshes."""

from __future__ import annotations

import lzma
import struct
import tokenize
import zipfile
import zlib

import numpy as np

from ..core.errors import FairsplineError

# what a truncated or corrupt file makes the parsers raise: numpy, struct, zipfile and zlib (.npz, a
# damaged deflate stream), the .npy header's tokenizer and parser, and text decoding raise these rather
# than ValueError (OSError covers gzip.BadGzipFile; RuntimeError and NotImplementedError are zipfile's
# "encrypted" and "compression method" for a flipped flag bit)
_CORRUPT = (
    OSError,
    ValueError,
    EOFError,
    UnicodeDecodeError,
    struct.error,
    KeyError,
    IndexError,
    OverflowError,
    zipfile.BadZipFile,
    zlib.error,
    lzma.LZMAError,
    tokenize.TokenError,
    SyntaxError,
    RuntimeError,
)


#: coordinates beyond this are corrupt data, not a scan (a flipped exponent bit), in every reader
_ABSURD = 1e30


def _err(path, what, todo):
    return FairsplineError(f"{path}: {what}; {todo}")


def _check_mesh(path, v, faces, edges=None):
    n = len(v)
    if n == 0:
        raise _err(path, "holds no vertices", "check that the file is not empty or truncated")
    # NaN is how organised scans (PCL, PTX readers) mark dropouts: the grid stage makes them missing
    # cells.  Infinity is no such convention, so it means corrupt data.
    if np.isinf(v).any():
        raise _err(path, "holds infinite vertex coordinates, so its data is corrupt", "re-export the scan")
    if not np.isfinite(v).any(axis=1).any():
        raise _err(path, "holds only NaN vertex coordinates (no measured point)", "check the scan")
    if np.nanmax(np.abs(v)) > _ABSURD:
        raise _err(
            path, "holds absurdly large coordinates (> 1e30), so its binary data is corrupt", "re-export the scan"
        )
    for name, a in (("faces", faces), ("edges", edges)):
        if a is not None and len(a) and (a.min() < 0 or a.max() >= n):
            raise _err(
                path, f"{name} refer to vertices outside 0..{n - 1}, so the file is corrupt", "re-export the mesh"
            )


def _colors_u8(c, n, path):
    c = np.asarray(c)
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 4):
        raise FairsplineError(f"{path}: vertex_colors must be (n, 3) or (n, 4) for {n} vertices, got {c.shape}")
    if np.issubdtype(c.dtype, np.floating):
        if not np.all(np.isfinite(c)):
            raise FairsplineError(f"{path}: vertex_colors hold NaN or infinite values")
        c = np.round(np.clip(c, 0.0, 1.0) * 255)
    c = np.clip(c, 0, 255).astype(np.uint8)
    if c.shape[1] == 3:
        c = np.c_[c, np.full(n, 255, np.uint8)]
    return c


def _fan(counts, flat):
    """Fan-triangulate polygons given as their sizes ``counts`` (k,) (each >= 3) and their vertex
    indices one after another in ``flat``: polygon i with vertices p0..p(n-1) becomes the triangles
    (p0, pj, pj+1), j = 1..n-2, in order.  Returns (sum(counts) - 2k, 3) int64."""
    counts = np.asarray(counts, np.int64)
    flat = np.asarray(flat, np.int64)
    if len(counts) and counts.min() == counts.max() == 3:
        return flat.reshape(-1, 3)
    start = np.cumsum(counts) - counts
    ntri = counts - 2
    first = np.repeat(start, ntri)
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    return np.stack([flat[first], flat[first + j], flat[first + j + 1]], axis=1)


def _check_indices(path, idx, n, what, where=None):
    """Refuse vertex indices outside 0..n-1, naming the first bad one (``where(k)`` says where item k
    of ``idx`` is in the file): checked before anything indexes with them."""
    idx = np.asarray(idx)
    bad = np.flatnonzero((idx < 0) | (idx >= n))
    if len(bad):
        k = int(bad[0])
        at = f" ({where(k)})" if where is not None else ""
        raise _err(
            path,
            f"{what} refer to vertex {int(idx[k])}{at} but the file has {n} vertices (0..{n - 1}), so it is "
            "truncated or corrupt",
            "re-export the mesh",
        )


def _check_finite(path, v, where=None):
    """Refuse NaN or infinite coordinates in a mesh format that has no missing-sample convention."""
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if len(bad):
        k = int(bad[0])
        at = where(k) if where is not None else f"vertex {k}"
        raise _err(
            path,
            f"holds a non-finite coordinate (NaN or infinity) at {at}, so its data is corrupt",
            "re-export the mesh",
        )


def _text(path, raw, what, encoding="utf-8"):
    """The text of a text format's file: NUL bytes (binary data) and undecodable bytes refused, naming
    the format ``what`` and the first bad byte."""
    if b"\0" in raw:
        raise _err(path, f"holds binary data, not {what} text", "check the file or its extension")
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as e:
        raise _err(
            path,
            f"holds bytes that are not {encoding} text (at byte {e.start}), so it is not {what} or it is corrupt",
            "re-export it",
        ) from None


def _floats(tokens):
    """Whether every one of ``tokens`` reads as a number (to find the line a vectorised parse failed on)."""
    try:
        np.array(list(tokens), dtype=np.float64)
    except ValueError:
        return False
    return True

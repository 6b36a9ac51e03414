# SPDX-License-Identifier: GPL-3.0-or-later
"""STL, binary and ASCII: parsed here with numpy, the triangle count checked against the file's size
or its ``facet`` blocks, so that no native loader ever sees an unchecked file; and written (binary).

A file whose size is exactly 84 + 50 x (the header's triangle count) is binary, even if it begins
with ``solid`` as some exporters write; otherwise one that begins with ``solid`` is ASCII.  STL stores
three corners per triangle: corners at the same position become one vertex (in the order of first
appearance), as mesh loaders do, so that the faces share vertices.
"""

from __future__ import annotations

import os
import re
import struct

import numpy as np

from .base import _check_finite, _check_mesh, _err, _floats, _text

_RECORD = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
_NUM = r"(\S+)"
_FACET = re.compile(
    r"facet\s+normal\s+\S+\s+\S+\s+\S+\s+outer\s+loop\s+"
    + r"\s+".join([rf"vertex\s+{_NUM}\s+{_NUM}\s+{_NUM}"] * 3)
    + r"\s+endloop\s+endfacet",
    re.IGNORECASE,
)


def _read_stl(path):
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        data = fh.read()
    n = struct.unpack("<I", data[80:84])[0] if size >= 84 else None
    if n is not None and size == 84 + 50 * n:
        corners = np.frombuffer(data, _RECORD, count=n, offset=84)["v"].reshape(-1, 3).astype(np.float64)
        where = lambda k: f"triangle {k // 3}"  # noqa: E731
    elif data.lstrip()[:5].lower() == b"solid":
        corners, where = _ascii(path, data)
    elif n is None:
        raise _err(path, f"is too short ({size} bytes) for a binary STL", "re-export it")
    elif size < 84 + 50 * n:
        raise _err(
            path,
            f"is truncated: its header declares {n} triangles ({84 + 50 * n} bytes) but it has {size} bytes",
            "re-export or re-copy it",
        )
    else:
        raise _err(
            path,
            f"holds {size - 84 - 50 * n} bytes more than the {n} triangles its header declares, so it is corrupt",
            "re-export or re-copy it",
        )
    if not len(corners):
        raise _err(path, "holds no triangles", "check that the file is not empty or truncated")
    _check_finite(path, corners, where)
    v, inverse = _unique_rows(corners)
    out = {"vertices": v, "faces": inverse.reshape(-1, 3)}
    _check_mesh(path, v, out["faces"])
    return out


def _ascii(path, data):
    text = _text(path, data, "ASCII STL", "ascii")
    found = _FACET.findall(text)
    declared = len(re.findall(r"\bfacet\b", text, re.IGNORECASE))
    if declared != len(found):
        raise _err(
            path,
            f"has {declared} facets but only {len(found)} are well formed (facet normal, outer loop, 3 vertex "
            "lines, endloop, endfacet), so it is truncated or corrupt",
            "re-export or re-copy it",
        )
    try:
        # float32, as binary STL stores them and mesh loaders read the ASCII form
        with np.errstate(over="ignore"):  # beyond float32: infinite, refused below
            corners = np.array(found, dtype=np.float64).astype(np.float32).astype(np.float64).reshape(-1, 3)
    except ValueError:
        k = next(i for i, f in enumerate(found) if not _floats(f))
        raise _err(path, f"facet {k} holds a vertex coordinate that is not a number", "re-export it") from None
    return corners, lambda k: f"facet {k // 3}"


def _unique_rows(a):
    """The distinct rows of ``a`` in the order of their first appearance, and each row's index among them."""
    _, first, inverse = np.unique(a, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return a[first[order]], rank[inverse.reshape(-1)]


def _write_stl(fh, v, f, col=None, q=None, attrs=None, e=None):
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec = np.zeros(len(f), _RECORD)
    rec["n"], rec["v"] = nrm, tri
    fh.write(b"fairspline binary STL".ljust(80, b" "))
    fh.write(struct.pack("<I", len(f)))
    fh.write(rec.tobytes())

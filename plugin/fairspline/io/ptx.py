# SPDX-License-Identifier: GPL-3.0-or-later
"""PTX (organised laser scans): the header's columns and rows must match the body, the header's 4x4
transform is applied, and (0, 0, 0) points are missing."""

from __future__ import annotations

import numpy as np

from .base import _err


def _read_ptx(path):
    with open(path, "rb") as fh:
        raw = fh.read()
    if b"\0" in raw[:4096]:
        raise _err(path, "holds binary data, not PTX text", "check the file or its extension")
    lines = [ln for ln in raw.decode("ascii", errors="replace").splitlines() if ln.strip()]
    if len(lines) < 10:
        raise _err(path, f"has only {len(lines)} lines, fewer than the 10 of a PTX header", "re-export it")
    try:
        ncols, nrows = int(lines[0].split()[0]), int(lines[1].split()[0])
        hdr = np.array(" ".join(lines[2:10]).split(), dtype=np.float64)
    except (ValueError, IndexError):
        raise _err(
            path,
            "has a bad PTX header (expected columns, rows, scanner position, axes and a 4x4 matrix)",
            "re-export it",
        ) from None
    if ncols <= 0 or nrows <= 0 or hdr.size != 28:
        raise _err(
            path, f"has a bad PTX header ({ncols} columns, {nrows} rows, {hdr.size} of 28 numbers)", "re-export it"
        )
    mat = hdr[12:].reshape(4, 4)
    n = ncols * nrows
    body = lines[10 : 10 + n]
    if len(body) < n:
        raise _err(
            path,
            f"is truncated: its header declares {ncols} columns x {nrows} rows = {n} points but "
            f"the file holds {len(body)}",
            "re-export or re-copy it",
        )
    rest = lines[10 + n :]
    if rest and len(rest[0].split()) != 1:
        raise _err(
            path, f"holds more points than its header's {ncols} x {nrows} = {n}", "check the header's columns and rows"
        )
    tok = " ".join(body).split()
    k = len(tok) // n
    if k not in (3, 4, 7) or len(tok) != k * n:
        raise _err(
            path,
            "has point lines with differing numbers of values (expected x y z intensity [r g b] on each)",
            "re-export it",
        )
    try:
        pts = np.array(tok, dtype=np.float64).reshape(n, k)
    except ValueError:
        raise _err(path, "has non-numeric point values", "re-export it") from None
    xyz = pts[:, :3]
    missing = np.all(xyz == 0, axis=1) | ~np.all(np.isfinite(xyz), axis=1)
    xyz = np.c_[xyz, np.ones(n)] @ mat
    v = xyz[:, :3]
    v[missing] = np.nan
    out = {
        "vertices": v,
        "shape": (ncols, nrows),
        "valid": ~missing,
        "ptx": {
            "columns": ncols,
            "rows": nrows,
            "scanner_position": hdr[:3],
            "scanner_axes": hdr[3:12].reshape(3, 3),
            "transform": mat,
            "scans_in_file": 1 + bool(rest),
        },
    }
    if k >= 4:
        out["intensity"] = pts[:, 3]
    if k == 7:
        out["colors"] = pts[:, 4:7].astype(np.uint8)
    return out

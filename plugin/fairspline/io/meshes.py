# SPDX-License-Identifier: GPL-3.0-or-later
"""OBJ, STL and OFF: read through pymeshlab, with the counts checked against the file first (its
loaders crash or read short on some corrupt files); OBJ and STL written here."""

from __future__ import annotations

import os
import re
import struct

import numpy as np

from .base import _check_mesh, _err


def _read_pymeshlab(path, ext):
    with open(path, "rb") as fh:
        head = fh.read(4096)
    expect_v = expect_f = None
    if ext == ".stl" and not head.lstrip().lower().startswith(b"solid"):
        size = os.path.getsize(path)
        if size < 84:
            raise _err(path, f"is too short ({size} bytes) for a binary STL", "re-export it")
        n = struct.unpack("<I", head[80:84])[0]
        if size < 84 + 50 * n:
            raise _err(
                path,
                f"is truncated: its header declares {n} triangles ({84 + 50 * n} bytes) but it has {size} bytes",
                "re-export or re-copy it",
            )
        expect_f = n
    if ext == ".off":
        tok = re.sub(rb"#[^\n]*", b"", head).split()
        if not tok or not tok[0].endswith(b"OFF"):
            raise _err(path, "is not an OFF file (no OFF keyword)", "check the file or its extension")
        try:
            expect_v, expect_f = int(tok[1]), int(tok[2])
        except (IndexError, ValueError):
            raise _err(path, "has a bad OFF header (expected vertex, face and edge counts)", "re-export it") from None
        with open(path, "rb") as fh:
            ntok = len(re.sub(rb"#[^\n]*", b"", fh.read()).split())
        if ntok < 4 + 3 * expect_v + 4 * expect_f:
            raise _err(
                path,
                f"is truncated: its header declares {expect_v} vertices and {expect_f} faces but "
                "the file holds fewer values",
                "re-export or re-copy it",
            )
    if ext == ".obj" and b"\0" in head:
        raise _err(path, "holds binary data, not OBJ text", "check the file or its extension")
    if ext == ".obj":
        _check_obj(path)  # pymeshlab's OBJ loader crashes the process on some corrupt files
    import pymeshlab  # imported here: the numpy-only formats do not need it

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(path)
    except Exception as e:  # pymeshlab raises its own exception types
        raise _err(
            path,
            f"pymeshlab could not load it ({str(e).strip() or type(e).__name__})",
            "check that the file is complete and in the format its extension says",
        ) from None
    m = ms.current_mesh()
    v = np.asarray(m.vertex_matrix(), np.float64)
    f = np.asarray(m.face_matrix(), np.int64) if m.face_number() else None
    if expect_v is not None and len(v) != expect_v:
        raise _err(path, f"declares {expect_v} vertices but {len(v)} were read", "re-export it")
    if expect_f is not None and (0 if f is None else len(f)) < expect_f and ext != ".stl":
        raise _err(path, f"declares {expect_f} faces but {0 if f is None else len(f)} were read", "re-export it")
    out = {"vertices": v, "faces": f}
    try:
        if m.edge_number():
            out["edges"] = np.asarray(m.edge_matrix(), np.int64)
    except AttributeError:
        pass
    _check_mesh(path, v, f, out.get("edges"))
    return out


def _check_obj(path):
    """Refuse OBJ text that is not well formed (numbers in v/vt/vn lines, indices in range in f/l/p
    lines) before pymeshlab sees it: its loader aborts the whole process on some corrupt files."""
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _err(
            path,
            f"holds bytes that are not text (at byte {e.start}), so it is not an OBJ file or it is corrupt",
            "re-export it",
        ) from None
    counts = {"v": 0, "vt": 0, "vn": 0}
    refs = []
    for no, line in enumerate(text.splitlines(), 1):
        tok = line.split("#", 1)[0].split()
        if not tok:
            continue
        key = tok[0]
        try:
            if key in ("v", "vt", "vn", "vp"):
                if len(tok) < (4 if key in ("v", "vn") else 2):
                    raise ValueError
                [float(x) for x in tok[1:]]
                if key in counts:
                    counts[key] += 1
            elif key in ("f", "l", "p"):
                if len(tok) < {"f": 4, "l": 3, "p": 2}[key]:
                    raise ValueError
                for t in tok[1:]:
                    parts = t.split("/")
                    if len(parts) > 3 or not parts[0]:
                        raise ValueError
                    for kind, x in zip(("v", "vt", "vn"), parts):
                        if x:
                            refs.append((no, kind, int(x)))
            elif not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
                raise ValueError
        except ValueError:
            raise _err(path, f"line {no} is not valid OBJ ({line.strip()[:60]!r})", "re-export the mesh") from None
    for no, kind, i in refs:
        n = counts[kind]
        if i == 0 or not -n <= i <= n:
            raise _err(
                path,
                f"line {no} refers to {kind} {i} but the file has {n} {kind} lines, so it is truncated or corrupt",
                "re-export the mesh",
            )


def _write_obj(fh, v, f, col, q=None, attrs=None, e=None):
    fh.write(b"# fairspline\n")
    if col is not None:
        data = np.c_[v, col[:, :3] / 255.0]
        fh.write("".join("v %.17g %.17g %.17g %.6g %.6g %.6g\n" % tuple(r) for r in data).encode("ascii"))
    else:
        fh.write("".join("v %.17g %.17g %.17g\n" % tuple(r) for r in v).encode("ascii"))
    fh.write("".join("f %d %d %d\n" % tuple(r) for r in f + 1).encode("ascii"))
    if e is not None and len(e):
        fh.write("".join("l %d %d\n" % tuple(r) for r in e + 1).encode("ascii"))


def _write_stl(fh, v, f, col=None, q=None, attrs=None, e=None):
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec = np.zeros(len(f), np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    rec["n"], rec["v"] = nrm, tri
    fh.write(b"fairspline binary STL".ljust(80, b" "))
    fh.write(struct.pack("<I", len(f)))
    fh.write(rec.tobytes())

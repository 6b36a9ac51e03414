# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading scans and writing meshes: numpy arrays in and out, every user error a FairsplineError.

:func:`read_scan` returns a dict::

    vertices  (n, 3) float64   NaN rows for missing samples of organised inputs (PTX, height fields)
    faces     (k, 3) int64 or None      edges (e, 2) int64 or None
    camera    dict or None     PLY ``camera`` element (VCG/MeshLab range maps): position (3,),
                               rotation (3, 3) rows = camera x, y, z axes, focal, pixel_size (2,),
                               center (2,), viewport (2,), distortion (4,)
    shape     (a, b) or None   organised scans: ``vertices.reshape(a, b, 3)`` is the grid
                               (PTX: a = columns, b = rows of the header, as PTX stores columns)
    heightfield dict or None   height fields: z (ny, nx), spacing (sx, sy), origin (x0, y0), nodata
    valid     (n,) bool        measured vertices
    path, format

Formats: PLY (ASCII and binary, parsed here with numpy so that the header counts are checked, the
camera element is read and edge elements kept; polygons are fan-triangulated), OBJ / STL / OFF
(pymeshlab, with the counts checked against the file), PTX (parsed here: the header's columns and
rows must match the body; the header's 4x4 transform is applied; (0, 0, 0) points are missing),
``.npy`` / ``.npz`` height fields (npz arrays ``z`` or ``heights``, optional ``spacing``, ``origin``,
``nodata``) and ESRI ASCII grids (``.asc``).

:func:`write_mesh` writes PLY (binary, with colour, quality and extra float vertex properties), OBJ or
STL, atomically, and refuses to overwrite its inputs.
"""
from __future__ import annotations

import contextlib
import os
import re
import struct
import tempfile
import tokenize
import zipfile

import numpy as np

from .errors import FairsplineError

__all__ = ["read_scan", "write_mesh", "write_json", "jsonable", "save_spline", "load_spline", "check_output", "atomic_path",
           "SCAN_FORMATS", "MESH_FORMATS"]

SCAN_FORMATS = (".ply", ".obj", ".stl", ".off", ".ptx", ".npy", ".npz", ".asc")
MESH_FORMATS = (".ply", ".obj", ".stl")

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


# what a truncated or corrupt file makes the parsers raise: numpy, struct, zipfile (.npz) and the .npy
# header's tokenizer raise these rather than ValueError
_CORRUPT = (OSError, ValueError, EOFError, UnicodeDecodeError, struct.error, KeyError, IndexError,
            zipfile.BadZipFile, tokenize.TokenError, SyntaxError)


def _err(path, what, todo):
    return FairsplineError(f"{path}: {what}; {todo}")


# ----------------------------------------------------------------------------- reading

def read_scan(path):
    """Read a scan file into numpy arrays (see the module docstring for the dict and the formats)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in SCAN_FORMATS:
        raise FairsplineError(f"{path}: unknown scan format {ext or '(no extension)'!r}; use one of "
                              f"{', '.join(SCAN_FORMATS)}")
    if not os.path.exists(path):
        raise FairsplineError(f"{path}: no such file; check the path")
    if os.path.isdir(path):
        raise FairsplineError(f"{path}: is a folder, not a scan file; give the file inside it")
    try:
        size = os.path.getsize(path)
    except OSError as e:
        raise _err(path, f"cannot be read ({e.strerror})", "check the permissions") from None
    if size == 0:
        raise _err(path, "is empty (0 bytes)", "re-export or re-copy the scan")
    try:
        if ext == ".ply":
            out = _read_ply(path)
        elif ext == ".ptx":
            out = _read_ptx(path)
        elif ext in (".npy", ".npz"):
            out = _read_numpy(path, ext)
        elif ext == ".asc":
            out = _read_asc(path)
        else:
            out = _read_pymeshlab(path, ext)
    except FairsplineError:
        raise
    except _CORRUPT as e:
        raise _err(path, f"could not be read as {ext[1:].upper()} ({type(e).__name__}: {e})",
                   "check that the file is complete and in that format") from None
    except MemoryError:
        raise _err(path, "declares more data than fits in memory, so its header is corrupt or the scan is too "
                   "large", "check the file, or crop or subsample the scan") from None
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


def _check_mesh(path, v, faces, edges=None):
    n = len(v)
    if n == 0:
        raise _err(path, "holds no vertices", "check that the file is not empty or truncated")
    if not np.all(np.isfinite(v)):
        raise _err(path, "holds non-finite (NaN or infinite) vertex coordinates, so its data is corrupt",
                   "re-export the scan")
    if np.abs(v).max() > 1e30:
        raise _err(path, "holds absurdly large coordinates (> 1e30), so its binary data is corrupt",
                   "re-export the scan")
    for name, a in (("faces", faces), ("edges", edges)):
        if a is not None and len(a) and (a.min() < 0 or a.max() >= n):
            raise _err(path, f"{name} refer to vertices outside 0..{n - 1}, so the file is corrupt",
                       "re-export the mesh")


# PLY -------------------------------------------------------------------------

def _ply_header(path, data):
    if not data.startswith(b"ply"):
        raise _err(path, "is not a PLY file (it does not start with 'ply')", "check the file or its extension")
    m = re.search(rb"end_header[ \t]*\r?\n", data[:1 << 20])
    if m is None:
        raise _err(path, "has no 'end_header' line, so its PLY header is truncated or corrupt", "re-export it")
    lines = data[:m.start()].decode("ascii", errors="replace").splitlines()
    fmt, elements = None, []
    for ln in lines[1:]:
        t = ln.split()
        if not t or t[0] in ("comment", "obj_info"):
            continue
        if t[0] == "format" and len(t) >= 2:
            fmt = t[1]
        elif t[0] == "element" and len(t) == 3:
            try:
                count = int(t[2])
            except ValueError:
                raise _err(path, f"PLY header line {ln!r} has a bad count", "re-export it") from None
            if count < 0:
                raise _err(path, f"PLY header declares a negative count ({ln!r})", "re-export it")
            elements.append({"name": t[1], "count": count, "props": []})
        elif t[0] == "property" and elements:
            if len(t) == 5 and t[1] == "list" and t[2] in _PLY_TYPES and t[3] in _PLY_TYPES:
                elements[-1]["props"].append((t[4], _PLY_TYPES[t[3]], _PLY_TYPES[t[2]]))  # (name, item, count)
            elif len(t) == 3 and t[1] in _PLY_TYPES:
                elements[-1]["props"].append((t[2], _PLY_TYPES[t[1]], None))
            else:
                raise _err(path, f"PLY header has an unknown property line {ln!r}", "re-export it")
        else:
            raise _err(path, f"PLY header has an unknown line {ln!r}", "re-export it")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise _err(path, f"PLY format {fmt!r} is not ascii, binary_little_endian or binary_big_endian",
                   "re-export it")
    return fmt, elements, m.end()


def _read_ply(path):
    with open(path, "rb") as fh:
        data = fh.read()
    fmt, elements, start = _ply_header(path, data)
    if fmt == "ascii":
        tables = _ply_ascii(path, data[start:], elements)
    else:
        tables = _ply_binary(path, data, start, elements, "<" if fmt.endswith("little_endian") else ">")
    if "vertex" not in tables:
        raise _err(path, "has no vertex element", "this is not a scan; re-export it with vertices")
    vt = tables["vertex"]
    if not all(k in vt for k in "xyz"):
        raise _err(path, "vertex element lacks x, y, z properties", "re-export it")
    v = np.stack([np.asarray(vt[k], np.float64) for k in "xyz"], axis=1)
    out = {"vertices": v}
    ft = tables.get("face")
    if ft is not None and ft["_count"]:
        key = "vertex_indices" if "vertex_indices" in ft else ("vertex_index" if "vertex_index" in ft else None)
        if key is None:
            raise _err(path, "face element lacks a vertex_indices list", "re-export it")
        out["faces"] = _triangulate(ft[key]) if ft["_count"] else None
    et = tables.get("edge")
    if et is not None and "vertex1" in et and "vertex2" in et and et["_count"]:
        out["edges"] = np.stack([np.asarray(et["vertex1"], np.int64), np.asarray(et["vertex2"], np.int64)], 1)
    ct = tables.get("camera")
    if ct is not None and ct["_count"] >= 1:
        out["camera"] = _vcg_camera(ct)
    extra = {k: np.asarray(a) for k, a in vt.items() if k not in ("x", "y", "z", "_count")}
    if extra:
        out["vertex_properties"] = extra
    _check_mesh(path, v, out.get("faces"), out.get("edges"))
    return out


def _triangulate(lists):
    if isinstance(lists, np.ndarray):  # constant polygon size
        k = lists.shape[1]
        if k == 3:
            return lists.astype(np.int64)
        if k < 3:
            return None
        tri = [lists[:, [0, i, i + 1]] for i in range(1, k - 1)]
        return np.concatenate(tri).astype(np.int64)
    tri = [np.asarray(p)[[0, i, i + 1]] for p in lists for i in range(1, len(p) - 1)]
    return np.array(tri, np.int64).reshape(-1, 3) if tri else None


def _vcg_camera(ct):
    g = lambda k, d=0.0: float(np.asarray(ct.get(k, [d]))[0])
    cam = {
        "position": np.array([g("view_px"), g("view_py"), g("view_pz")]),
        "rotation": np.array([[g(a + "_axis" + c) for c in "xyz"] for a in "xyz"]),
        "focal": g("focal"),
        "pixel_size": np.array([g("scalex"), g("scaley")]),
        "center": np.array([g("centerx"), g("centery")]),
        "viewport": np.array([g("viewportx"), g("viewporty")]),
        "distortion": np.array([g("k1"), g("k2"), g("k3"), g("k4")]),
        "source": "ply camera element",
    }
    if cam["focal"] <= 0 or not np.all(np.isfinite(cam["rotation"])):
        return None
    return cam


def _ply_binary(path, data, pos, elements, bo):
    tables = {}
    for el in elements:
        name, count, props = el["name"], el["count"], el["props"]
        have = len(data) - pos
        fixed = [(p, t) for p, t, lt in props if lt is None]
        if len(fixed) == len(props):
            dt = np.dtype([(p, bo + t) for p, t in fixed])
            need = count * dt.itemsize
            if have < need:
                raise _err(path, f"is truncated: the header declares {count} {name} elements "
                           f"({need} bytes) but only {max(have, 0) // max(dt.itemsize, 1)} are in the file",
                           "re-export or re-copy it")
            arr = np.frombuffer(data, dt, count, pos)
            pos += need
            tables[name] = {p: arr[p] for p, _ in fixed}
            tables[name]["_count"] = count
            continue
        # element with lists: fast path when every list has the same length as the first
        tab = {"_count": count}
        if count == 0:
            tables[name] = tab
            continue
        fields, off = [], pos
        for p, t, lt in props:
            if lt is None:
                fields.append((p, bo + t))
                off += np.dtype(t).itemsize
            else:
                if off + np.dtype(lt).itemsize > len(data):
                    raise _err(path, f"is truncated inside its {name} element", "re-export or re-copy it")
                k = int(np.frombuffer(data, bo + lt, 1, off)[0])
                fields.append((p + "#n", bo + lt))
                fields.append((p, bo + t, (k,)) if k > 0 else (p + "#empty", "V0"))
                off += np.dtype(lt).itemsize + k * np.dtype(t).itemsize
        dt = np.dtype([f for f in fields if f[1] != "V0"])
        ok = have >= count * dt.itemsize
        if ok:
            arr = np.frombuffer(data, dt, count, pos)
            for p, t, lt in props:
                if lt is not None:
                    k = dt[p].shape[0] if p in dt.names else 0
                    if not np.all(arr[p + "#n"] == k):
                        ok = False
        if ok:
            for p, t, lt in props:
                tab[p] = arr[p] if lt is None or p in dt.names else np.zeros((count, 0))
            pos += count * dt.itemsize
        else:  # varying list lengths: walk the rows
            cols = {p: [] for p, _, _ in props}
            for _ in range(count):
                for p, t, lt in props:
                    if lt is None:
                        sz = np.dtype(t).itemsize
                        if pos + sz > len(data):
                            raise _err(path, f"is truncated: the header declares {count} {name} elements "
                                       "but the file ends early", "re-export or re-copy it")
                        cols[p].append(np.frombuffer(data, bo + t, 1, pos)[0])
                        pos += sz
                    else:
                        lsz, sz = np.dtype(lt).itemsize, np.dtype(t).itemsize
                        if pos + lsz > len(data):
                            raise _err(path, f"is truncated: the header declares {count} {name} elements "
                                       "but the file ends early", "re-export or re-copy it")
                        k = int(np.frombuffer(data, bo + lt, 1, pos)[0])
                        pos += lsz
                        if k < 0 or pos + k * sz > len(data):
                            raise _err(path, f"is truncated or corrupt in its {name} element (a list of {k})",
                                       "re-export or re-copy it")
                        cols[p].append(np.frombuffer(data, bo + t, k, pos))
                        pos += k * sz
            for p, t, lt in props:
                tab[p] = np.array(cols[p]) if lt is None else cols[p]
        tables[name] = tab
    return tables


def _ply_ascii(path, body, elements):
    lines = body.decode("ascii", errors="strict").split("\n")
    lines = [ln for ln in lines if ln.strip()]
    pos = 0
    tables = {}
    for el in elements:
        name, count, props = el["name"], el["count"], el["props"]
        if pos + count > len(lines):
            raise _err(path, f"is truncated: the header declares {count} {name} elements but only "
                       f"{len(lines) - pos} lines remain", "re-export or re-copy it")
        rows = lines[pos:pos + count]
        pos += count
        tab = {"_count": count}
        if all(lt is None for _, _, lt in props):
            vals = np.array(" ".join(rows).split(), dtype=np.float64) if count else np.zeros(0)
            if vals.size != count * len(props):
                raise _err(path, f"has {name} lines with the wrong number of values (expected {len(props)} "
                           "each)", "re-export it")
            vals = vals.reshape(count, len(props))
            for i, (p, t, _) in enumerate(props):
                tab[p] = vals[:, i]
        else:
            cols = {p: [] for p, _, _ in props}
            for r in rows:
                tok = r.split()
                i = 0
                for p, t, lt in props:
                    if lt is None:
                        cols[p].append(float(tok[i]))
                        i += 1
                    else:
                        k = int(tok[i])
                        cols[p].append(np.array(tok[i + 1:i + 1 + k], dtype=np.int64 if "i" in t or "u" in t
                                                else np.float64))
                        if len(cols[p][-1]) != k:
                            raise _err(path, f"has a {name} line with a short list ({r!r})", "re-export it")
                        i += 1 + k
            for p, t, lt in props:
                if lt is None:
                    tab[p] = np.array(cols[p])
                else:
                    lens = {len(a) for a in cols[p]}
                    tab[p] = np.array(cols[p]) if len(lens) == 1 else cols[p]
        tables[name] = tab
    return tables


# pymeshlab formats ------------------------------------------------------------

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
            raise _err(path, f"is truncated: its header declares {n} triangles ({84 + 50 * n} bytes) but it "
                       f"has {size} bytes", "re-export or re-copy it")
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
            raise _err(path, f"is truncated: its header declares {expect_v} vertices and {expect_f} faces but "
                       "the file holds fewer values", "re-export or re-copy it")
    if ext == ".obj" and b"\0" in head:
        raise _err(path, "holds binary data, not OBJ text", "check the file or its extension")
    if ext == ".obj":
        _check_obj(path)  # pymeshlab's OBJ loader crashes the process on some corrupt files
    import pymeshlab  # imported here: the numpy-only formats do not need it

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(path)
    except Exception as e:  # pymeshlab raises its own exception types
        raise _err(path, f"pymeshlab could not load it ({str(e).strip() or type(e).__name__})",
                   "check that the file is complete and in the format its extension says") from None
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
        raise _err(path, f"holds bytes that are not text (at byte {e.start}), so it is not an OBJ file or it is "
                   "corrupt", "re-export it") from None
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
            raise _err(path, f"line {no} refers to {kind} {i} but the file has {n} {kind} lines, so it is "
                       "truncated or corrupt", "re-export the mesh")


# PTX -------------------------------------------------------------------------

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
        raise _err(path, "has a bad PTX header (expected columns, rows, scanner position, axes and a 4x4 "
                   "matrix)", "re-export it") from None
    if ncols <= 0 or nrows <= 0 or hdr.size != 28:
        raise _err(path, f"has a bad PTX header ({ncols} columns, {nrows} rows, {hdr.size} of 28 numbers)",
                   "re-export it")
    mat = hdr[12:].reshape(4, 4)
    n = ncols * nrows
    body = lines[10:10 + n]
    if len(body) < n:
        raise _err(path, f"is truncated: its header declares {ncols} columns x {nrows} rows = {n} points but "
                   f"the file holds {len(body)}", "re-export or re-copy it")
    rest = lines[10 + n:]
    if rest and len(rest[0].split()) != 1:
        raise _err(path, f"holds more points than its header's {ncols} x {nrows} = {n}",
                   "check the header's columns and rows")
    tok = " ".join(body).split()
    k = len(tok) // n
    if k not in (3, 4, 7) or len(tok) != k * n:
        raise _err(path, "has point lines with differing numbers of values (expected x y z intensity "
                   "[r g b] on each)", "re-export it")
    try:
        pts = np.array(tok, dtype=np.float64).reshape(n, k)
    except ValueError:
        raise _err(path, "has non-numeric point values", "re-export it") from None
    xyz = pts[:, :3]
    missing = np.all(xyz == 0, axis=1) | ~np.all(np.isfinite(xyz), axis=1)
    xyz = np.c_[xyz, np.ones(n)] @ mat
    v = xyz[:, :3]
    v[missing] = np.nan
    out = {"vertices": v, "shape": (ncols, nrows), "valid": ~missing,
           "ptx": {"columns": ncols, "rows": nrows, "scanner_position": hdr[:3],
                   "scanner_axes": hdr[3:12].reshape(3, 3), "transform": mat, "scans_in_file": 1 + bool(rest)}}
    if k >= 4:
        out["intensity"] = pts[:, 3]
    if k == 7:
        out["colors"] = pts[:, 4:7].astype(np.uint8)
    return out


# height fields -----------------------------------------------------------------

def _heightfield(path, z, spacing=1.0, origin=(0.0, 0.0), nodata=None):
    z = np.asarray(z)
    if z.ndim != 2 or min(z.shape) < 2 or not np.issubdtype(z.dtype, np.number):
        raise _err(path, f"height field must be a numeric 2-D array (ny, nx) of at least 2 x 2, got shape "
                   f"{z.shape} ({z.dtype})", "save z as a 2-D array")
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
    ny, nx = z.shape
    X, Y = np.meshgrid(og[0] + np.arange(nx) * sp[0], og[1] + np.arange(ny) * sp[1])
    v = np.stack([X, Y, np.where(valid, z, np.nan)], axis=-1).reshape(-1, 3)
    v[~valid.ravel()] = np.nan
    return {"vertices": v, "valid": valid.ravel(),
            "heightfield": {"z": np.where(valid, z, np.nan), "spacing": (float(sp[0]), float(sp[1])),
                            "origin": (float(og[0]), float(og[1])),
                            "nodata": None if nodata is None else float(nodata)}}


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
            raise _err(path, f"holds arrays {sorted(keys)} but no height field: expected an array named 'z' or "
                       "'heights' (optional: 'spacing', 'origin', 'nodata')", "save it with numpy.savez(path, z=...)")
        z = obj[zk]
        spacing = obj["spacing"] if "spacing" in keys else 1.0
        origin = obj["origin"] if "origin" in keys else (0.0, 0.0)
        nodata = float(np.asarray(obj["nodata"]).reshape(-1)[0]) if "nodata" in keys else None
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
        raise _err(path, f"has a bad ESRI ASCII grid header ({type(e).__name__}: {e}); it needs ncols, nrows, "
                   "xllcorner (or xllcenter), yllcorner (or yllcenter), cellsize and optionally NODATA_value",
                   "fix the header") from None
    vals = tok[i:]
    if ncols <= 0 or nrows <= 0 or len(vals) != ncols * nrows:
        raise _err(path, f"header declares {nrows} rows x {ncols} columns = {ncols * nrows} values but the file "
                   f"holds {len(vals)}", "check the header or re-export the grid")
    z = np.array(vals, dtype=np.float64).reshape(nrows, ncols)[::-1]  # file rows run north to south
    out = _heightfield(path, z, cs, (x0, y0), nodata)
    out["asc_header"] = dict(hdr)
    return out


# ----------------------------------------------------------------------------- writing

def check_output(path, *, overwrite=False, input_paths=(), formats=MESH_FORMATS):
    """Refuse an output path that is an input (links count), exists without ``overwrite``, has an
    extension outside ``formats`` or lies in a missing folder.  Returns (path, ext, folder)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if formats and ext not in formats:
        raise FairsplineError(f"{path}: cannot write {ext or '(no extension)'!r} files here; use one of "
                              f"{', '.join(formats)}")
    for p in input_paths or ():
        p = os.fspath(p)
        same = False
        try:
            same = os.path.exists(path) and os.path.exists(p) and os.path.samefile(path, p)
        except OSError:
            pass
        if same or os.path.realpath(p) == os.path.realpath(path):
            raise FairsplineError(f"{path}: is the input scan {p} (or a link to it); refusing to overwrite the "
                                  "input, choose another output name")
    if os.path.lexists(path) and not overwrite:
        raise FairsplineError(f"{path}: already exists; pass overwrite=True (--overwrite) or choose another name")
    if os.path.isdir(path):
        raise FairsplineError(f"{path}: is a folder; give a file name")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FairsplineError(f"{path}: the folder {folder} does not exist; create it first")
    return path, ext, folder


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


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` at once, else it is removed.

    So a reader never sees a half-written file, and an interrupted run leaves the old file (or none).
    """
    path = os.path.abspath(os.fspath(path))
    folder = os.path.dirname(path)
    try:
        # hidden, and keeping the extension so writers that go by it (PNG) still work
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".tmp.",
                                   suffix=os.path.splitext(path)[1], dir=folder)
    except OSError as e:
        raise FairsplineError(f"{path}: cannot write in folder {folder} ({e.strerror}); choose a writable "
                              "folder") from None
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as e:
        raise FairsplineError(f"{path}: writing failed ({e.strerror or e}); check the disk space and "
                              "permissions") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def jsonable(x):
    """Plain Python data (dicts, lists, floats) from results holding numpy values."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None  # JSON has no NaN or infinity
    return x


def write_json(path, data, *, overwrite=False, input_paths=()):
    """Write ``data`` as JSON, atomically, under the same rules as meshes."""
    import json
    path, _, _ = check_output(path, overwrite=overwrite, input_paths=input_paths, formats=(".json",))
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        json.dump(jsonable(data), fh, indent=1, default=str)
    return path


def save_spline(path, spline, *, overwrite=False, input_paths=()):
    """Save a curve or surface (control points, knots, degree) as ``.npz``, loadable by :func:`load_spline`."""
    path, _, _ = check_output(path, overwrite=overwrite, input_paths=input_paths, formats=(".npz",))
    deg = np.atleast_1d(np.asarray(spline.degree))
    knots = {f"knots_{k}": np.arange(-d, s + d + 1, dtype=float)
             for k, (d, s) in enumerate(zip(deg, np.atleast_1d(spline.segments)))}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, coefficients=spline.coefficients, degree=deg, kind=np.array("surface" if deg.size == 2 else "curve"),
                 **knots)
    return path


def load_spline(path):
    """A spline saved by :func:`save_spline`: a UniformBSpline or UniformBSplineSurface."""
    from .bspline import UniformBSpline, UniformBSplineSurface
    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            c, deg, kind = np.asarray(z["coefficients"], float), [int(d) for d in z["degree"]], str(z["kind"])
    except FileNotFoundError:
        raise FairsplineError(f"{path}: no such file") from None
    except _CORRUPT as e:
        raise FairsplineError(f"{path}: not a fairspline spline file ({e}); it needs arrays coefficients, "
                              f"degree and kind, as written by save_spline / --spline") from None
    if kind == "surface" and c.ndim == 3 and len(deg) == 2:
        return UniformBSplineSurface(c, tuple(deg))
    if kind == "curve" and c.ndim == 2 and len(deg) == 1:
        return UniformBSpline(c, deg[0])
    raise FairsplineError(f"{path}: inconsistent spline file (kind {kind}, coefficients {c.shape}, degree {deg})")


def write_mesh(path, vertices, faces, *, vertex_colors=None, vertex_quality=None, attributes=None,
               overwrite=False, input_paths=(), edges=None):
    """Write a triangle mesh as PLY (binary: colour, quality and ``attributes`` as float vertex
    properties), OBJ (vertex colours as ``v x y z r g b``) or STL, chosen by extension.
    ``edges`` (e, 2) are written as a PLY ``edge`` element or OBJ ``l`` lines (curves).

    Written atomically (a temporary file in the same folder, then ``os.replace``).  Refuses to write
    onto any of ``input_paths`` (links included), or onto an existing file unless ``overwrite``.
    Returns the path written.
    """
    path, ext, folder = check_output(path, overwrite=overwrite, input_paths=input_paths)
    v = np.asarray(vertices, np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise FairsplineError(f"{path}: vertices must be a finite (n, 3) array, got shape {v.shape}")
    n = len(v)
    f = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces)
    if f.size and (f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer)
                   or f.min() < 0 or f.max() >= n):
        raise FairsplineError(f"{path}: faces must be (k, 3) integer indices into the {n} vertices")
    f = f.reshape(-1, 3).astype(np.int64)
    e = np.zeros((0, 2), np.int64) if edges is None else np.asarray(edges)
    if e.size and (e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer)
                   or e.min() < 0 or e.max() >= n):
        raise FairsplineError(f"{path}: edges must be (e, 2) integer indices into the {n} vertices")
    e = e.reshape(-1, 2).astype(np.int64)
    if e.size and ext == ".stl":
        raise FairsplineError(f"{path}: STL cannot hold edges (a curve); write .ply or .obj")
    col = None if vertex_colors is None else _colors_u8(vertex_colors, n, path)
    q = None
    if vertex_quality is not None:
        q = np.asarray(vertex_quality, np.float64).reshape(-1)
        if q.size != n:
            raise FairsplineError(f"{path}: vertex_quality has {q.size} values for {n} vertices")
    attrs = {}
    for name, a in (attributes or {}).items():
        key = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
        if not key or key in ("x", "y", "z", "red", "green", "blue", "alpha", "quality"):
            raise FairsplineError(f"{path}: attribute name {name!r} is empty or clashes with a standard property")
        a = np.asarray(a, np.float64).reshape(-1)
        if a.size != n:
            raise FairsplineError(f"{path}: attribute {name!r} has {a.size} values for {n} vertices")
        attrs[key] = a
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        if ext == ".ply":
            _write_ply(fh, v, f, col, q, attrs, e)
        elif ext == ".obj":
            _write_obj(fh, v, f, col, e)
        else:
            _write_stl(fh, v, f)
    return path


def _write_ply(fh, v, f, col, q, attrs, e=None):
    n = len(v)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    head = ["ply", "format binary_little_endian 1.0", "comment fairspline", f"element vertex {n}",
            "property double x", "property double y", "property double z"]
    if col is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
        head += [f"property uchar {c}" for c in ("red", "green", "blue", "alpha")]
    if q is not None:
        fields.append(("quality", "<f4"))
        head.append("property float quality")
    for k in attrs:
        fields.append((k, "<f4"))
        head.append(f"property float {k}")
    head += [f"element face {len(f)}", "property list uchar int vertex_indices"]
    if e is not None and len(e):
        head += [f"element edge {len(e)}", "property int vertex1", "property int vertex2"]
    head.append("end_header")
    fh.write(("\n".join(head) + "\n").encode("ascii"))
    va = np.empty(n, np.dtype(fields))
    va["x"], va["y"], va["z"] = v[:, 0], v[:, 1], v[:, 2]
    if col is not None:
        for i, c in enumerate(("red", "green", "blue", "alpha")):
            va[c] = col[:, i]
    if q is not None:
        va["quality"] = q
    for k, a in attrs.items():
        va[k] = a
    fh.write(va.tobytes())
    fa = np.empty(len(f), np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
    fa["n"] = 3
    fa["i"] = f
    fh.write(fa.tobytes())
    if e is not None and len(e):
        fh.write(np.ascontiguousarray(e, "<i4").tobytes())


def _write_obj(fh, v, f, col, e=None):
    fh.write(b"# fairspline\n")
    if col is not None:
        data = np.c_[v, col[:, :3] / 255.0]
        fh.write("".join("v %.17g %.17g %.17g %.6g %.6g %.6g\n" % tuple(r) for r in data).encode("ascii"))
    else:
        fh.write("".join("v %.17g %.17g %.17g\n" % tuple(r) for r in v).encode("ascii"))
    fh.write("".join("f %d %d %d\n" % tuple(r) for r in f + 1).encode("ascii"))
    if e is not None and len(e):
        fh.write("".join("l %d %d\n" % tuple(r) for r in e + 1).encode("ascii"))


def _write_stl(fh, v, f):
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec = np.zeros(len(f), np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    rec["n"], rec["v"] = nrm, tri
    fh.write(b"fairspline binary STL".ljust(80, b" "))
    fh.write(struct.pack("<I", len(f)))
    fh.write(rec.tobytes())

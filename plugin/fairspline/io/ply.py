# SPDX-License-Identifier: GPL-3.0-or-later
"""PLY, ASCII and binary, parsed with numpy so that the header counts are checked, the VCG ``camera``
element of range maps is read and edge elements are kept; polygons are fan-triangulated.  Written as
binary PLY with colour, quality and extra float vertex properties."""

from __future__ import annotations

import re

import numpy as np

from .base import _check_mesh, _err

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _ply_header(path, data):
    if not data.startswith(b"ply"):
        raise _err(path, "is not a PLY file (it does not start with 'ply')", "check the file or its extension")
    m = re.search(rb"end_header[ \t]*\r?\n", data[: 1 << 20])
    if m is None:
        raise _err(path, "has no 'end_header' line, so its PLY header is truncated or corrupt", "re-export it")
    lines = data[: m.start()].decode("ascii", errors="replace").splitlines()
    fmt, elements, info = None, [], {}
    for ln in lines[1:]:
        t = ln.split()
        if t and t[0] == "obj_info" and len(t) == 3:
            info[t[1]] = t[2]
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
        raise _err(path, f"PLY format {fmt!r} is not ascii, binary_little_endian or binary_big_endian", "re-export it")
    return fmt, elements, m.end(), info


def _read_ply(path):
    with open(path, "rb") as fh:
        data = fh.read()
    fmt, elements, start, obj_info = _ply_header(path, data)
    if fmt == "ascii":
        tables = _ply_ascii(path, data[start:], elements)
    else:
        tables = _ply_binary(path, data, start, elements, "<" if fmt.endswith("little_endian") else ">")
    if "vertex" not in tables:
        raise _err(path, "has no vertex element", "this is not a scan; re-export it with vertices")
    vt = tables["vertex"]
    if not all(k in vt for k in "xyz"):
        raise _err(path, "vertex element lacks x, y, z properties", "re-export it")
    with np.errstate(invalid="ignore"):  # a float32 signalling NaN (a dropout's bit pattern) warns on the cast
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
    shape = _organised_shape(obj_info, ct, len(v))
    if shape is not None:
        out["shape"] = shape
    extra = {k: np.asarray(a) for k, a in vt.items() if k not in ("x", "y", "z", "_count")}
    if extra:
        out["vertex_properties"] = extra
    _check_mesh(path, v, out.get("faces"), out.get("edges"))
    return out


def _organised_shape(obj_info, camera_table, n):
    """(rows, cols) of an organised point cloud whose vertex ``k`` is pixel ``(k // cols, k % cols)``, or None.

    Two header conventions say so: ``obj_info num_cols`` / ``num_rows`` (the Stanford range-grid
    PLYs, PCL without a camera) and PCL's camera element for organised clouds, which has no focal
    length and a viewport of width x height.  Either counts only when it accounts for every vertex;
    NaN vertices are then the scanner's dropouts.  A VCG range map's camera (a focal length, and only
    the measured pixels stored) is left to grid=camera.
    """
    sizes = []
    try:
        sizes.append((int(obj_info["num_rows"]), int(obj_info["num_cols"])))
    except (KeyError, ValueError):
        pass
    if camera_table is not None and camera_table["_count"] >= 1 and "viewportx" in camera_table:
        g = lambda k: float(np.asarray(camera_table.get(k, [0.0]))[0])
        if not g("focal") > 0:
            sizes.append((int(g("viewporty")), int(g("viewportx"))))
    for rows, cols in sizes:
        if rows > 1 and cols > 1 and rows * cols == n:
            return rows, cols
    return None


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
                raise _err(
                    path,
                    f"is truncated: the header declares {count} {name} elements "
                    f"({need} bytes) but only {max(have, 0) // max(dt.itemsize, 1)} are in the file",
                    "re-export or re-copy it",
                )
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
            for p, _t, lt in props:
                if lt is not None:
                    k = dt[p].shape[0] if p in dt.names else 0
                    if not np.all(arr[p + "#n"] == k):
                        ok = False
        if ok:
            for p, _t, lt in props:
                tab[p] = arr[p] if lt is None or p in dt.names else np.zeros((count, 0))
            pos += count * dt.itemsize
        else:  # varying list lengths: walk the rows
            cols = {p: [] for p, _, _ in props}
            for _ in range(count):
                for p, t, lt in props:
                    if lt is None:
                        sz = np.dtype(t).itemsize
                        if pos + sz > len(data):
                            raise _err(
                                path,
                                f"is truncated: the header declares {count} {name} elements but the file ends early",
                                "re-export or re-copy it",
                            )
                        cols[p].append(np.frombuffer(data, bo + t, 1, pos)[0])
                        pos += sz
                    else:
                        lsz, sz = np.dtype(lt).itemsize, np.dtype(t).itemsize
                        if pos + lsz > len(data):
                            raise _err(
                                path,
                                f"is truncated: the header declares {count} {name} elements but the file ends early",
                                "re-export or re-copy it",
                            )
                        k = int(np.frombuffer(data, bo + lt, 1, pos)[0])
                        pos += lsz
                        if k < 0 or pos + k * sz > len(data):
                            raise _err(
                                path,
                                f"is truncated or corrupt in its {name} element (a list of {k})",
                                "re-export or re-copy it",
                            )
                        cols[p].append(np.frombuffer(data, bo + t, k, pos))
                        pos += k * sz
            for p, _t, lt in props:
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
            raise _err(
                path,
                f"is truncated: the header declares {count} {name} elements but only {len(lines) - pos} lines remain",
                "re-export or re-copy it",
            )
        rows = lines[pos : pos + count]
        pos += count
        tab = {"_count": count}
        if all(lt is None for _, _, lt in props):
            vals = np.array(" ".join(rows).split(), dtype=np.float64) if count else np.zeros(0)
            if vals.size != count * len(props):
                raise _err(
                    path,
                    f"has {name} lines with the wrong number of values (expected {len(props)} each)",
                    "re-export it",
                )
            vals = vals.reshape(count, len(props))
            for i, (p, _t, _) in enumerate(props):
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
                        cols[p].append(
                            np.array(tok[i + 1 : i + 1 + k], dtype=np.int64 if "i" in t or "u" in t else np.float64)
                        )
                        if len(cols[p][-1]) != k:
                            raise _err(path, f"has a {name} line with a short list ({r!r})", "re-export it")
                        i += 1 + k
            for p, _t, lt in props:
                if lt is None:
                    tab[p] = np.array(cols[p])
                else:
                    lens = {len(a) for a in cols[p]}
                    tab[p] = np.array(cols[p]) if len(lens) == 1 else cols[p]
        tables[name] = tab
    return tables


def _write_ply(fh, v, f, col, q, attrs, e=None):
    n = len(v)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    head = [
        "ply",
        "format binary_little_endian 1.0",
        "comment fairspline",
        f"element vertex {n}",
        "property double x",
        "property double y",
        "property double z",
    ]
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


#: the VCG ``camera`` element's properties, in the order VCG's PLY exporter writes them
VCG_CAMERA_FIELDS = (
    "view_px view_py view_pz x_axisx x_axisy x_axisz y_axisx y_axisy y_axisz z_axisx z_axisy z_axisz "
    "focal scalex scaley centerx centery viewportx viewporty k1 k2 k3 k4"
).split()


def vcg_layer_scan(vertices, faces=None, edges=None, camera=None, name="the MeshLab layer"):
    """A MeshLab layer handed over in memory, as the scan dict :func:`fairspline.io.read_scan` makes of
    the PLY that VCG's exporter writes of it: the same arrays, the same camera, the same checks.

    Parameters
    ----------
    vertices : (n, 3) array_like
        The layer's vertex coordinates (its live vertices, in order).
    faces, edges : (k, 3), (e, 2) int array_like, optional
        Indices into ``vertices``.
    camera : sequence of 23 float, optional
        The layer's shot as VCG writes its ``camera`` element (:data:`VCG_CAMERA_FIELDS`), or None.
    name : str
        Names the layer in the messages.

    Returns
    -------
    dict
        ``vertices``, ``faces``, ``edges``, ``camera``, ``shape``, ``heightfield``, ``valid``, ``path``
        (None) and ``format`` (``"ply"``).
    """
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = None if faces is None or not np.size(faces) else np.asarray(faces, np.int64).reshape(-1, 3)
    e = None if edges is None or not np.size(edges) else np.asarray(edges, np.int64).reshape(-1, 2)
    out = {"vertices": v, "faces": f, "edges": e, "camera": None, "shape": None, "heightfield": None}
    if camera is not None and np.size(camera):
        values = np.asarray(camera, np.float64).reshape(-1)
        if values.size != len(VCG_CAMERA_FIELDS):
            raise _err(name, f"has a camera of {values.size} values, not {len(VCG_CAMERA_FIELDS)}", "re-export it")
        table = {k: values[i : i + 1] for i, k in enumerate(VCG_CAMERA_FIELDS)}
        table["_count"] = 1
        out["camera"] = _vcg_camera(table)
        out["shape"] = _organised_shape({}, table, len(v))
    _check_mesh(name, v, f, e)
    out["valid"] = np.all(np.isfinite(v), axis=1)
    if not out["valid"].any():
        raise _err(name, "holds no valid vertices", "check that the scan is not empty")
    out["path"], out["format"] = None, "ply"
    return out

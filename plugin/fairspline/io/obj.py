# SPDX-License-Identifier: GPL-3.0-or-later
"""Wavefront OBJ: parsed here with numpy (vertices, faces, ``l`` polylines as edges), every line and
index checked, so that no native loader ever sees an unchecked file (pymeshlab's aborts the process on
some corrupt files); and written.

``v x y z [w | r g b]`` lines are the vertices (extras ignored); ``f`` polygons are fan-triangulated
from their first vertex; indices are 1-based, negative ones count back from the vertices read so far;
``vt``/``vn`` references are checked too.  Materials, groups and other statements are skipped, but a
line that is no OBJ statement at all means the file is not OBJ text.
"""

from __future__ import annotations

import re

import numpy as np

from .base import _check_finite, _check_mesh, _err, _fan, _floats, _text

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_MIN_TOKENS = {"v": 4, "vn": 4, "vt": 2, "vp": 2, "f": 4, "l": 3, "p": 2}


def _read_obj(path):
    with open(path, "rb") as fh:
        text = _text(path, fh.read(), "OBJ")
    fast = _regular(text)
    if fast is not None:
        _check_mesh(path, *fast)
        return {"vertices": fast[0], "faces": fast[1]}
    counts = {"v": 0, "vt": 0, "vn": 0}
    nums = {"v": ([], []), "vt": ([], []), "vn": ([], []), "vp": ([], [])}  # number strings, line numbers
    polys = {"f": ([], [], []), "l": ([], [], [])}  # sizes, (index string, vertices so far), line numbers
    refs = {"vt": ([], [], []), "vn": ([], [], [])}  # line numbers, index strings, items so far
    for no, line in enumerate(text.splitlines(), 1):
        tok = (line.split("#", 1)[0] if "#" in line else line).split()
        if not tok:
            continue
        key = tok[0]
        if key not in _MIN_TOKENS:
            if not _NAME.fullmatch(key):
                raise _bad_line(path, no, line)
            continue
        if len(tok) < _MIN_TOKENS[key]:
            raise _bad_line(path, no, line)
        if key in nums:
            strings, nos = nums[key]
            strings.append(tok[1:4] if key == "v" else tok[1:])
            nos.append(no)
            if key in counts:
                counts[key] += 1
            continue
        if key not in polys:  # p: points, no geometry of ours
            continue
        sizes, idx, nos = polys[key]
        sizes.append(len(tok) - 1)
        nos.append(no)
        seen = counts["v"]
        if "/" not in line:
            idx.extend((t, seen) for t in tok[1:])
            continue
        for t in tok[1:]:
            parts = t.split("/")
            if len(parts) > 3 or not parts[0]:
                raise _bad_line(path, no, line)
            idx.append((parts[0], seen))
            for kind, x in zip(("vt", "vn"), parts[1:]):
                if x:
                    refs[kind][0].append(no)
                    refs[kind][1].append(x)
                    refs[kind][2].append(counts[kind])
    for key, (strings, nos) in nums.items():  # numbers only: checked at once, then line by line for the culprit
        if key != "v" and strings and not _floats(x for t in strings for x in t):
            no = next(n for n, t in zip(nos, strings) if not _floats(t))
            raise _bad_line(path, no, text.splitlines()[no - 1])
    vtok, vline = nums["v"]
    try:
        v = np.array(vtok, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        no = next(n for n, t in zip(vline, vtok) if not _floats(t))
        raise _bad_line(path, no, text.splitlines()[no - 1]) from None
    if not len(v):
        raise _err(path, "holds no vertices (no v lines)", "check that the file is not empty or truncated")
    _check_finite(path, v, lambda k: f"line {vline[k]}")
    for kind, (nos, xs, seen) in refs.items():
        if nos:
            _indices(path, kind, nos, xs, seen, counts[kind])
    out = {"vertices": v, "faces": None}
    for key in ("f", "l"):
        sizes, idx, nos = polys[key]
        if not sizes:
            continue
        flat = _indices(path, "v", np.repeat(nos, sizes), *zip(*idx), len(v))
        sizes = np.asarray(sizes, np.int64)
        if key == "f":
            out["faces"] = _fan(sizes, flat)
        else:  # a polyline of k vertices is k - 1 edges
            start = np.cumsum(sizes) - sizes
            seg = np.concatenate([np.arange(s, s + k - 1) for s, k in zip(start, sizes)])
            out["edges"] = np.stack([flat[seg], flat[seg + 1]], axis=1)
    _check_mesh(path, v, out["faces"], out.get("edges"))
    return out


def _rows(lines, key, widths):
    """The lines of ``key`` as a (n, k) array of their tokens if they all have the same k in ``widths``
    (the key itself in column 0), else None."""
    if not lines:
        return np.zeros((0, 0), str)
    tok = " ".join(lines).split()
    k = len(tok) // len(lines)
    if k not in widths or k * len(lines) != len(tok):
        return None
    rows = np.array(tok).reshape(len(lines), k)
    return rows if (rows[:, 0] == key).all() else None  # "key" starts every row: no line of another length


def _regular(text):
    """The usual file at numpy's speed: only ``v`` (x y z, or with r g b), ``vn``, ``vt``, triangle
    ``f`` (one form of references throughout: ``v``, ``v/t``, ``v//n`` or ``v/t/n``, positive) and
    comment lines, all values numbers, all references in range.  Anything else (None) goes through the
    line-by-line parse, which accepts the rest and words what is wrong."""
    lines = text.split("\n")
    by = {key: [ln for ln in lines if ln.startswith(key + " ")] for key in ("v", "vn", "vt", "f")}
    rest = sum(1 for ln in lines if ln.startswith("#") or not ln.strip())
    if rest + sum(len(x) for x in by.values()) != len(lines) or not by["v"]:
        return None
    v, vn, vt, f = (
        _rows(by["v"], "v", (4, 7)),
        _rows(by["vn"], "vn", (4,)),
        _rows(by["vt"], "vt", (2, 3, 4)),
        _rows(by["f"], "f", (4,)),
    )
    if v is None or vn is None or vt is None or f is None:
        return None
    try:
        xyz = v[:, 1:4].astype(np.float64)
        vn[:, 1:].astype(np.float64), vt[:, 1:].astype(np.float64)
    except ValueError:
        return None
    if not np.isfinite(xyz).all():
        return None
    if not len(f):
        return xyz, None
    refs = f[:, 1:].ravel()
    first = refs[0]
    form = (first.count("/"), "//" in first)
    slashes = np.char.count(refs, "/")
    if (slashes != form[0]).any() or (form[1] and not np.char.find(refs, "//").min() >= 0):
        return None
    # every reference has the same slashes (checked above), so the numbers fall into columns
    flat = " ".join(refs.tolist()).replace("//", "/").replace("/", " ").split()
    if len(flat) % len(refs):
        return None
    try:
        idx = np.array(flat, dtype=np.int64).reshape(len(refs), -1)
    except (ValueError, OverflowError):
        return None
    kinds = {0: ["v"], 1: ["v", "vt"], 2: ["v", "vn"] if form[1] else ["v", "vt", "vn"]}[form[0]]
    total = {"v": len(xyz), "vt": len(vt), "vn": len(vn)}
    if idx.shape[1] != len(kinds):
        return None
    for col, kind in enumerate(kinds):
        if idx[:, col].min() < 1 or idx[:, col].max() > total[kind]:
            return None
    return xyz, idx[:, 0].reshape(-1, 3) - 1


def _bad_line(path, no, line):
    return _err(path, f"line {no} is not valid OBJ ({line.strip()[:60]!r})", "re-export the mesh")


def _indices(path, kind, nos, xs, seen, total):
    """:func:`_index` of many references at once, vectorised (the first bad one raises)."""
    try:
        i = np.array(xs, dtype=np.int64)
    except (ValueError, OverflowError):  # one by one, to name the bad one
        return np.array([_index(path, no, kind, x, s, total) for no, x, s in zip(nos, xs, seen)], np.int64)
    k = np.where(i < 0, np.asarray(seen, np.int64) + i, i - 1)
    bad = np.flatnonzero((i == 0) | (k < 0) | (k >= total))
    if len(bad):
        j = int(bad[0])
        _index(path, nos[j], kind, xs[j], seen[j], total)
    return k


def _index(path, no, kind, x, seen, total):
    """The 0-based index of OBJ reference ``x`` on line ``no`` (1-based; negative: relative to the
    ``seen`` items of its kind read before the line), checked against the ``total`` the file has."""
    try:
        i = int(x)
    except ValueError:
        raise _err(path, f"line {no} has an index {x[:20]!r} that is not an integer", "re-export the mesh") from None
    k = seen + i if i < 0 else i - 1
    if i == 0 or not 0 <= k < total:
        raise _err(
            path,
            f"line {no} refers to {kind} {i} but the file has {total} {kind} lines, so it is truncated or corrupt",
            "re-export the mesh",
        )
    return k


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

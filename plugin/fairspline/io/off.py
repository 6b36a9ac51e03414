# SPDX-License-Identifier: GPL-3.0-or-later
"""OFF (Object File Format, ASCII): parsed here with numpy, every count and index checked, so that no
native loader ever sees an unchecked file (pymeshlab's corrupts its heap on out-of-range indices).

Accepted: the ``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF`` (and such) keywords, the counts on the
keyword's line or the next, ``#`` comments, per-vertex extras (normals, colours, texture coordinates)
and per-face colours, which are ignored.  Polygons are fan-triangulated.  Refused: binary OFF, 4-D and
n-D vertices, a face with fewer than 3 vertices or an index outside the vertices, and a file holding
more or fewer lines than its header declares (one duplicated vertex line shifts the face block).
"""

from __future__ import annotations

import re

import numpy as np

from .base import _check_finite, _check_indices, _check_mesh, _err, _fan, _floats, _text

_KEYWORD = re.compile(r"(ST)?C?N?(4)?(n)?OFF")
_MAX_FACE_EXTRAS = 4  # a face's colour: an index, RGB or RGBA


def _read_off(path):
    with open(path, "rb") as fh:
        text = _text(path, fh.read(), "ASCII OFF")
    fast = _regular(text)
    if fast is not None:
        _check_mesh(path, *fast)
        return {"vertices": fast[0], "faces": fast[1]}
    lines = []  # (line number, tokens) of the lines that hold data
    for no, line in enumerate(text.splitlines(), 1):
        tok = line.split("#", 1)[0].split()
        if tok:
            lines.append((no, tok))
    if not lines or not _KEYWORD.fullmatch(lines[0][1][0]):
        raise _err(path, "is not an OFF file (no OFF keyword)", "check the file or its extension")
    key = _KEYWORD.fullmatch(lines[0][1][0])
    if key.group(2) or key.group(3):
        raise _err(path, f"is {lines[0][1][0]}: vertices of other than 3 dimensions", "convert it to 3-D OFF")
    head = lines[0][1][1:]
    pos = 1
    if head[:1] == ["BINARY"]:
        raise _err(path, "is binary OFF; only ASCII OFF is read", "convert it to ASCII OFF, PLY or OBJ")
    if not head:
        if len(lines) < 2:
            raise _err(path, "has no OFF counts line (vertices, faces, edges)", "re-export it")
        head, pos = lines[1][1], 2
    try:
        if len(head) not in (2, 3):
            raise ValueError
        nv, nf = int(head[0]), int(head[1])
        if nv < 0 or nf < 0 or (len(head) == 3 and int(head[2]) < 0):
            raise ValueError
    except ValueError:
        raise _err(
            path, f"has a bad OFF header {' '.join(head)!r} (expected vertex, face and edge counts)", "re-export it"
        ) from None
    body = lines[pos:]
    if len(body) != nv + nf:
        more = len(body) > nv + nf
        raise _err(
            path,
            f"{'holds more' if more else 'is truncated: it holds fewer'} data lines ({len(body)}) than its header "
            f"declares ({nv} vertices + {nf} faces)"
            + (", so a line is duplicated or a count is wrong" if more else ""),
            "re-export or re-copy it",
        )
    vert, face = body[:nv], body[nv:]
    short = [no for no, tok in vert if len(tok) < 3]
    if short:
        raise _err(path, f"line {short[0]} is not an OFF vertex (x y z expected)", "re-export it")
    try:
        v = np.array([tok[:3] for _, tok in vert], dtype=np.float64).reshape(-1, 3)
    except ValueError:
        no = next(no for no, tok in vert if not _floats(tok[:3]))
        raise _err(path, f"line {no} holds a vertex coordinate that is not a number", "re-export it") from None
    _check_finite(path, v, lambda k: f"line {vert[k][0]}")
    counts = np.zeros(nf, np.int64)
    flat = []
    for i, (no, tok) in enumerate(face):
        try:
            k = int(tok[0])
            idx = [int(t) for t in tok[1 : 1 + k]]
        except ValueError:
            raise _err(path, f"line {no} is not an OFF face (a count and integer indices)", "re-export it") from None
        if k < 3 or len(idx) < k or len(tok) - 1 - k > _MAX_FACE_EXTRAS:
            raise _err(
                path,
                f"line {no} is not an OFF face of 3 or more vertices ({' '.join(tok)[:60]!r})",
                "re-export it; a duplicated or missing vertex line shifts the faces",
            )
        counts[i] = k
        flat.extend(idx)
    faces = None
    if nf:
        try:
            flat = np.array(flat, dtype=np.int64)
        except OverflowError:  # beyond int64: out of range, whatever the vertex count
            raise _err(
                path, f"has a face index beyond 2**63 but {nv} vertices, so it is corrupt", "re-export it"
            ) from None
        starts = np.cumsum(counts) - counts
        _check_indices(
            path, flat, nv, "faces", lambda k: f"line {face[int(np.searchsorted(starts, k, 'right')) - 1][0]}"
        )
        faces = _fan(counts, flat)
    _check_mesh(path, v, faces)
    return {"vertices": v, "faces": faces}


#: whitespace that ``str.split`` separates on but the fast path does not expect (vertical tab, form feed,
#: the ASCII separators): a file holding any goes through the line-by-line parse
_ODD_SPACE = "\x0b\x0c\x1c\x1d\x1e\x1f"


def _line_token_counts(text):
    """Tokens on each non-blank line of an ASCII ``text`` whose only whitespace is space, tab and newline
    (vectorised: a token starts at a non-blank byte after a blank one or at the start)."""
    b = np.frombuffer(text.encode("ascii"), np.uint8)
    blank = (b == 32) | (b == 9) | (b == 10)
    starts = np.flatnonzero(~blank & np.r_[True, blank[:-1]])
    newlines = np.flatnonzero(b == 10)
    per_line = np.bincount(np.searchsorted(newlines, starts), minlength=len(newlines) + 1)
    return per_line[per_line > 0]


def _regular(text):
    """The usual file at numpy's speed: an ``OFF``/``NOFF``/``COFF``... keyword, three counts, no
    comments, vertex lines of one length (``x y z`` first) and ``3 i j k`` face lines, the counts right,
    the values finite and the indices in range; ASCII, tokens separated by spaces and tabs, lines ending
    in ``\\n`` or ``\\r\\n``.  Anything else (None) goes through the line-by-line parse, which accepts the
    rest and words what is wrong."""
    if "#" in text or not text.isascii() or any(c in text for c in _ODD_SPACE) or not text.strip():
        return None
    if "\r" in text:
        text = text.replace("\r\n", "\n")
        if "\r" in text:
            return None
    per_line = _line_token_counts(text)
    tokens = text.split()
    if not len(per_line):
        return None
    # the counts on the keyword's line or alone on the next
    if per_line[0] == 4:
        pos = 1
    elif per_line[0] == 1 and len(per_line) > 1 and per_line[1] == 3:
        pos = 2
    else:
        return None
    key, counts = _KEYWORD.fullmatch(tokens[0]), tokens[1:4]
    if not key or key.group(2) or key.group(3) or not all(c.isdigit() for c in counts):
        return None
    nv, nf = int(counts[0]), int(counts[1])
    if nv == 0 or len(per_line) != pos + nv + nf:
        return None
    k = int(per_line[pos])
    if k < 3 or not (per_line[pos : pos + nv] == k).all() or not (per_line[pos + nv :] == 4).all():
        return None
    vt, ft = tokens[4 : 4 + nv * k], tokens[4 + nv * k :]
    if ft[::4].count("3") != nf:  # every face line "3 i j k"
        return None
    try:
        v = np.array(vt, dtype=np.float64).reshape(nv, k)[:, :3].copy()
        f = np.array(ft, dtype=np.int64).reshape(nf, 4)[:, 1:].copy() if nf else None
    except (ValueError, OverflowError):
        return None
    if not np.isfinite(v).all() or (f is not None and (f.min() < 0 or f.max() >= nv)):
        return None
    return v, f

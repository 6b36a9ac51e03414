# SPDX-License-Identifier: GPL-3.0-or-later
"""The OFF reader's fast path (token counts per line from the bytes) reads every file it takes exactly as
the line-by-line parse does, and leaves every unusual one to it: each variant below is read once as it
is and once with a comment line added (a comment always sends a file through the line-by-line parse),
and the two readings (or refusals) must agree."""

import random

import numpy as np
import pytest

from fairspline.core.errors import FairsplineError
from fairspline.io.off import _read_off, _regular

BASE = "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0.5\n3 0 1 2\n3 1 3 2\n"
VARIANTS = [
    BASE,
    BASE.replace("\n", "\r\n"),
    BASE.replace("OFF\n4 2 0", "OFF 4 2 0"),
    BASE.replace("OFF\n", "COFF\n").replace("0 0 0\n", "0 0 0 1 2 3 4\n", 1),  # uneven vertex lines
    "COFF\n4 2 0\n"
    + "".join(f"{x} {y} {z} 255 0 0 255\n" for x, y, z in ((0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 1)))
    + "3 0 1 2\n3 1 3 2\n",
    BASE.replace(" 1 2\n", "\t1\t2 \n"),
    BASE.replace("1 0 0\n", "1 0 0\n\n  \n"),  # blank lines inside
    BASE.replace("3 1 3 2", "4 1 3 2 0"),  # a quad
    BASE.replace("3 1 3 2", "3 1 3 9"),  # an index out of range
    BASE.replace("3 1 3 2", "3 1 3 -1"),
    BASE.replace("1 1 0.5", "1 1 nan"),
    BASE.replace("1 1 0.5", "1 1 1e400"),
    BASE.replace("1 1 0.5", "1 1 0_5"),
    BASE.replace("1 1 0.5", "1\x0b1 0.5"),  # a vertical tab: whitespace to str.split
    BASE.replace("1 1 0.5", "1\r1 0.5"),  # a lone carriage return
    BASE.replace("1 1 0.5", "1 1 0.5\r "),
    BASE.replace("1 1 0.5", "1\xa01 0.5"),  # no-break space: not ASCII
    BASE.replace("4 2 0", "4 3 0"),
    BASE.replace("4 2 0", "5 2 0"),
    BASE.replace("4 2 0", "4 2"),
    BASE.replace("3 0 1 2", "03 0 1 2"),
    BASE.replace("3 0 1 2", "3 0 1 99999999999999999999"),
    BASE + "3 0 1 2\n",
    BASE[:-10],
    "",
    "OFF\n",
]


def _read(tmp_path, text, name):
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    try:
        r = _read_off(str(path))
    except FairsplineError as e:
        return ("refused", str(e).split(": ", 1)[1])  # the message without the path
    return ("read", r["vertices"], r["faces"])


def _same(a, b):
    if a[0] != b[0]:
        return False
    if a[0] == "refused":
        return a[1] == b[1]
    return np.array_equal(a[1], b[1]) and (
        (a[2] is None and b[2] is None) or (a[2] is not None and b[2] is not None and np.array_equal(a[2], b[2]))
    )


def _mutants(n=300, seed=3):
    rng = random.Random(seed)
    pieces = list(" \t\n\r\x0b#0123456789.-e") + ["\r\n", "3 ", "nan", "\n\n"]
    out = []
    for _ in range(n):
        s = list(BASE)
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(s) + 1)
            if rng.random() < 0.5:
                s.insert(i, rng.choice(pieces))
            elif s:
                del s[min(i, len(s) - 1)]
        out.append("".join(s))
    return out


@pytest.mark.parametrize("k", range(len(VARIANTS)))
def test_fast_path_reads_as_the_line_parse(tmp_path, k):
    text = VARIANTS[k]
    assert _same(_read(tmp_path, text, "a.off"), _read(tmp_path, text + "# a comment\n", "b.off"))


def test_fast_path_agrees_on_mutated_files(tmp_path):
    fast = 0
    for k, text in enumerate(_mutants()):
        fast += _regular(text) is not None
        assert _same(_read(tmp_path, text, f"a{k}.off"), _read(tmp_path, text + "\n# c\n", f"b{k}.off")), repr(text)
    assert fast > 20  # the fast path did take many of them


def test_the_usual_file_takes_the_fast_path():
    v, f = _regular(BASE)
    assert v.shape == (4, 3) and f.tolist() == [[0, 1, 2], [1, 3, 2]]
    assert _regular(BASE.replace("\n", "\r\n")) is not None
    assert _regular("# c\n" + BASE) is None

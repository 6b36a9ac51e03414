# SPDX-License-Identifier: GPL-3.0-or-later
"""Files nobody checked: the OBJ, OFF and STL parsers against pymeshlab's loaders on good files and
against hand-made truths, the crafted files that crashed pymeshlab refused in one line (in a
subprocess, so that a crash shows as a signal), corrupt archives, non-real dtypes, outputs a format
cannot hold, and coordinates the fits cannot square."""

import glob
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fairspline import FairsplineError, io
from fairspline.app import catalogue, jobs

FUZZ = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "fuzz")


def _one_line_error(path, fn=io.read_scan):
    with pytest.raises(FairsplineError) as ei:
        fn(path)
    msg = str(ei.value)
    assert os.fspath(path) in msg and "\n" not in msg
    return msg


def test_crafted_off_files_are_refused_without_a_crash():
    """Out-of-range, huge, negative and int64-overflowing face indices, a face list past the data and a
    duplicated vertex line: pymeshlab's OFF loader corrupted its heap on these (SIGSEGV, SIGABRT)."""
    paths = sorted(glob.glob(os.path.join(FUZZ, "off_*.off")))
    assert len(paths) >= 6
    code = (
        "import json, sys\n"
        "from fairspline import io, FairsplineError\n"
        "out = {}\n"
        "for p in sys.argv[1:]:\n"
        "    try:\n"
        "        io.read_scan(p); out[p] = 'loaded'\n"
        "    except FairsplineError as e:\n"
        "        out[p] = str(e)\n"
        "print(json.dumps(out))\n"
    )
    r = subprocess.run([sys.executable, "-c", code, *paths], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"rc {r.returncode}: {r.stderr[-500:]}"
    out = json.loads(r.stdout)
    for p in paths:
        assert out[p].startswith(p + ": ") and "\n" not in out[p], out[p]
    assert "vertex 3 (line 6)" in out[os.path.join(FUZZ, "off_index_at_count.off")]
    assert "vertex 1000000" in out[os.path.join(FUZZ, "off_huge_index.off")]
    assert "duplicated" in out[os.path.join(FUZZ, "off_duplicated_vertex_line.off")]
    assert "truncated" in out[os.path.join(FUZZ, "off_faces_past_data.off")]


@pytest.fixture(scope="module")
def pymeshlab_files(tmp_path_factory):
    """Good files from pymeshlab: its sample OBJs and, written by pymeshlab from one of them, OFF, binary
    and ASCII STL."""
    pymeshlab = pytest.importorskip("pymeshlab")
    d = os.path.join(os.path.dirname(pymeshlab.__file__), "tests", "sample_meshes")
    files = [os.path.join(d, n) for n in ("bunny.obj", "cube.obj", "airplane.obj", "cow.obj", "bunny10k_textured.obj")]
    files = [f for f in files if os.path.isfile(f)]
    out = tmp_path_factory.mktemp("peer")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(files[-1])
    for name, kw in (("b.off", {}), ("b.stl", {}), ("ba.stl", {"binary": False})):
        ms.save_current_mesh(str(out / name), **kw)
        files.append(str(out / name))
    return files


def test_parsers_read_what_pymeshlab_reads(pymeshlab_files):
    import pymeshlab

    assert len(pymeshlab_files) >= 5
    for p in pymeshlab_files:
        s = io.read_scan(p)
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(p)
        m = ms.current_mesh()
        assert np.array_equal(s["vertices"], m.vertex_matrix()), p
        assert np.array_equal(s["faces"], m.face_matrix()), p


def test_obj_off_stl_by_hand(tmp_path):
    quad_v = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]]
    p = tmp_path / "q.obj"
    p.write_text(
        "# comment\nmtllib m.mtl\no q\nv 0 0 0\nv 1 0 0\nv 1 1 0 0.5 0.5 0.5\nv 0 1 0\nv 2 0 0\nvt 0 0\n"
        "f 1/1 2/1 3/1 4/1\nf -4 -1 -3 # relative\nl 1 2 3\n"
    )
    s = io.read_scan(p)
    assert np.array_equal(s["vertices"], quad_v)
    assert s["faces"].tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]  # fan from the first vertex
    assert s["edges"].tolist() == [[0, 1], [1, 2]]  # a polyline of 3 vertices
    p = tmp_path / "q.off"
    p.write_text(
        "COFF 5 2 0\n# c\n0 0 0 1 2 3 4\n1 0 0 1 2 3 4\n1 1 0 1 2 3 4\n0 1 0 1 2 3 4\n2 0 0 1 2 3 4\n"
        "4 0 1 2 3 255 0 0\n3 1 4 2\n"
    )
    s = io.read_scan(p)
    assert np.array_equal(s["vertices"], quad_v) and s["faces"].tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    p = tmp_path / "t.stl"  # two triangles sharing an edge: 4 vertices, in the order of first appearance
    tri = "facet normal 0 0 1\nouter loop\nvertex {}\nvertex {}\nvertex {}\nendloop\nendfacet\n"
    p.write_text(
        "solid t\n" + tri.format("0 0 0", "1 0 0", "0 1 0") + tri.format("1 0 0", "1 1 0", "0 1 0") + "endsolid t\n"
    )
    s = io.read_scan(p)
    assert s["vertices"].tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    assert s["faces"].tolist() == [[0, 1, 2], [1, 3, 2]]
    b = tmp_path / "t_bin.stl"  # binary, with a header that starts with "solid" as some exporters write
    rec = np.zeros(2, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    rec["v"] = [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]]
    b.write_bytes(b"solid but binary".ljust(80) + np.uint32(2).tobytes() + rec.tobytes())
    s2 = io.read_scan(b)
    assert np.array_equal(s2["vertices"], s["vertices"]) and np.array_equal(s2["faces"], s["faces"])


@pytest.mark.parametrize(
    "ext, text, match",
    [
        (".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", "3 or more vertices"),
        (".off", "OFF\n3 1 0\n0 0 0\n1 0 nan\n0 1 0\n3 0 1 2\n", "non-finite"),
        (".off", "4OFF\n1 0 0\n0 0 0 0\n", "dimensions"),
        (".off", "OFF\n-3 1 0\n", "bad OFF header"),
        (".obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\n", "refers to v 3"),
        (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", "refers to v"),
        (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/5 2 3\n", "refers to vt 5"),
        (".obj", "v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
        (".obj", "v 0 0 0\n%% 1 2\n", "not valid OBJ"),
        (
            ".stl",
            "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n",
            "well formed",
        ),
        (
            ".stl",
            "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1e39 0 0\nendloop\n"
            "endfacet\nendsolid\n",
            "non-finite",
        ),  # beyond single precision
    ],
)
def test_bad_mesh_text_is_one_line(tmp_path, ext, text, match):
    p = tmp_path / ("bad" + ext)
    p.write_text(text)
    assert match in _one_line_error(p)


def test_binary_stl_size_must_match_its_count(tmp_path):
    rec = np.zeros(3, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    p = tmp_path / "b.stl"
    p.write_bytes(b"x".ljust(80) + np.uint32(3).tobytes() + rec.tobytes()[:-10])
    assert "truncated" in _one_line_error(p)
    p.write_bytes(b"x".ljust(80) + np.uint32(3).tobytes() + rec.tobytes() + b"junk")
    assert "bytes more" in _one_line_error(p)


def test_damaged_deflate_stream_is_a_clear_error(tmp_path):
    """A flipped bit in a compressed .npz: zipfile's CRC check or zlib's decompressor, never a traceback."""
    np.savez_compressed(tmp_path / "h.npz", z=np.random.default_rng(0).random((20, 20)))
    data = (tmp_path / "h.npz").read_bytes()
    start = data.index(b"z.npy") + len(b"z.npy") + 10
    kinds = set()
    for k in range(start, start + 600, 5):
        b = bytearray(data)
        b[k] ^= 0x24
        p = tmp_path / "bad.npz"
        p.write_bytes(bytes(b))
        try:
            io.read_scan(p)
        except FairsplineError as e:
            assert str(p) in str(e) and "\n" not in str(e)
            kinds.add("zlib" if "Error -3" in str(e) or "decompress" in str(e) else "other")
    assert "zlib" in kinds  # the case that was an internal error (zlib.error), not only the CRC check


@pytest.mark.parametrize("dtype", [np.complex128, np.complex64])
def test_complex_height_field_is_refused_by_dtype(tmp_path, dtype):
    p = tmp_path / "c.npy"
    np.save(p, (np.ones((4, 5)) * (1 + 2j)).astype(dtype))
    assert np.dtype(dtype).name in _one_line_error(p)
    q = tmp_path / "c.npz"
    np.savez(q, z=np.ones((4, 5)), spacing=np.complex128(1j))
    assert "complex128" in _one_line_error(q)


def test_outputs_a_format_cannot_hold_are_refused_before_writing(tmp_path):
    t = np.linspace(0, 3, 24)
    poly = io.write_mesh(
        tmp_path / "poly.ply", np.c_[t, np.sin(t), 0 * t], None, edges=np.c_[np.arange(23), np.arange(1, 24)]
    )
    for filt in ("grid", "curve"):
        out = tmp_path / f"{filt}.stl"
        with pytest.raises(FairsplineError, match="STL"):
            jobs.run_file(catalogue.get(filt), poly, out)
        assert not out.exists()
    assert sorted(os.listdir(tmp_path)) == ["poly.ply"]
    with pytest.raises(FairsplineError, match="real numbers, got dtype complex128"):
        io.write_mesh(tmp_path / "c.ply", np.ones((3, 3)) * 1j, [[0, 1, 2]])
    with pytest.raises(FairsplineError, match="single precision"):
        io.write_mesh(tmp_path / "big.stl", [[0, 0, 0], [1e39, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert sorted(os.listdir(tmp_path)) == ["poly.ply"]


def _sheet_obj(path, z_at_5):
    n = 12
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v = np.c_[i.ravel(), j.ravel(), 0.1 * np.sin(i.ravel())].astype(float)
    v[5, 2] = z_at_5
    f = [[a, a + n, a + 1] for a in range(n * (n - 1)) if a % n != n - 1]
    f += [[a + 1, a + n, a + n + 1] for a in range(n * (n - 1)) if a % n != n - 1]
    return io.write_mesh(path, v, np.array(f))


@pytest.mark.parametrize("z", [1e20, 1e29])
def test_one_huge_coordinate_is_no_internal_error(tmp_path, z):
    """It was "LinAlgError: Singular matrix" from the lattice labelling: now a result or one line."""
    src = _sheet_obj(tmp_path / "s.obj", z)
    for filt in ("grid", "surface"):
        try:
            jobs.run_file(catalogue.get(filt), src, tmp_path / f"{filt}.ply")
        except FairsplineError as e:
            assert "\n" not in str(e)
        else:
            assert len(io.read_scan(tmp_path / f"{filt}.ply")["vertices"])


def test_range_guard_and_degenerate_systems():
    from fairspline.scan.shared import _as_vertices

    with pytest.raises(FairsplineError, match="span 1e\\+200"):
        _as_vertices([[0, 0, 0], [1e200, 0, 0], [0, 1, 0]])
    with pytest.raises(FairsplineError, match="real numbers, got dtype complex128"):
        _as_vertices(np.ones((3, 3)) * 1j)
    assert _as_vertices([[0, 0, 1e29], [1, 0, 1e29], [0, 1, 1e29]]).shape == (3, 3)  # far off is fine
    with pytest.raises(FairsplineError, match="^the data is degenerate: .*Singular matrix"):
        with jobs._degenerate_is_bad_input():
            np.linalg.solve(np.ones((2, 2)), np.ones(2))  # a real singular system


def test_whole_file_and_line_by_line_parses_agree(pymeshlab_files, tmp_path):
    """OBJ and OFF read the usual file whole with numpy; one line outside that usual form (an ``o``
    statement, a comment) sends the same data through the line-by-line parse: the same mesh."""
    from fairspline.io import obj, off

    for p in pymeshlab_files:
        ext = os.path.splitext(p)[1]
        if ext not in (".obj", ".off"):
            continue
        text = open(p).read()
        mod = obj if ext == ".obj" else off
        if mod._regular(text) is None:
            continue
        other = tmp_path / ("lines" + ext)
        other.write_text(text.replace("\n", "\no object\n", 1) if ext == ".obj" else text + "# end\n")
        assert mod._regular(other.read_text()) is None
        a, b = io.read_scan(p), io.read_scan(other)
        assert np.array_equal(a["vertices"], b["vertices"]) and np.array_equal(a["faces"], b["faces"]), p
    rng = np.random.default_rng(3)
    v, f = rng.random((50, 3)), rng.integers(0, 50, (40, 3))
    text = "NOFF\n50 40 0\n" + "".join("%r %r %r 0 0 1\n" % tuple(map(float, r)) for r in v)
    text += "".join("3 %d %d %d\n" % tuple(r) for r in f)
    assert off._regular(text) is not None
    for name, t in (("whole.off", text), ("lines.off", text + "# end\n")):
        (tmp_path / name).write_text(t)
        s = io.read_scan(tmp_path / name)
        assert np.array_equal(s["vertices"], v) and np.array_equal(s["faces"], f), name

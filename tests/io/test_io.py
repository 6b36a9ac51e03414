# SPDX-License-Identifier: GPL-3.0-or-later
"""io: readers against pymeshlab, every bad file a FairsplineError naming the path, atomic writes."""

import os

import numpy as np
import pytest

from fairspline import io
from fairspline.core.errors import FairsplineError


def _raises_with_path(path, fn=io.read_scan, match=None):
    with pytest.raises(FairsplineError) as ei:
        fn(str(path))
    assert str(path) in str(ei.value)
    if match:
        assert match in str(ei.value)
    return str(ei.value)


def test_face000_ply_matches_pymeshlab(face000_path):
    import pymeshlab

    s = io.read_scan(face000_path)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(face000_path)
    m = ms.current_mesh()
    assert np.array_equal(s["vertices"], m.vertex_matrix())
    assert np.array_equal(s["faces"], m.face_matrix())
    cam = s["camera"]
    assert cam["focal"] == pytest.approx(14.3802, abs=1e-3)
    assert tuple(cam["viewport"]) == (640, 480) and tuple(cam["center"]) == (320, 240)


def test_obj_via_pymeshlab(bunny_path):
    s = io.read_scan(bunny_path)
    assert s["vertices"].shape[1] == 3 and s["faces"].shape[1] == 3 and s["format"] == "obj"


def test_ply_ascii_polygons_and_edges(tmp_path, make_samples, samples):
    p = tmp_path / "quad.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n4 0 1 2 3\n3 1 4 2\n"
    )
    s = io.read_scan(p)
    assert s["faces"].tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    pr = io.read_scan(samples["profile"]["ply"])
    assert np.array_equal(pr["edges"], samples["profile"]["edges"]) and pr["faces"] is None
    assert len(io.read_scan(samples["profile"]["table2"])["vertices"]) == 10


def test_written_ply_readable_by_pymeshlab(tmp_path):
    import pymeshlab

    v = np.random.default_rng(0).random((20, 3))
    f = np.array([[0, 1, 2], [2, 3, 4]])
    col = np.tile([255, 0, 0, 255], (20, 1)).astype(np.uint8)
    q = np.arange(20.0)
    out = io.write_mesh(
        tmp_path / "m.ply",
        v,
        f,
        vertex_colors=col,
        vertex_quality=q,
        attributes={"mean curvature": np.linspace(0, 1, 20)},
    )
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(out)
    m = ms.current_mesh()
    assert np.allclose(m.vertex_matrix(), v) and np.array_equal(m.face_matrix(), f)
    assert np.allclose(m.vertex_scalar_array(), q)
    assert np.allclose(m.vertex_color_matrix()[:, 0], 1.0)
    back = io.read_scan(out)
    assert np.allclose(back["vertex_properties"]["mean_curvature"], np.linspace(0, 1, 20), atol=1e-6)
    for ext in ("obj", "stl"):
        o = io.write_mesh(tmp_path / f"m.{ext}", v, f, vertex_colors=col)
        assert len(io.read_scan(o)["faces"]) == 2


# ---------------------------------------------------------------- bad files


def test_missing_empty_unknown(tmp_path):
    _raises_with_path(tmp_path / "nope.ply", match="no such file")
    e = tmp_path / "empty.ply"
    e.write_bytes(b"")
    _raises_with_path(e, match="empty")
    u = tmp_path / "scan.xyz3"
    u.write_text("1 2 3\n")
    _raises_with_path(u, match="unknown scan format")
    _raises_with_path(tmp_path, fn=lambda p: io.read_scan(p + ".ply"))


def _binary_ply(nv, nf, body):
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    return head.encode() + body


def test_truncated_and_overdeclared_ply(tmp_path, face000_path):
    data = open(face000_path, "rb").read()
    t = tmp_path / "truncated.ply"
    t.write_bytes(data[: len(data) // 2])
    _raises_with_path(t, match="truncated")
    v = np.zeros((10, 3), "<f4").tobytes()
    over = tmp_path / "over.ply"
    over.write_bytes(_binary_ply(20, 0, v))  # declares 20 vertices, holds 10
    _raises_with_path(over, match="truncated")
    hdr = tmp_path / "noheader.ply"
    hdr.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    _raises_with_path(hdr, match="end_header")
    asc = tmp_path / "short.ply"
    asc.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n1 1 1\n"
    )
    _raises_with_path(asc, match="truncated")


def test_binary_garbage_with_valid_header(tmp_path):
    rng = np.random.default_rng(7)
    g = tmp_path / "garbage.ply"
    g.write_bytes(_binary_ply(100, 50, rng.integers(0, 256, 100 * 12 + 50 * 13, dtype=np.uint8).tobytes()))
    _raises_with_path(g)
    g2 = tmp_path / "garbage_idx.ply"
    body = np.ones((3, 3), "<f4").tobytes() + (b"\x03" + np.array([0, 1, 99], "<i4").tobytes())
    g2.write_bytes(_binary_ply(3, 1, body))
    _raises_with_path(g2, match="outside")
    for ext in ("obj", "off", "stl", "ptx", "asc", "npy", "npz"):
        p = tmp_path / f"garbage.{ext}"
        p.write_bytes(b"\x00\x01" + rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
        _raises_with_path(p)


def test_ptx_header_must_match_body(tmp_path, samples):
    good = open(samples["sheet"]["ptx"]).read().splitlines()
    s = io.read_scan(samples["sheet"]["ptx"])
    assert s["shape"] == (48, 32) and s["valid"].sum() == samples["sheet"]["mask"].sum()
    short = tmp_path / "short.ptx"
    short.write_text("\n".join(good[:-5]) + "\n")
    _raises_with_path(short, match="truncated")
    bad = tmp_path / "bad.ptx"
    bad.write_text("\n".join(["40", "32"] + good[2:]) + "\n")  # header says fewer points than the body
    _raises_with_path(bad, match="more points")


def test_heightfield_files_errors(tmp_path):
    p = tmp_path / "wrong.npz"
    np.savez(p, elevation=np.zeros((4, 4)))
    msg = _raises_with_path(p)
    assert "'z'" in msg and "'heights'" in msg
    q = tmp_path / "oned.npy"
    np.save(q, np.zeros(5))
    _raises_with_path(q, match="2-D")
    a = tmp_path / "bad.asc"
    a.write_text("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5\n")
    _raises_with_path(a, match="2 rows x 3 columns")
    b = tmp_path / "nohdr.asc"
    b.write_text("ncols 3\nnrows 2\n1 2 3\n4 5 6\n")
    _raises_with_path(b, match="cellsize")
    np.savez(tmp_path / "ok.npz", heights=np.ones((3, 4)), spacing=2.0)
    hf = io.read_scan(tmp_path / "ok.npz")
    assert hf["heightfield"]["spacing"] == (2.0, 2.0)


# ---------------------------------------------------------------- writing

V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
F = np.array([[0, 1, 2]])


def test_atomic_write_leaves_no_temp_files(tmp_path):
    out = tmp_path / "out.ply"
    io.write_mesh(out, V, F)
    assert sorted(os.listdir(tmp_path)) == ["out.ply"]
    with pytest.raises(FairsplineError):  # bad data: fails after the checks, before any file appears
        io.write_mesh(tmp_path / "bad.ply", V, F, vertex_quality=[1.0])
    assert sorted(os.listdir(tmp_path)) == ["out.ply"]


def test_overwrite_rule(tmp_path):
    out = tmp_path / "out.stl"
    io.write_mesh(out, V, F)
    before = out.read_bytes()
    with pytest.raises(FairsplineError, match="overwrite"):
        io.write_mesh(out, V + 1, F)
    assert out.read_bytes() == before
    io.write_mesh(out, V + 1, F, overwrite=True)
    assert out.read_bytes() != before


def test_refuses_to_overwrite_input_or_link(tmp_path):
    src = tmp_path / "scan.ply"
    io.write_mesh(src, V, F)
    with pytest.raises(FairsplineError, match="input"):
        io.write_mesh(src, V, F, overwrite=True, input_paths=[src])
    link = tmp_path / "link.ply"
    os.symlink(src, link)
    with pytest.raises(FairsplineError, match="input"):
        io.write_mesh(link, V, F, overwrite=True, input_paths=[str(src)])
    hard = tmp_path / "hard.ply"
    os.link(src, hard)
    with pytest.raises(FairsplineError, match="input"):
        io.write_mesh(hard, V, F, overwrite=True, input_paths=[str(src)])


def test_unwritable_folder_and_bad_extension(tmp_path):
    afile = tmp_path / "file"
    afile.write_text("x")
    _raises_with_path(afile / "out.ply", fn=lambda p: io.write_mesh(p, V, F))
    _raises_with_path(tmp_path / "missing" / "out.ply", fn=lambda p: io.write_mesh(p, V, F))
    _raises_with_path(tmp_path / "out.xyz", fn=lambda p: io.write_mesh(p, V, F))
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            _raises_with_path(ro / "out.ply", fn=lambda p: io.write_mesh(p, V, F))
        finally:
            ro.chmod(0o700)

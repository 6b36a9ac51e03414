# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 6: fuzzing the scan readers.  Random truncations, byte flips and insertions of valid PLY
(written by fairspline, and face000's header), PTX, NPZ/NPY, ASC and OBJ files: ``read_scan`` either
returns a valid scan or raises FairsplineError — never another exception, never a crash.

OBJ went through pymeshlab, whose loader can abort the whole process on corrupt text; io parses it
itself now, and the OBJ case still runs in a subprocess so that a regression shows as a failure, not a
dead test run.  Bounded: max_examples per format, well under 30 s in all.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fairspline import FairsplineError, io


def _valid(scan):
    v = scan["vertices"]
    assert v.ndim == 2 and v.shape[1] == 3 and len(v) > 0
    valid = scan["valid"]
    assert valid.shape == (len(v),) and valid.any()
    assert np.all(np.isfinite(v[valid]))
    for key in ("faces", "edges"):
        a = scan.get(key)
        if a is not None and len(a):
            assert a.min() >= 0 and a.max() < len(v)


@pytest.fixture(scope="module")
def originals(tmp_path_factory, make_samples):
    d = tmp_path_factory.mktemp("fuzz_src")
    rng = np.random.default_rng(0)
    v = rng.random((40, 3))
    f = rng.integers(0, 40, (30, 3))
    out = {}
    io.write_mesh(
        d / "w.ply",
        v,
        f,
        vertex_colors=rng.random((40, 3)),
        vertex_quality=rng.random(40),
        attributes={"k": rng.random(40)},
    )
    out["ply"] = ("ply", (d / "w.ply").read_bytes())
    io.write_mesh(d / "e.ply", v, None, edges=np.c_[np.arange(39), np.arange(1, 40)])
    out["ply_edges"] = ("ply", (d / "e.ply").read_bytes())
    asc = (
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"
    )
    out["ply_ascii"] = ("ply", asc.encode())
    try:  # face000's header (camera element, flags, quality) with the start of its body
        from fairspline.io.sample_data import face000_path

        data = open(face000_path(), "rb").read()
        end = data.index(b"end_header\n") + len(b"end_header\n")
        head = (
            data[:end]
            .replace(b"element vertex 85849", b"element vertex 400")
            .replace(b"element face 166259", b"element face 0")
        )
        assert head != data[:end]
        out["face000"] = ("ply", head + data[end : end + 23 * 4 + 400 * 20])  # camera (23 x 4 bytes), 400 vertices
    except (FairsplineError, ValueError):
        pass
    s = make_samples.make_sheet(str(d), nu=12, nv=10)
    out["ptx"] = ("ptx", open(s["ptx"], "rb").read())
    np.savez(d / "h.npz", z=rng.random((5, 6)), spacing=2.0, origin=(1.0, 2.0), nodata=-9999.0)
    out["npz"] = ("npz", (d / "h.npz").read_bytes())
    np.save(d / "h.npy", rng.random((5, 6)))
    out["npy"] = ("npy", (d / "h.npy").read_bytes())
    dem = make_samples.make_dem(str(d))
    out["asc"] = ("asc", open(dem["asc"], "rb").read())
    return out


def _mutate(data, draw):
    b = bytearray(data)
    op = draw(st.sampled_from(["truncate", "flip", "insert", "delete"]))
    i = draw(st.integers(0, max(len(b) - 1, 0)))
    if op == "truncate":
        return bytes(b[:i])
    if op == "flip":
        for _ in range(draw(st.integers(1, 8))):
            j = draw(st.integers(0, len(b) - 1))
            b[j] = draw(st.integers(0, 255))
        return bytes(b)
    if op == "insert":
        return bytes(b[:i]) + draw(st.binary(min_size=1, max_size=24)) + bytes(b[i:])
    return bytes(b[:i]) + bytes(b[i + draw(st.integers(1, 64)) :])


FORMATS = ["ply", "ply_edges", "ply_ascii", "face000", "ptx", "npz", "npy", "asc"]


@pytest.mark.parametrize("name", FORMATS)
def test_read_scan_fuzz(name, originals, tmp_path):
    if name not in originals:
        pytest.skip("face000 not shipped by this pymeshlab")
    ext, data = originals[name]
    _valid(io.read_scan(_write(tmp_path, "orig." + ext, data)))  # the original is valid

    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    @given(st.data())
    def fuzz(d):
        path = _write(tmp_path, "fuzz." + ext, _mutate(data, d.draw))
        try:
            scan = io.read_scan(path)
        except FairsplineError as e:
            msg = str(e)
            assert path in msg and "\n" not in msg.strip()
            return
        _valid(scan)

    fuzz()


def _write(folder, name, data):
    p = os.path.join(folder, name)
    with open(p, "wb") as fh:
        fh.write(data)
    return p


def test_obj_fuzz_in_a_subprocess(tmp_path):
    """pymeshlab aborted (heap corruption, SIGSEGV) on byte-flipped OBJ files before io parsed them itself."""
    rng = np.random.default_rng(1)
    io.write_mesh(
        tmp_path / "w.obj", rng.random((30, 3)), rng.integers(0, 30, (20, 3)), vertex_colors=rng.random((30, 3))
    )
    data = (tmp_path / "w.obj").read_bytes()
    paths = []
    for k in range(90):
        b = bytearray(data)
        op = k % 3
        i = int(rng.integers(0, len(b)))
        if op == 0:
            b = b[:i]
        elif op == 1:
            for j in rng.integers(0, len(b), int(rng.integers(1, 9))):
                b[j] = int(rng.integers(0, 256))
        else:
            b = b[:i] + bytes(rng.integers(0, 256, int(rng.integers(1, 20))).astype(np.uint8)) + b[i:]
        p = tmp_path / f"c{k}.obj"
        p.write_bytes(bytes(b))
        paths.append(str(p))
    code = (
        "import json, sys\n"
        "from fairspline import io, FairsplineError\n"
        "out = {'ok': 0, 'fe': 0, 'other': []}\n"
        f"for p in {paths!r}:\n"
        "    try:\n"
        "        io.read_scan(p); out['ok'] += 1\n"
        "    except FairsplineError:\n"
        "        out['fe'] += 1\n"
        "    except Exception as e:\n"
        "        out['other'].append(p + ': ' + repr(e))\n"
        "print(json.dumps(out))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"the reader crashed the process (rc {r.returncode}): {r.stderr[-500:]}"
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["other"] == [] and out["ok"] + out["fe"] == len(paths)
    assert out["fe"] > 0


@pytest.mark.parametrize("bit", [0x1, 0x20])  # encrypted, compressed patched data
def test_npz_with_a_damaged_zip_flag_is_a_clear_error(tmp_path, bit):
    """zipfile raises RuntimeError / NotImplementedError for these flag bits (the fuzz test met them
    only when np.savez's timestamp put a flag byte under its flip)."""
    np.savez(tmp_path / "h.npz", z=np.arange(12.0).reshape(3, 4))
    data = bytearray((tmp_path / "h.npz").read_bytes())
    k = data.index(b"PK\x01\x02")  # the central directory entry of z.npy: flags at offset 8
    data[k + 8] |= bit
    (tmp_path / "bad.npz").write_bytes(bytes(data))
    with pytest.raises(FairsplineError, match="bad.npz"):
        io.read_scan(tmp_path / "bad.npz")

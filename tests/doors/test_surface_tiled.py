# SPDX-License-Identifier: GPL-3.0-or-later
"""``fairspline surface BIG --tile T [--scheduler ...]``: one height field fitted tile by tile.

Real files of each format (``.npy``, ``.zarr``, GeoTIFF written by tifffile, read back by GDAL where it
is installed), a real Dask scheduler and two workers on 127.0.0.1, and the refusals: each bad input is
exit 2 with one line on stderr, before any output is made.  The fitted height field is checked against
the single-domain fit of the same grid computed here by the engine (and the measured cells against the
data they interpolate).
"""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import fairspline as fs
from fairspline.app import catalogue, tiled
from fairspline.doors import cli

N = (90, 120)  # rows, cols: tiles of 48 give unequal tiles at the edges, holes cross the seams


def _dem():
    y, x = np.mgrid[0 : N[0], 0 : N[1]].astype(float)
    z = 30 + 4 * np.sin(x / 11) + 3 * np.cos(y / 13) + 0.5 * np.sin((x + y) / 7)
    z[40:55, 44:53] = np.nan  # across the seam at 48
    z[10:14, 95:110] = np.nan
    z[70, 5] = np.nan
    return z


@pytest.fixture(scope="module")
def dem():
    return _dem()


def _single_domain(z):
    """The single-domain fit of the height field ``z`` as the tiled job fits it (uniform parameters, the
    surface filter's default alpha) and its values at the cells: (fit, (rows, cols) array)."""
    m = np.isfinite(z)
    fit = fs.interpolate_surface(
        np.nan_to_num(z).T[..., None],
        mask=m.T,
        parameterization="uniform",
        adp=False,
        alpha=catalogue.SURFACE.param("alpha").default,
    )
    return fit, fit.surface(*fit.parameters)[..., 0].T


@pytest.fixture(scope="module")
def whole(dem):
    return _single_domain(dem)


@pytest.fixture(scope="module")
def files(dem, tmp_path_factory):
    d = tmp_path_factory.mktemp("tiled")
    out = {"npy": str(d / "dem.npy")}
    np.save(out["npy"], dem)
    zarr = pytest.importorskip("zarr")
    out["zarr"] = str(d / "dem.zarr")
    a = zarr.open_array(out["zarr"], mode="w", shape=dem.shape, chunks=(32, 32), dtype="f8")
    a[:] = dem
    tifffile = pytest.importorskip("tifffile")
    out["tif"] = str(d / "dem.tif")
    z = np.where(np.isfinite(dem), dem, -9999.0).astype(np.float32)
    tifffile.imwrite(
        out["tif"],
        z,
        extratags=[
            (33550, "d", 3, (5.0, 5.0, 0.0)),
            (33922, "d", 6, (0.0, 0.0, 0.0, 300000.0, 4100000.0, 0.0)),
            (42113, "s", 0, "-9999", True),
        ],
    )
    return out


def _run(args, capsys):
    rc = cli.main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _read(path):
    if path.endswith(".npy"):
        return np.load(path)
    if path.endswith(".zarr"):
        import zarr

        return zarr.open_array(path, mode="r")[:]
    import tifffile

    return tifffile.imread(path)


@pytest.mark.parametrize("fmt", ["npy", "zarr", "tif"])
def test_each_format_in_and_out_equals_the_whole_fit(fmt, files, whole, dem, tmp_path, capsys):
    out = str(tmp_path / f"fair.{fmt}")
    rep = str(tmp_path / "rep.json")
    rc, stdout, err = _run(
        ["surface", files[fmt], "-o", out, "--tile", 48, "--mode", "interpolate", "--report", rep], capsys
    )
    assert rc == 0, err
    assert stdout.startswith(f"wrote {out}: a 90 x 120 height field fitted in 6 tiles of 48 cells")
    got = _read(out)
    assert got.shape == dem.shape and np.isfinite(got).all()
    tol = 1e-4 if fmt == "tif" else 1e-9  # the GeoTIFF input and output are float32
    m = np.isfinite(dem)
    assert np.abs(got[m] - dem[m]).max() < tol * 50  # it interpolates the measured cells
    assert np.abs(got - whole[1]).max() < tol * 50  # and is the single-domain fit, holes too
    r = json.load(open(rep))
    tiling = r["measures"]["tiling"]
    assert tiling["tiles"] == [3, 2] and tiling["executor"] == "in-process"
    assert r["measures"]["filled_samples"] == int((~m).sum())
    assert not os.path.exists(os.path.join(tmp_path, f".fair.{fmt}.tiles"))  # the tile store is gone
    assert not [f for f in os.listdir(tmp_path) if ".tmp." in f]


def test_geotiff_output_keeps_the_georeferencing(files, tmp_path, capsys):
    tifffile = pytest.importorskip("tifffile")
    out = str(tmp_path / "fair.tif")
    rc, _, err = _run(["surface", files["tif"], "-o", out, "--tile", 64, "--mode", "interpolate"], capsys)
    assert rc == 0, err
    with tifffile.TiffFile(out) as tf:
        tags = tf.pages[0].tags
        assert tuple(tags[33550].value[:2]) == (5.0, 5.0)
        assert tuple(tags[33922].value[3:5]) == (300000.0, 4100000.0)
        assert 42113 not in tags  # the fitted field has no holes
    if shutil.which("gdalinfo"):  # GDAL places it where the input was
        info = subprocess.run(["gdalinfo", "-json", out], capture_output=True, text=True, timeout=60)
        gt = json.loads(info.stdout)["geoTransform"]
        assert gt == [300000.0, 5.0, 0.0, 4100000.0, 0.0, -5.0]


def test_mesh_output_and_spline(files, whole, tmp_path, capsys):
    out, net = str(tmp_path / "fair.ply"), str(tmp_path / "net.npz")
    rc, _, err = _run(
        ["surface", files["npy"], "-o", out, "--tile", 40, "--mode", "interpolate", "--spline", net], capsys
    )
    assert rc == 0, err
    mesh = fs.io.read_scan(out)
    assert mesh["vertices"].shape == (N[0] * N[1], 3) and len(mesh["faces"]) == 2 * (N[0] - 1) * (N[1] - 1)
    assert np.abs(mesh["vertices"][:, 2] - whole[1].ravel()).max() < 1e-9
    f = mesh["faces"][0]
    a, b, c = mesh["vertices"][f]
    assert np.cross(b - a, c - a)[2] > 0  # faces up
    assert np.abs(fs.load_spline(net).coefficients - whole[0].surface.coefficients).max() < 1e-9


def test_approximation_to_a_tolerance_or_on_given_segments(files, tmp_path, capsys):
    out = str(tmp_path / "a.npy")
    rep = str(tmp_path / "t.json")
    rc, _, err = _run(["surface", files["npy"], "-o", out, "--tile", 48, "--tolerance", 0.05, "--report", rep], capsys)
    assert rc == 0, err  # to a tolerance: segments and lambda chosen once from a sample of tiles
    m = json.load(open(rep))["measures"]
    z = _dem()
    got, hole = np.load(out), ~np.isfinite(z)
    rms = np.sqrt(np.mean((got[~hole] - z[~hole]) ** 2))
    assert abs(rms - m["rms_error"]) < 1e-6 and rms < 0.05 * 1.05  # the tolerance met, and reported truly
    out = str(tmp_path / "b.npy")
    rc, _, err = _run(
        ["surface", files["npy"], "-o", out, "--tile", 48, "--segments-u", 40, "--segments-v", 30, "--penalty", 0.1],
        capsys,
    )
    assert rc == 0, err
    z = _dem()
    # the job passes segments (u along the columns), the penalty as lambda and the filter's alpha to the
    # engine's tiled fit, which tests/core checks against the single-domain fit
    ref = fs.approximate_surface(
        z.T[..., None],
        segments=(40, 30),
        smoothing=0.1,
        robust=False,
        parameterization="uniform",
        adp=False,
        alpha=catalogue.SURFACE.param("alpha").default,
        tile=48,
    )
    got = np.load(out)
    assert np.abs(got - ref.surface(*ref.parameters)[..., 0].T).max() < 1e-9
    y, x = np.mgrid[0 : N[0], 0 : N[1]].astype(float)
    truth = 30 + 4 * np.sin(x / 11) + 3 * np.cos(y / 13) + 0.5 * np.sin((x + y) / 7)
    hole = ~np.isfinite(z)
    assert np.abs(got[hole] - truth[hole]).max() < 0.5  # the holes filled near the known surface
    assert np.sqrt(np.mean((got[~hole] - z[~hole]) ** 2)) < 0.2


# ----------------------------------------------------------------------------- bad input: exit 2, one line


def _one_line(rc, err, *words):
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fairspline: error: "), err
    for w in words:
        assert w in lines[0], lines[0]


def test_bad_arrays_are_refused(tmp_path, capsys):
    bad = {
        "complex.npy": np.ones((20, 20), complex),
        "flat.npy": np.arange(400.0),
        "text.npy": np.array([["a"] * 20] * 20),
    }
    for name, a in bad.items():
        np.save(tmp_path / name, a)
    out = str(tmp_path / "o.npy")
    rc, _, err = _run(["surface", tmp_path / "complex.npy", "-o", out, "--tile", 8, "--mode", "interpolate"], capsys)
    _one_line(rc, err, "complex")
    rc, _, err = _run(["surface", tmp_path / "flat.npy", "-o", out, "--tile", 8, "--mode", "interpolate"], capsys)
    _one_line(rc, err, "shape (400,)", "2-D")
    rc, _, err = _run(["surface", tmp_path / "text.npy", "-o", out, "--tile", 8, "--mode", "interpolate"], capsys)
    _one_line(rc, err, "not real")
    assert not os.path.exists(out)


def test_output_rules(files, tmp_path, capsys):
    rc, _, err = _run(["surface", files["npy"], "-o", files["npy"], "--tile", 48, "--mode", "interpolate"], capsys)
    _one_line(rc, err, "refusing to overwrite the input")
    rc, _, err = _run(
        ["surface", files["npy"], "-o", tmp_path / "x.csv", "--tile", 48, "--mode", "interpolate"], capsys
    )
    _one_line(rc, err, ".npy", ".zarr")
    existing = tmp_path / "e.npy"
    existing.write_bytes(b"keep")
    rc, _, err = _run(["surface", files["npy"], "-o", existing, "--tile", 48, "--mode", "interpolate"], capsys)
    _one_line(rc, err, "already exists", "--overwrite")
    assert existing.read_bytes() == b"keep"
    rc, _, err = _run(
        ["surface", files["npy"], "-o", tmp_path / "o.npy", "--tile", 48, "--mode", "interpolate", "--resolution", 2],
        capsys,
    )
    _one_line(rc, err, "--resolution", "not used by a tiled fit")


def test_a_mesh_above_the_limit_is_refused_saying_what_to_ask_for(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tiled, "MESH_CELLS", 1000)
    rc, _, err = _run(
        ["surface", files["npy"], "-o", tmp_path / "m.ply", "--tile", 48, "--mode", "interpolate"], capsys
    )
    _one_line(rc, err, "10,800 cells", "-o NAME.npy")
    assert not os.path.exists(tmp_path / "m.ply")


def test_a_geotiff_without_tile_is_told_to_give_it(files, tmp_path, capsys):
    rc, _, err = _run(["surface", files["tif"], "-o", tmp_path / "o.ply"], capsys)
    _one_line(rc, err, "give --tile")


def test_unknown_scheduler_address(files, tmp_path, capsys):
    pytest.importorskip("distributed")
    out = str(tmp_path / "o.npy")
    args = ["surface", files["npy"], "-o", out, "--tile", 48, "--mode", "interpolate", "--scheduler"]
    rc, _, err = _run(args + ["tcp://127.0.0.1:9"], capsys)
    _one_line(rc, err, "cannot reach the Dask scheduler at tcp://127.0.0.1:9")
    rc, _, err = _run(args + ["nonsense://x"], capsys)
    _one_line(rc, err, "nonsense://x")
    rc, _, err = _run(["surface", files["npy"], "-o", out, "--scheduler", "tcp://127.0.0.1:9"], capsys)
    _one_line(rc, err, "give --tile")
    assert not os.path.exists(out)


@pytest.mark.parametrize("fmt,module,extra", [("tif", "tifffile", "geotiff"), ("zarr", "zarr", "zarr")])
def test_missing_extra(files, tmp_path, fmt, module, extra):
    out = str(tmp_path / "o.npy")
    code = (
        f"import sys; sys.modules[{module!r}] = None\n"
        "from fairspline.doors.cli import main\n"
        f"sys.exit(main(['surface', {files[fmt]!r}, '-o', {out!r}, '--tile', '48', '--mode', 'interpolate']))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    _one_line(r.returncode, r.stderr, f"pip install fairspline[{extra}]")
    assert not os.path.exists(out)


def test_tile_and_scheduler_stay_out_of_meshlab_and_pymeshlab():
    names = {p.name for p in catalogue.SURFACE.params}
    assert {"tile", "scheduler", "penalty"} == {p.name for p in catalogue.SURFACE.cli_params}
    assert not names & {"tile", "scheduler", "penalty"}
    dumped = {p["name"] for f in json.loads(catalogue.catalogue_json()) for p in f["params"]}
    assert not dumped & {"tile", "scheduler", "penalty"}
    help_text = cli.build_parser()._subparsers._group_actions[0].choices["surface"].format_help()
    assert "--tile" in help_text and "--scheduler" in help_text


# ----------------------------------------------------------------------------- a real Dask cluster


@pytest.mark.parametrize("fmt", ["npy", "tif"])
def test_on_a_dask_cluster(fmt, dask_cluster, files, tmp_path, capsys):
    """The tiles run on the workers (the driver reads each window from the file and hands it to its task),
    and the result is the in-process one."""
    out, rep = str(tmp_path / f"c.{fmt}"), str(tmp_path / "rep.json")
    args = ["surface", files[fmt], "-o", out, "--tile", 32, "--mode", "interpolate", "--report", rep]
    rc, _, err = _run(args + ["--scheduler", dask_cluster.scheduler_address], capsys)
    assert rc == 0, err
    tiling = json.load(open(rep))["measures"]["tiling"]
    assert tiling["executor"] == dask_cluster.scheduler_address
    assert sum(tiling["workers"].values()) == 12  # 3 x 4 tiles of 32, all run on the workers
    assert str(os.getpid()) not in " ".join(tiling["workers"])
    local = str(tmp_path / f"l.{fmt}")
    rc, _, err = _run(["surface", files[fmt], "-o", local, "--tile", 32, "--mode", "interpolate"], capsys)
    assert rc == 0, err
    assert np.abs(_read(out) - _read(local)).max() < 1e-9


# ----------------------------------------------------------------------------- resume


def test_tile_store_keeps_tiles_of_one_plan_only(tmp_path):
    folder = str(tmp_path / ".out.npy.tiles")
    s = tiled.TileStore(folder, {"input": "a", "tile": 48})
    s["0-16_0-16"] = {"mine": np.arange(6.0).reshape(2, 3), "ss": np.float64(2.5)}
    s["0-16_16-30"] = np.ones(3)
    again = tiled.TileStore(folder, {"input": "a", "tile": 48})  # the same plan: a resumed run sees them
    assert sorted(again) == ["0-16_0-16", "0-16_16-30"] and len(again) == 2
    assert np.array_equal(again["0-16_0-16"]["mine"], np.arange(6.0).reshape(2, 3))
    assert float(again["0-16_0-16"]["ss"]) == 2.5 and np.array_equal(again["0-16_16-30"], np.ones(3))
    other = tiled.TileStore(folder, {"input": "a", "tile": 64})  # another plan never reuses a stale tile
    assert len(other) == 0 and "0-16_0-16" not in other
    other.remove()
    assert not os.path.exists(folder)


def test_an_interrupted_run_resumes_its_finished_tiles(files, whole, tmp_path):
    """A run killed after some tiles finished (SIGKILL: nothing of it is cleaned up) is resumed by the same
    command: it takes the finished tiles from the store beside the output and gives the whole fit."""
    import signal
    import time

    big = str(tmp_path / "big.npy")
    np.save(big, np.tile(_dem(), (3, 3)))  # 270 x 360, 100 tiles of 36
    out = str(tmp_path / "fair.npy")
    store = str(tmp_path / ".fair.npy.tiles")
    cmd = [sys.executable, "-m", "fairspline.doors.cli", "surface", big, "-o", out, "--tile", "36"]
    cmd += ["--mode", "interpolate"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120 and p.poll() is None:
        if os.path.isdir(store) and len([f for f in os.listdir(store) if f.endswith(".npz") and ".tmp" not in f]) >= 3:
            break
        time.sleep(0.02)
    assert p.poll() is None, "the run finished before it could be interrupted; give it more tiles"
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert not os.path.exists(out)
    kept = len([f for f in os.listdir(store) if f.endswith(".npz") and ".tmp" not in f])
    assert kept >= 3
    rep = str(tmp_path / "rep.json")
    r = subprocess.run(cmd + ["--report", rep], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    tiling = json.load(open(rep))["measures"]["tiling"]
    assert tiling["resumed"] >= kept
    assert np.abs(np.load(out) - _single_domain(np.load(big))[1]).max() < 1e-8
    assert not os.path.exists(store)

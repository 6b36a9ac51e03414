# SPDX-License-Identifier: GPL-3.0-or-later
r"""One height field bigger than a machine, fitted tile by tile: the file job of ``surface --tile``.

    fairspline surface BIG.npy -o FAIR.npy --tile 2048 --mode interpolate [--scheduler tcp://HOST:PORT]

:func:`fairspline.app.jobs.run_file` hands a job here when ``tile`` is given.  The input is opened lazily
(:class:`fairspline.io.grids.GridFile`: a ``.npy`` memory map, a ``.zarr`` store or a GeoTIFF); its NaN
and nodata cells are the holes.  The fit is the engine's tiled fit (``tile=``, ``client=`` of
:func:`fairspline.interpolate_surface` / :func:`fairspline.approximate_surface`): one control net,
assembled from the tiles' own control points.  A height field's cells are evenly spaced, so the
parameters are uniform (``u_i = i``) and no rows or columns are inserted.

Outputs, by the extension of ``-o``, all checked before any work and never onto the input:

* ``.npy``, ``.zarr``, ``.tif``/``.tiff``: the fitted height field, the surface evaluated at every cell,
  of the input's shape (holes filled), written block by block into a staged file that replaces the
  target only when complete; a GeoTIFF output carries the input's georeferencing;
* ``.ply``, ``.obj``, ``.stl``: the surface as a mesh, one vertex per cell, evaluated tile by tile, up to
  :data:`MESH_CELLS` cells (above, a one-line refusal says to write the height field instead);
* ``--spline``: the control net (``.npz``); ``--report``: the job's report with the tiling (tiles,
  overlap, the seam error bound, each worker's tiles and peak memory).

Progress is reported per tile.  Finished tiles are kept in a hidden folder beside the output
(``.<output>.tiles``, one file per tile under a key of the run's plan), so that a run interrupted
(Ctrl-C, a lost scheduler) resumes where it stopped when run again with the same input and parameters;
the folder is removed once the outputs are written.
"""

from __future__ import annotations

import inspect
import json
import os
import shutil
import time
from collections.abc import MutableMapping

import numpy as np

from ..core.errors import FairsplineError

__all__ = ["run_tiled_file", "TileStore", "MESH_CELLS"]

#: the largest mesh a tiled fit writes (one vertex per cell: about 60 bytes a cell in memory while the file is
#: written, 1 GB here); a bigger grid is written as a height field
MESH_CELLS = 1 << 24
#: the catalogue parameters a tiled fit honours; any other one given is refused (it would be ignored)
HONOURED = ("mode", "alpha", "beta", "degree", "energy", "segments_u", "segments_v")


class TileStore(MutableMapping):
    """Finished tiles in a folder: one ``.npy`` per key, each written atomically (a resumed run reads
    only whole tiles).  The engine's tiled fit skips the tiles it finds here and adds each one it
    finishes.

    Parameters
    ----------
    folder : str
        Made if missing.
    plan : dict
        What decides the tiles (input, shape, parameters); a folder holding another plan's tiles is
        emptied first, so a changed parameter never reuses a stale tile.
    """

    def __init__(self, folder, plan):
        self.folder = folder
        self.plan = json.dumps(plan, sort_keys=True, default=str)
        stamp = os.path.join(folder, "plan.json")
        try:
            with open(stamp) as fh:
                same = fh.read() == self.plan
        except OSError:
            same = False
        if not same and os.path.isdir(folder):
            shutil.rmtree(folder)
        os.makedirs(folder, exist_ok=True)
        if not same:
            with open(stamp + ".tmp", "w") as fh:
                fh.write(self.plan)
            os.replace(stamp + ".tmp", stamp)

    def _path(self, key):
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in str(key))
        return os.path.join(self.folder, safe + ".npz")

    def __getitem__(self, key):
        try:
            with np.load(self._path(key), allow_pickle=False) as z:
                return {k: z[k] for k in z.files} if len(z.files) > 1 or z.files[0] != "value" else z["value"]
        except (OSError, ValueError, KeyError):
            raise KeyError(key) from None

    def __setitem__(self, key, value):
        path = self._path(key)
        tmp = path + ".tmp.npz"
        arrays = {str(k): np.asarray(v) for k, v in value.items()} if isinstance(value, dict) else {"value": value}
        np.savez(tmp, **arrays)
        os.replace(tmp, path)

    def __delitem__(self, key):
        try:
            os.unlink(self._path(key))
        except FileNotFoundError:
            raise KeyError(key) from None

    def __iter__(self):
        for f in sorted(os.listdir(self.folder)):
            if f.endswith(".npz") and ".tmp" not in f:
                yield f[:-4]

    def __len__(self):
        return sum(1 for _ in self)

    def remove(self):
        shutil.rmtree(self.folder, ignore_errors=True)


def _refuse_unhonoured(filt, given, png, checked):
    stray = sorted(k for k in given if k not in HONOURED)
    if stray:
        flags = ", ".join("--" + k.replace("_", "-") for k in stray)
        raise FairsplineError(
            f"{flags}: not used by a tiled fit (a height field fitted on its own cells, with uniform "
            "parameters and no inserted rows); leave it out, or fit without --tile"
        )
    if checked["mode"] == "fill":
        raise FairsplineError("--mode fill patches a mesh's holes; a tiled fit takes --mode interpolate or approximate")
    if png:
        raise FairsplineError("--png renders a mesh held in memory; a tiled fit writes no picture (leave --png out)")


def _segments(checked, shape):
    nu, nv = shape
    su, sv = checked["segments_u"], checked["segments_v"]
    if not (su or sv):
        raise FairsplineError(
            "a tiled approximation needs its segments: give --segments-u and/or --segments-v (and --penalty "
            "for the energy's weight), or --mode interpolate"
        )
    return (su or max(1, sv * (nu - 1) // (nv - 1)), sv or max(1, su * (nv - 1) // (nu - 1)))


def _engine_grid(hf, scheduler, tile):
    """What the engine's tiled fit reads: the file as (nu, nv, 1), ``grid[i, j, 0] = z[j, i]``.

    A ``.npy`` is its memory map (a transposed view: nothing is read or copied); other formats are a
    :class:`~fairspline.io.grids.HeightGrid`, and on a cluster a dask array of it, so that each worker
    reads its own window from the file (the graph holds only the path)."""
    from ..io.grids import HeightGrid

    if hf.format == "npy" and hf.nodata is None and not scheduler:
        return hf._array.T[..., None]
    g = HeightGrid(hf)
    if scheduler:
        import dask.array as da

        return da.from_array(g, chunks=(tile, tile, 1), asarray=True, name=f"fairspline-grid-{hf.path}")
    return g


def _evaluate_blocks(fit, rows):
    """(u slice, values (k, nv)) of the surface at the grid's cells, a block of u at a time."""
    try:
        from ..core.tiles import iter_grid_values
    except ImportError:  # an engine without the tiled fit's helpers: the same, by windows of the net
        iter_grid_values = None
    if iter_grid_values is not None:
        for sl, vals in iter_grid_values(fit, rows=rows):
            yield sl, np.asarray(vals)[..., 0]
        return
    t_u, t_v = fit.parameters
    for a in range(0, len(t_u), rows):
        sl = slice(a, min(a + rows, len(t_u)))
        yield sl, fit.surface(t_u[sl], t_v)[..., 0]


def _mesh(fit, hf, rows):
    """The surface as a mesh, one vertex per cell, (vertices, faces): evaluated a block at a time."""
    from ..core.tessellate import grid_faces

    ny, nx = hf.shape
    z = np.empty((ny, nx))
    for sl, vals in _evaluate_blocks(fit, rows):
        z[:, sl] = vals.T
    (sx, sy), (x0, y0) = hf.spacing, hf.origin
    X, Y = np.meshgrid(x0 + sx * np.arange(nx), y0 + sy * np.arange(ny))
    v = np.stack([X, Y, z], -1).reshape(-1, 3)
    f = grid_faces(np.ones((ny, nx), bool))
    # grid_faces winds a (u, v) lattice to face +z; this lattice is (rows = y, cols = x), its transpose, so
    # the winding is flipped, unless a GeoTIFF's rows run south (sy < 0), which flips it back
    return v, (f[:, ::-1].copy() if sx * sy > 0 else f)


def _key(path):
    st = os.stat(path)
    return {"input": os.path.realpath(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def run_tiled_file(
    filt,
    input_path,
    output,
    checked,
    grid,
    *,
    report_path=None,
    png=None,
    spline=None,
    overwrite=False,
    progress=None,
    given=(),
):
    """Fit a height field file tile by tile and write the fitted height field (or mesh), spline and report.

    Parameters
    ----------
    filt : Filter
        The surface filter.
    input_path : str
        ``.npy``, ``.zarr``, ``.tif``/``.tiff`` (:data:`fairspline.io.grids.GRID_FORMATS`).
    output : str
        A height field of :data:`~fairspline.io.grids.GRID_FORMATS` or a mesh of
        :data:`fairspline.io.MESH_FORMATS`.
    checked : dict
        The filter's checked parameters; only :data:`HONOURED` may differ from their defaults.
    grid : dict
        The checked command-line-only parameters: ``tile`` (> 0), ``scheduler``, ``penalty``.
    report_path, spline : str, optional
        A ``.json`` report and an ``.npz`` control net.
    png : str, optional
        Refused: a tiled fit draws no picture.
    overwrite : bool
        Replace existing outputs (never the input).
    progress : callable, optional
        ``progress(fraction, text)``: once per finished tile, then per block written.
    given : dict
        The parameters as the user gave them (to refuse the ones a tiled fit would ignore).

    Returns
    -------
    dict
        The report (:func:`fairspline.app.jobs.report`'s keys; ``measures["tiling"]`` holds the tiling).
    """
    from ..io import MESH_FORMATS, check_output, save_spline, staged_outputs, write_json, write_mesh
    from ..io.grids import GRID_FORMATS, GridFile, check_grid_output, grid_output
    from .jobs import _collect_warnings, _one_blas_thread, report

    t0 = time.perf_counter()
    say = progress or (lambda fraction, text: None)
    if filt.spline != "surface":
        raise FairsplineError(
            f"--tile fits one height field tile by tile; it is an option of the surface filter, not {filt.short}"
        )
    _refuse_unhonoured(filt, given, png, checked)
    inputs = [input_path]
    ext = os.path.splitext(os.fspath(output))[1].lower()
    if ext in GRID_FORMATS:
        check_grid_output(output, overwrite=overwrite, input_paths=inputs)
    elif ext in MESH_FORMATS:
        check_output(output, overwrite=overwrite, input_paths=inputs)
    else:
        raise FairsplineError(
            f"{output}: a tiled fit writes the height field ({', '.join(GRID_FORMATS)}) or a mesh "
            f"({', '.join(MESH_FORMATS)}), not {ext or '(no extension)'!r}"
        )
    for path, kw in ((spline, {"formats": (".npz",)}), (report_path, {"formats": (".json",)})):
        if path:
            check_output(path, overwrite=overwrite, input_paths=inputs, **kw)
    hf = GridFile(input_path)
    ny, nx = hf.shape
    if ext in MESH_FORMATS and hf.size > MESH_CELLS:
        raise FairsplineError(
            f"{output}: a mesh of this {ny} x {nx} grid ({hf.size:,} cells) would need about "
            f"{hf.size * 60 / 2**30:.0f} GB; write the fitted height field instead (-o NAME.npy, .zarr or .tif) "
            f"and mesh windows of it, or fit a grid of at most {MESH_CELLS:,} cells"
        )
    tile = int(grid["tile"])
    scheduler = grid["scheduler"] or None
    mode = checked["mode"]
    segments = _segments(checked, (nx, ny)) if mode == "approximate" else None
    client = None
    if scheduler:
        from .cluster import dask_client

        _, client = dask_client(scheduler)
    notices, others = [], []
    try:
        g = _engine_grid(hf, scheduler, tile)
        plan = dict(
            _key(input_path),
            shape=hf.shape,
            tile=tile,
            mode=mode,
            segments=segments,
            penalty=grid["penalty"],
            **{k: checked[k] for k in ("alpha", "beta", "degree", "energy")},
        )
        store = TileStore(_store_folder(output), plan)
        say(0.0, f"fitting a {ny} x {nx} height field in tiles of {tile}")
        state = {"done": 0}

        def per_tile(done, total):
            state["done"] = done
            say(0.9 * done / max(total, 1), f"tile {done}/{total}")

        from .. import approximate_surface, interpolate_surface

        kw = dict(
            alpha=checked["alpha"],
            beta=checked["beta"],
            degree=checked["degree"],
            energy=checked["energy"],
            parameterization="uniform",
            adp=False,
            tile=tile,
            client=client,
        )
        fit_fn = interpolate_surface if mode == "interpolate" else approximate_surface
        accepted = inspect.signature(fit_fn).parameters
        for name, value in (("tile_progress", per_tile), ("store", store)):
            if name in accepted:
                kw[name] = value
        if mode == "approximate":
            kw.update(segments=segments, smoothing=grid["penalty"], robust=False)
        t1 = time.perf_counter()
        with _collect_warnings(notices, others), _one_blas_thread():
            fit = fit_fn(g, **kw)
        t_fit = time.perf_counter() - t1
    finally:
        if client is not None:
            client.close()
    tiling = dict(getattr(fit, "tiling", None) or {})
    say(0.9, "writing the result")
    rows = max(1, (1 << 22) // max(ny, 1))  # blocks of about 32 MB of float64
    staged = [p for p in (spline, report_path) if p]
    out_dtype = np.float32 if hf.dtype.itemsize <= 4 else np.float64
    written = {}
    with staged_outputs(staged, overwrite=overwrite) as tmps:
        tmp_of = dict(zip(staged, tmps))
        if spline:
            save_spline(tmp_of[spline], fit.surface, overwrite=True, input_paths=inputs)
        if ext in GRID_FORMATS:
            with grid_output(
                output,
                hf.shape,
                out_dtype,
                like=hf,
                chunks=(min(ny, 1024), min(nx, 1024)),
                overwrite=overwrite,
                input_paths=inputs,
            ) as out:
                for sl, vals in _evaluate_blocks(fit, rows):
                    out[:, sl] = vals.T.astype(out_dtype, copy=False)
                    say(0.9 + 0.09 * sl.stop / nx, "writing the height field")
            written = {"name": "height_field", "vertices": hf.size, "faces": 0, "edges": 0}
        else:
            v, f = _mesh(fit, hf, rows)
            write_mesh(output, v, f, overwrite=overwrite, input_paths=inputs)
            written = {"name": "fair_bspline_surface", "vertices": len(v), "faces": len(f), "edges": 0}
        measures = {
            "rms_error": fit.rms_error,
            "segments": list(fit.segments),
            "mode": mode,
            "energy_name": fit.energy_name,
            "energy": fit.energy,
            "grid_shape": [ny, nx],
            "measured_cells": int(hf.size - fit.filled),
            "filled_samples": int(fit.filled),
            "tiling": tiling,
            "resumed_tiles": int(tiling.get("resumed", 0)) if isinstance(tiling, dict) else 0,
            "timings": {"fit": t_fit, "total": time.perf_counter() - t0},
        }
        tiles = tiling.get("tiles")
        measures["summary"] = (
            f"a {ny} x {nx} height field fitted in "
            + (f"{tiles[0] * tiles[1]} tiles" if tiles else "tiles")
            + f" of {tile} cells ({fit.segments[0]} x {fit.segments[1]} segments, overlap "
            f"{tiling.get('overlap', '?')} spans), rms {fit.rms_error:.3g}"
        )
        result = {
            "filter": filt.name,
            "params": dict(checked, **grid),
            "layers": [written],
            "measures": measures,
            "notices": notices,
            "warnings": others,
        }
        rep = report(result, input_path, output, [output], time.perf_counter() - t0)
        rep["layers"] = [dict(written, file=os.path.basename(os.fspath(output)))]
        if report_path:
            write_json(tmp_of[report_path], rep, overwrite=True, input_paths=inputs)
    store.remove()
    say(1.0, "done")
    return rep


def _store_folder(output):
    output = os.path.abspath(os.fspath(output))
    return os.path.join(os.path.dirname(output), "." + os.path.basename(output) + ".tiles")

# SPDX-License-Identifier: GPL-3.0-or-later
r"""One height field bigger than a machine, fitted tile by tile: the file job of ``surface --tile``.

    fairspline surface BIG.npy -o FAIR.npy --tile 2048 --mode interpolate [--scheduler tcp://HOST:PORT]

:func:`fairspline.app.jobs.run_file` runs the job (:func:`fairspline.app.jobs.run_tiled_file`) when
``tile`` is given; this module holds its parts.  The input is opened lazily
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

import json
import os
import shutil
from collections.abc import MutableMapping

import numpy as np

from ..core.errors import FairsplineError

__all__ = ["TileStore", "MESH_CELLS", "HONOURED"]

#: the largest mesh a tiled fit writes (one vertex per cell: about 60 bytes a cell in memory while the file is
#: written, 1 GB here); a bigger grid is written as a height field
MESH_CELLS = 1 << 24
#: a control net of more bytes than this is assembled in a memory map on disk (10^9 cells: 8 GB), not in RAM
NET_IN_MEMORY = 1 << 30
#: the catalogue parameters a tiled fit honours; any other one given is refused (it would be ignored)
HONOURED = ("mode", "tolerance", "alpha", "beta", "degree", "energy", "segments_u", "segments_v")


class TileStore(MutableMapping):
    """Finished tiles in a folder: one ``.npy`` per key, each written atomically (a resumed run reads
    only whole tiles).  The engine's tiled fit (``store=``) takes the tiles it finds here instead of
    solving them and adds each one it finishes.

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
            if f.endswith(".npz") and ".tmp" not in f:  # net.npy, a big net on disk, is no tile
                yield f[:-4]

    def __len__(self):
        return sum(1 for _ in self)

    def remove(self):
        shutil.rmtree(self.folder, ignore_errors=True)


def net_on_disk(folder):
    """The engine's ``out=``: a callable that makes the control net a ``.npy`` memory map in ``folder``.

    Parameters
    ----------
    folder : str
        Where ``net.npy`` goes (the tile store's folder, removed with it).

    Returns
    -------
    callable
        ``make(shape, dtype) -> numpy.memmap``.
    """

    def make(shape, dtype):
        return np.lib.format.open_memmap(os.path.join(folder, "net.npy"), mode="w+", dtype=dtype, shape=tuple(shape))

    return make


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
    """The segments given (one side scaled from the other), or None: then the fit meets the tolerance."""
    nu, nv = shape
    su, sv = checked["segments_u"], checked["segments_v"]
    if not (su or sv):
        return None
    return (su or max(1, sv * (nu - 1) // (nv - 1)), sv or max(1, su * (nv - 1) // (nu - 1)))


def _engine_grid(hf, scheduler, tile):
    """What the engine's tiled fit reads: the file as (nu, nv, 1), ``grid[i, j, 0] = z[j, i]``.

    A ``.npy`` is its memory map (a transposed view: nothing is read or copied); other formats are a
    :class:`~fairspline.io.grids.HeightGrid`.  On a cluster too the driver reads each window and hands it
    to its task: a dask array of the file was tried, and its chunks, shared by the windows of thousands of
    holes, stayed in the workers' memory until the fit ended (past 2 GB a worker on a 10^8-cell DEM)."""
    from ..io.grids import HeightGrid

    if hf.format == "npy" and hf.nodata is None:
        return hf._array.T[..., None]
    return HeightGrid(hf)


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


def _store_folder(output):
    output = os.path.abspath(os.fspath(output))
    return os.path.join(os.path.dirname(output), "." + os.path.basename(output) + ".tiles")

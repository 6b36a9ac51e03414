# SPDX-License-Identifier: GPL-3.0-or-later
"""Grids bigger than memory: height fields opened lazily and written chunk by chunk.

Formats (:data:`GRID_FORMATS`, one module each): ``.npy`` (a memory map, :mod:`fairspline.io.heightfield`),
``.zarr`` (:mod:`fairspline.io.zarr_grid`, the ``zarr`` extra) and GeoTIFF ``.tif``/``.tiff``
(:mod:`fairspline.io.geotiff`, the ``geotiff`` extra).  NaN and nodata cells are the holes.

* :class:`GridFile` is a (rows, cols) height field in a file: slicing it reads that window only, and it
  pickles as its path, so a Dask worker re-opens the file and reads its own tile (a ``numpy.memmap``
  would pickle as its whole data).
* :class:`HeightGrid` is the same file as the (nu, nv, 1) grid the fits take, oriented as
  :func:`fairspline.scan.grid_from_heightfield` orients height fields: ``grid[i, j, 0] = z[j, i]``.
* :func:`grid_output` stages an output grid of the input's shape (a hidden file or folder beside the
  target), yields a writable array to fill window by window, and moves it into place only when every
  window is written; an input is never overwritten.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

import numpy as np

from ..core.errors import FairsplineError
from .base import _err
from .output import OutputExistsError, check_output

__all__ = ["GRID_FORMATS", "GridFile", "HeightGrid", "open_grid", "grid_output", "check_grid_output"]

#: extension -> module that opens it lazily (``open_*``) and creates it for writing (``create_*``)
GRID_FORMATS = (".npy", ".zarr", ".tif", ".tiff")


def _opener(ext):
    if ext == ".npy":
        from .heightfield import open_npy

        return open_npy
    if ext == ".zarr":
        from .zarr_grid import open_zarr

        return open_zarr
    from .geotiff import open_geotiff

    return open_geotiff


class GridFile:
    """A 2-D height field in a file, opened lazily.

    Parameters
    ----------
    path : str or PathLike
        A file of :data:`GRID_FORMATS`.

    Attributes
    ----------
    path, format : str
    shape : (int, int)
        (rows, cols) as stored.
    dtype : numpy.dtype
        As stored.
    nodata : float or None
        The value that marks a hole besides NaN.
    spacing, origin : (float, float)
        Cell size (x, y) and the position of cell (0, 0); a GeoTIFF's y spacing is negative (rows run
        south).
    geotags : list
        A GeoTIFF's georeferencing tags, copied into GeoTIFF outputs.
    """

    def __init__(self, path):
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext not in GRID_FORMATS:
            raise FairsplineError(
                f"{path}: a tiled fit reads {', '.join(GRID_FORMATS)} height fields, not "
                f"{ext or '(no extension)'!r}; convert it (numpy.save, gdal_translate) or fit it without tile"
            )
        if not os.path.exists(path):
            raise FairsplineError(f"{path}: no such file; check the path")
        if ext != ".zarr" and os.path.isdir(path):
            raise FairsplineError(f"{path}: is a folder, not a height field file")
        self.path, self.format = path, ext[1:]
        self._array, meta = _opener(ext)(path)
        shape, dtype = tuple(self._array.shape), np.dtype(self._array.dtype)
        if dtype.kind not in "iuf":
            raise _err(
                path,
                f"holds {dtype} values ({'complex' if dtype.kind == 'c' else 'not real'} numbers), not heights",
                "save the heights as integers or floats",
            )
        if len(shape) != 2 or min(shape) < 4:
            raise _err(
                path,
                f"holds an array of shape {shape}; a height field is a 2-D array (rows, cols) of at least 4 x 4",
                "save z as a 2-D array",
            )
        self.shape, self.dtype = shape, dtype
        self.nodata = meta.get("nodata")
        self.spacing = tuple(float(s) for s in meta.get("spacing", (1.0, 1.0)))
        self.origin = tuple(float(s) for s in meta.get("origin", (0.0, 0.0)))
        self.geotags = list(meta.get("geotags", ()))

    ndim = 2

    @property
    def size(self):
        return self.shape[0] * self.shape[1]

    def __reduce__(self):  # re-opened where it is unpickled (a Dask worker), never shipped as data
        return (GridFile, (self.path,))

    def __getitem__(self, key):
        """The heights of a window as float64, NaN at holes (NaN and nodata cells)."""
        z = np.array(self._array[key], dtype=np.float64)
        if self.nodata is not None:
            z[z == self.nodata] = np.nan
        return z

    def __array__(self, dtype=None, copy=None):
        z = self[:, :]
        return z if dtype is None else z.astype(dtype)

    def __repr__(self):
        return f"GridFile({self.path!r}, shape={self.shape}, dtype={self.dtype})"


class HeightGrid:
    """A :class:`GridFile` as the (nu, nv, 1) grid of the fits, ``grid[i, j, 0] = z[j, i]`` (u along
    the columns, x; v along the rows, y), read lazily by windows."""

    def __init__(self, heights):
        self.heights = heights if isinstance(heights, GridFile) else GridFile(heights)
        rows, cols = self.heights.shape
        self.shape = (cols, rows, 1)
        self.dtype = np.dtype(np.float64)

    ndim = 3

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        key = key + (slice(None),) * (3 - len(key))
        if any(k is Ellipsis for k in key) or len(key) != 3:
            raise IndexError("index a HeightGrid with (u, v[, component]) slices or integers")
        i, j, k = key
        z = self.heights[j, i]  # rows are v, columns u
        z = z.T if z.ndim == 2 else z
        return z[..., None][..., k] if z.ndim == 2 else z[..., None][..., k]

    def __array__(self, dtype=None, copy=None):
        z = self.heights[:, :].T[..., None]
        return z if dtype is None else z.astype(dtype)

    def __reduce__(self):
        return (HeightGrid, (self.heights,))

    def __repr__(self):
        return f"HeightGrid({self.heights.path!r}, shape={self.shape})"


def open_grid(path):
    """Open a height field file lazily (:class:`GridFile`).

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    GridFile
    """
    return GridFile(path)


def check_grid_output(path, *, overwrite=False, input_paths=()):
    """Refuse a grid output that is an input, exists without ``overwrite``, or has another extension.

    Parameters
    ----------
    path : str or PathLike
        ``.npy``, ``.zarr`` (a folder), ``.tif`` or ``.tiff``.
    overwrite, input_paths
        As for :func:`fairspline.io.check_output`.

    Returns
    -------
    str
        The lower-case extension.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".zarr" and os.path.isdir(path):  # check_output refuses folders, and a zarr store is one
        for p in input_paths or ():
            if os.path.realpath(os.fspath(p)) == os.path.realpath(path):
                raise FairsplineError(f"{path}: is the input {p}; refusing to overwrite the input, choose another name")
        if not overwrite:
            raise OutputExistsError(path)
        return ext
    check_output(path, overwrite=overwrite, input_paths=input_paths, formats=GRID_FORMATS)
    return ext


@contextlib.contextmanager
def grid_output(path, shape, dtype, *, like=None, chunks=(1024, 1024), overwrite=False, input_paths=()):
    """Stage an output height field of ``shape``: yield a writable (rows, cols) array; on success the
    staged file (or zarr folder) replaces ``path`` at once, else it is removed.

    Parameters
    ----------
    path : str
        ``.npy``, ``.zarr``, ``.tif`` or ``.tiff``.
    shape : (int, int)
    dtype : numpy dtype
    like : GridFile, optional
        The input: its georeferencing (GeoTIFF tags; spacing and origin) goes into the output.
    chunks : (int, int)
        A zarr output's chunks.
    overwrite, input_paths
        As for :func:`fairspline.io.check_output`.

    Yields
    ------
    array_like
        Assign windows into it (``out[r0:r1, c0:c1] = z``).
    """
    ext = check_grid_output(path, overwrite=overwrite, input_paths=input_paths)
    path = os.path.abspath(os.fspath(path))
    folder = os.path.dirname(path)
    prefix = "." + os.path.basename(path) + ".tmp."
    try:
        if ext == ".zarr":
            tmp = tempfile.mkdtemp(prefix=prefix, suffix=ext, dir=folder)
            shutil.rmtree(tmp)
        else:
            fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=ext, dir=folder)
            os.close(fd)
    except OSError as e:
        raise FairsplineError(
            f"{path}: cannot write in folder {folder} ({e.strerror}); choose a writable folder"
        ) from None
    try:
        if ext == ".npy":
            out = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=tuple(shape))
        elif ext == ".zarr":
            from .zarr_grid import create_zarr

            attrs = {"spacing": list(like.spacing), "origin": list(like.origin)} if like is not None else None
            out = create_zarr(tmp, shape, dtype, chunks, attrs)
        else:
            from .geotiff import create_geotiff

            out = create_geotiff(tmp, shape, dtype, geotags=like.geotags if like is not None else ())
        yield out
        if hasattr(out, "flush"):
            out.flush()
        del out
        os.chmod(tmp, 0o755 if ext == ".zarr" else 0o644)  # mkstemp's 0600 is for the staging only
        if ext == ".zarr":
            _replace_folder(tmp, path, overwrite)
        elif overwrite:
            os.replace(tmp, path)
        else:
            from .output import _place

            try:
                _place(tmp, path)
            except FileExistsError:
                raise OutputExistsError(path) from None
    finally:
        if os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
        elif os.path.exists(tmp):
            os.unlink(tmp)


def _replace_folder(tmp, path, overwrite):
    """Move the staged zarr folder onto ``path``: an old store is renamed aside first and removed after,
    so ``path`` is always either the old store or the whole new one."""
    if not os.path.lexists(path):
        os.rename(tmp, path)
        return
    if not overwrite:
        raise OutputExistsError(path)
    aside = tempfile.mkdtemp(prefix="." + os.path.basename(path) + ".old.", dir=os.path.dirname(path))
    os.rmdir(aside)
    os.rename(path, aside)
    os.rename(tmp, path)
    shutil.rmtree(aside, ignore_errors=True)

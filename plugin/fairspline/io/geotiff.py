# SPDX-License-Identifier: GPL-3.0-or-later
"""GeoTIFF DEMs (``.tif``, ``.tiff``): one band of heights, read by windows and written chunk by chunk.

Needs the ``geotiff`` extra (``tifffile``).  An uncompressed raster (what GDAL writes by default) is
memory-mapped, so a window costs only its own cells; a compressed one is read through tifffile's zarr
view where ``zarr`` is installed, else whole.  The georeferencing travels with the heights: the GeoTIFF
tags (pixel scale, tie point, geo keys, GDAL's nodata and metadata) of the input are copied into the
output, so GDAL and GIS tools place the fitted DEM where the input was.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import require
from .base import _CORRUPT, _err

__all__ = ["open_geotiff", "create_geotiff", "GEO_TAGS"]

#: ModelPixelScale, ModelTiepoint, ModelTransformation, GeoKeyDirectory, GeoDoubleParams,
#: GeoAsciiParams, GDAL_METADATA, GDAL_NODATA: what places a raster on the earth
GEO_TAGS = (33550, 33922, 34264, 34735, 34736, 34737, 42112, 42113)
_SCALE, _TIEPOINT, _NODATA = 33550, 33922, 42113


def _tifffile(what):
    return require("tifffile", "geotiff", what)


def _tag_value(tag):
    v = tag.value
    return v.tobytes() if isinstance(v, np.ndarray) and v.dtype.kind == "S" else v


def open_geotiff(path):
    """Open a one-band GeoTIFF lazily.

    Parameters
    ----------
    path : str

    Returns
    -------
    array : array_like
        (rows, cols) heights in file order (north up: row 0 is the northern edge), read by slicing.
    meta : dict
        ``nodata`` (float or None), ``spacing`` (sx, sy) and ``origin`` (x, y of cell (0, 0)'s centre)
        from the pixel scale and tie point (1 and 0 without them), ``geotags`` (the tags to copy into an
        output: a list of ``(code, dtype, count, value)`` as tifffile's ``extratags`` takes them).
    """
    tifffile = _tifffile(f"{path}: reading GeoTIFF")
    try:
        tf = tifffile.TiffFile(path)
        page = tf.pages[0]
        shape, dtype = tuple(page.shape), page.dtype
        tags = {t.code: t for t in page.tags.values()}
        geotags = [(c, tags[c].dtype, tags[c].count, _tag_value(tags[c])) for c in GEO_TAGS if c in tags]
        nodata = None
        if _NODATA in tags:
            text = str(tags[_NODATA].value).strip().strip("\0")
            nodata = float(text) if text and text.lower() != "nan" else None
        sx, sy, x0, y0 = 1.0, 1.0, 0.0, 0.0
        if _SCALE in tags:
            sx, sy = float(tags[_SCALE].value[0]), float(tags[_SCALE].value[1])
        if _TIEPOINT in tags:
            tp = tags[_TIEPOINT].value
            x0, y0 = float(tp[3]) + 0.5 * sx, float(tp[4]) - 0.5 * sy  # PixelIsArea: the corner, not the centre
    except _CORRUPT as e:
        raise _err(
            path, f"is not a readable TIFF ({type(e).__name__}: {e})", "check the file or re-export it"
        ) from None
    if len(shape) != 2:
        tf.close()
        raise _err(
            path, f"holds a raster of shape {shape}, not one band of heights", "export one band (gdal_translate -b 1)"
        )
    if np.dtype(dtype).kind not in "iuf":
        tf.close()
        raise _err(path, f"holds {np.dtype(dtype)} samples, not heights", "export the band as integers or floats")
    array = None
    try:
        array = tifffile.memmap(path, mode="r")  # uncompressed and contiguous: a window reads only itself
    except (ValueError, OSError, TypeError, _CORRUPT[0]):
        array = None
    if array is None:
        try:
            import zarr

            array = zarr.open_array(page.aszarr(), mode="r")
        except ImportError:
            array = page.asarray()  # compressed and no zarr: the whole raster, once
    else:
        tf.close()
    meta = {"nodata": nodata, "spacing": (sx, -sy), "origin": (x0, y0), "geotags": geotags}
    return array, meta


def create_geotiff(path, shape, dtype, geotags=(), nodata=None):
    """Create an uncompressed GeoTIFF of ``shape`` and return it as a writable memory map.

    Parameters
    ----------
    path : str
        The (staged) file to create.
    shape : (int, int)
    dtype : numpy dtype
    geotags : sequence
        The input's georeferencing tags (:func:`open_geotiff`'s ``meta["geotags"]``); GDAL_NODATA is
        dropped, as the fitted surface has no holes.
    nodata : float, optional
        Unused by the fitted surface (it fills every cell); kept for symmetry with the input.

    Returns
    -------
    numpy.memmap
        (rows, cols); flush it and drop it before the file is moved into place.
    """
    tifffile = _tifffile(f"{path}: writing GeoTIFF")
    extratags = [t for t in geotags if t[0] != _NODATA]
    if nodata is not None:
        extratags.append((_NODATA, "s", 0, str(nodata), True))
    return tifffile.memmap(
        path, shape=tuple(shape), dtype=np.dtype(dtype), photometric="minisblack", extratags=extratags
    )

# SPDX-License-Identifier: GPL-3.0-or-later
"""Optional dependencies: what only one door needs is an extra of the package, imported when used.

``pip install fairspline`` gives the numeric core, the scan and io layers and every door; pictures
(``--png``, ``demo``, ``scripts/reproduce_paper``) need the ``render`` extra (pyvista, matplotlib), the
``to_trimesh()`` conversion the ``trimesh`` extra, and the progress bars on a terminal the ``progress``
extra (tqdm; without it the commands run without a bar); big height fields in ``.zarr`` and GeoTIFF
the ``zarr`` and ``geotiff`` extras.  :func:`~fairspline.core.errors.require`
(in the core, whose ``to_trimesh``/``to_pyvista`` call it) turns a missing one into an error that names
the extra to install.
"""

from __future__ import annotations

from ..core.errors import MissingExtraError, require

__all__ = ["EXTRAS", "MissingExtraError", "require"]

#: extra -> the modules it installs (setup.cfg's [options.extras_require] lists the same)
EXTRAS = {
    "render": ("pyvista", "matplotlib"),
    "trimesh": ("trimesh",),
    "progress": ("tqdm",),
    "zarr": ("zarr",),  # .zarr height fields (surface --tile)
    "geotiff": ("tifffile",),  # GeoTIFF DEMs (surface --tile)
}

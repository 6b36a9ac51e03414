"""``import fairspline.meshlab`` adds the catalogue's filters to ``pymeshlab.MeshSet`` (see
:mod:`fairspline.doors.pymeshlab`)."""
from .doors.pymeshlab import apply, layer_to_mesh, scan_from_mesh  # noqa: F401  (installs the methods)

__all__ = ["apply", "layer_to_mesh", "scan_from_mesh"]

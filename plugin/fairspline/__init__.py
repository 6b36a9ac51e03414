"""fairspline: fair B-spline curves and surfaces from scan grids by insertion of additional data points.

Implements T. I. Vassilev, *Fair B-spline Interpolation and Approximation by Insertion of Additional
Data Points*: uniform B-splines of any degree, fairness by minimising a stretching-and-bending energy,
with additional data points (ADP) inserted where data is lacking and solved as unknowns.

>>> import fairspline as fs
>>> fit = fs.interpolate_curve([[0, 0], [2, 0.5], [3, 6.5], [4, 7.6]])
>>> fit.curve(fit.parameters)   # passes through the points

The package is layered, dependencies pointing inward only: ``doors`` (pymeshlab, CLI, batch, the
MeshLab bridge) -> ``app`` (the filter catalogue and the job runner) -> ``scan``, ``io`` -> ``core``.
"""

from .core import __version__, bspline, curvature, energies, parameterize
from .core.bspline import UniformBSpline, UniformBSplineSurface
from .core.curves import CurveFit, approximate_curve, interpolate_curve
from .core.errors import FairsplineError, FairsplineWarning
from .core.surfaces import SurfaceFit, approximate_surface, interpolate_surface


def __getattr__(name):  # file I/O stays out of the numeric core's import
    if name in ("load_spline", "save_spline", "read_scan", "write_mesh"):
        from . import io

        return getattr(io, name)
    if name == "write_cad":  # the [cad] extra's libraries load on the first write
        from .io.cad import write_cad

        return write_cad
    raise AttributeError(f"module 'fairspline' has no attribute {name!r}")


__all__ = [
    "interpolate_curve",
    "approximate_curve",
    "interpolate_surface",
    "approximate_surface",
    "CurveFit",
    "SurfaceFit",
    "UniformBSpline",
    "UniformBSplineSurface",
    "FairsplineError",
    "FairsplineWarning",
    "bspline",
    "curvature",
    "energies",
    "parameterize",
    "load_spline",
    "save_spline",
    "read_scan",
    "write_mesh",
    "write_cad",
    "__version__",
]

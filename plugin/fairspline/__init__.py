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

from .core import __version__
from .core.errors import FairsplineError, FairsplineWarning

# The rest loads on first use (PEP 562), so that ``import fairspline`` and the command's start-up do not
# pay for scipy: name -> the module of this package that holds it.
_LAZY = {
    "interpolate_curve": "core.curves",
    "approximate_curve": "core.curves",
    "CurveFit": "core.curves",
    "interpolate_surface": "core.surfaces",
    "approximate_surface": "core.surfaces",
    "SurfaceFit": "core.surfaces",
    "UniformBSpline": "core.bspline",
    "UniformBSplineSurface": "core.bspline",
    "load_spline": "io",  # file I/O stays out of the numeric core's import
    "save_spline": "io",
    "read_scan": "io",
    "write_mesh": "io",
    "write_cad": "io.cad",  # the [cad] extra's libraries load on the first write
}
_SUBMODULES = ("bspline", "curvature", "energies", "parameterize")


def __getattr__(name):
    if name in _SUBMODULES:
        from .core import bspline, curvature, energies, parameterize

        return {"bspline": bspline, "curvature": curvature, "energies": energies, "parameterize": parameterize}[name]
    where = _LAZY.get(name)
    if where == "core.curves":
        from .core import curves as module
    elif where == "core.surfaces":
        from .core import surfaces as module
    elif where == "core.bspline":
        from .core import bspline as module
    elif where == "io":
        from . import io as module
    elif where == "io.cad":
        from .io import cad as module
    else:
        raise AttributeError(f"module 'fairspline' has no attribute {name!r}")
    value = getattr(module, name)
    globals()[name] = value  # once loaded, a plain attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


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

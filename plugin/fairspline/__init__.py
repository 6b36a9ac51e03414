"""fairspline: fair B-spline curves and surfaces from scan grids by insertion of additional data points.

Implements T. I. Vassilev, *Fair B-spline Interpolation and Approximation by Insertion of Additional
Data Points*: uniform B-splines of any degree, fairness by minimising a stretching-and-bending energy,
with additional data points (ADP) inserted where data is lacking and solved as unknowns.
"""
from .errors import FairsplineError, FairsplineWarning

__version__ = "0.1.0"
__all__ = ["FairsplineError", "FairsplineWarning", "__version__"]

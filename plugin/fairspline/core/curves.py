r"""Fair B-spline curves through (interpolation) or near (approximation) points in any dimension.

The paper's §2: the stretching-and-bending energy :math:`E = \int \alpha |w'|^2 + \beta |w''|^2 du`
(eq. 1) of a uniform B-spline is minimised over additional data points (ADP) inserted where the
points are sparse (Fig. 2), and over the free end conditions of interpolation (eq. 7).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .bspline import UniformBSpline, check_degree
from .errors import FairsplineError, FairsplineWarning
from .energies import check_weights
from .search import least_segments, tolerance_test
from .solvers import AxisSolver
from .parameterize import adp_counts, check_method, expand

__all__ = ["CurveFit", "interpolate_curve", "approximate_curve"]


@dataclass(frozen=True, eq=False)
class CurveFit:
    """Result of a fair curve fit; ``curve`` is a :class:`~fairspline.core.bspline.UniformBSpline`."""

    curve: UniformBSpline
    parameters: np.ndarray   #: parameter of each input point
    inserted: np.ndarray     #: parameters of the inserted (ADP) points
    inserted_points: np.ndarray  #: their solved positions (the paper's squares)
    segments: int
    rms_error: float         #: sqrt(E_A), eq. (15), over the measured points
    energy: float            #: sum over coordinates of V^T K V, eq. (5)
    mode: str

    def to_scipy(self):
        return self.curve.to_scipy()

    def to_cad(self, path, *, units="mm", tolerance=None, overwrite=False):
        """Write the curve for CAD as a B-spline curve: a STEP or IGES edge, or a 3dm NurbsCurve, by the
        extension (``[cad]`` extra); ``units`` and ``tolerance`` as :meth:`SurfaceFit.to_cad`.

        Returns
        -------
        list of str
            The paths written (see :func:`fairspline.io.cad.write_curve_cad`).
        """
        from ..io.cad import write_curve_cad  # file I/O stays out of the numeric core's import
        return write_curve_cad(path, self.curve, units=units, tolerance=tolerance, rms_error=self.rms_error,
                               overwrite=overwrite)


def _check_points(points, minimum):
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise FairsplineError("points must be an (m, dim) array of numbers") from None
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[1] < 1:
        raise FairsplineError(f"points has shape {p.shape}; give an (m, dim) array, one point per row")
    if p.shape[0] == 0:
        raise FairsplineError(f"points is empty (shape {p.shape}); this fit needs at least {minimum} distinct points")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FairsplineError(f"point {i} is {p[i].tolist()}: coordinates must be finite; remove or repair "
                              f"the {int(bad.sum())} non-finite point(s)")
    # repeated consecutive points would give zero-length intervals; drop them (their parameter is the twin's)
    with np.errstate(over="ignore", invalid="ignore"):
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if not np.all(np.isfinite(step)):
        i = int(np.flatnonzero(~np.isfinite(step))[0])
        raise FairsplineError(f"the distance from point {i} to point {i + 1} overflows (coordinates up to "
                              f"{float(np.abs(p).max()):.3g}); rescale the points, e.g. to units near 1")
    scale = max(float(np.abs(p).max()) if p.size else 0.0, 1e-300)
    dup = np.concatenate([[False], step <= 1e-14 * scale])
    if dup.any():
        warnings.warn(f"dropped {int(dup.sum())} repeated consecutive point(s) (first at index "
                      f"{int(np.flatnonzero(dup)[0])})", FairsplineWarning, stacklevel=3)
    keep = ~dup
    owner = np.cumsum(keep) - 1  # index into the kept points of each input point
    q = p[keep] if dup.any() else p
    if q.shape[0] < minimum:
        what = "all points coincide" if q.shape[0] == 1 and p.shape[0] > 1 else f"{q.shape[0]} distinct point(s)"
        raise FairsplineError(f"{what}: this fit needs at least {minimum} distinct points")
    return q, owner


def _fit(points, mode, segments, alpha, beta, parameterization, adp, degree, owner):
    counts = adp_counts(points, parameterization) if adp else np.ones(points.shape[0] - 1, np.int64)
    pos, N = expand(counts)
    known = np.zeros(N, bool)
    known[pos] = True
    solver = AxisSolver(known, mode=mode, segments=segments, degree=degree, alpha=alpha, beta=beta)
    V, X = solver.solve(points)
    with np.errstate(over="ignore", invalid="ignore"):
        energy = solver.energy(V)
    t, L = solver.t, solver.segments
    del solver  # its factorisation is the largest array here; free it before evaluating the curve
    curve = UniformBSpline(V, degree)
    t_known = t[pos]
    res = points - curve(t_known)
    m = points.shape[0]
    rms = float(np.sqrt((res * res).sum() / max(m - 1, 1)))  # eq. (15)
    if not (np.isfinite(rms) and np.isfinite(energy) and np.all(np.isfinite(V))):
        raise FairsplineError(f"the fit of {m} points gave non-finite values (coordinates up to "
                              f"{float(np.abs(points).max()):.3g} overflow the energy); rescale the points, "
                              f"e.g. to units near 1")
    return CurveFit(curve, t_known[owner], t[~known], X, L, rms, energy, mode)


def _common(alpha, beta, parameterization, degree):
    degree = check_degree(degree)
    alpha, beta = check_weights(alpha, beta)
    check_method(parameterization)
    return alpha, beta, degree


def interpolate_curve(points, *, alpha=1.0, beta=1.0, parameterization="chord", adp=True, degree=3):
    r"""Fair B-spline interpolation with additional data points (paper eq. 6-11).

    The measured points sit at the joints of a uniform spline with unit knot spacing; ADP are inserted
    where the points are sparse (``parameterization`` measures the gaps, Fig. 2) and, with the end
    conditions, solved as the unknowns that minimise :math:`V^T K V`, :math:`K = \alpha K_1 + \beta K_2`
    (eq. 5).  ``adp=False`` leaves only the end conditions free (the plain fit, for comparison).

    Parameters
    ----------
    points : (m, dim) array_like
        Points in order; repeated consecutive points are dropped with a :class:`FairsplineWarning`.
    alpha, beta : float
        Stretching and bending weights (>= 0, not both 0).

    Returns
    -------
    CurveFit
        ``fit.curve(t)`` for t in ``fit.curve.domain`` = (0, L), L = m + r - 1.
    """
    alpha, beta, degree = _common(alpha, beta, parameterization, degree)
    pts, owner = _check_points(points, 2)
    return _fit(pts, "interpolate", None, alpha, beta, parameterization, adp, degree, owner)


def approximate_curve(points, *, segments=None, tolerance=None, alpha=1.0, beta=1.0,
                      parameterization="chord", adp=True, degree=3):
    r"""Fair least-squares B-spline approximation with additional data points (paper eq. 12-15).

    The N = m + r points (measured and inserted) get parameters :math:`t_k = kL/(N-1)` on L unit
    segments; the control points solve the least-squares system (13) whose right-hand side holds the
    inserted points as unknowns (14), chosen to minimise the energy.  Give ``segments=L``, or
    ``tolerance`` to get the least L whose ``rms_error`` = :math:`\sqrt{E_A}` (eq. 15) is at most the
    tolerance while L - 1's is not (a bisection followed by steps, as in the paper).
    """
    alpha, beta, degree = _common(alpha, beta, parameterization, degree)
    pts, owner = _check_points(points, degree + 1)
    if (segments is None) == (tolerance is None):
        raise FairsplineError("give exactly one of segments= (the number of polynomial segments L) or "
                              "tolerance= (a bound on the RMS error)")
    counts = adp_counts(pts, parameterization) if adp else np.ones(pts.shape[0] - 1, np.int64)
    N = int(counts.sum()) + 1
    hi = N - degree
    fit = lambda L: _fit(pts, "approximate", L, alpha, beta, parameterization, adp, degree, owner)
    if segments is not None:
        if not _integral(segments) or not 1 <= segments <= hi:
            raise FairsplineError(f"segments={segments!r}: {pts.shape[0]} points ({N} with the inserted ones) "
                                  f"determine 1 to {hi} segments of degree {degree}; give an integer in that range")
        return fit(int(segments))
    tol = _check_tolerance(tolerance)
    meets = tolerance_test(fit, tol)
    cache = meets.fits
    L = least_segments(meets, 1, hi)
    if L is None:
        raise FairsplineError(f"tolerance={tolerance!r} cannot be reached: even {hi} segments give an RMS "
                              f"error of {cache[hi].rms_error:.3g}; give a larger tolerance")
    return cache[L]


def _integral(x):
    """True if ``x`` is an integer-valued number (not a bool, a string or NaN)."""
    if isinstance(x, (bool, str, bytes)) or np.ndim(x) != 0:
        return False
    try:
        return float(x).is_integer()
    except (TypeError, ValueError, OverflowError):
        return False


def _check_tolerance(tolerance):
    try:
        tol = float(tolerance)
    except (TypeError, ValueError):
        raise FairsplineError(f"tolerance={tolerance!r} must be a number > 0") from None
    if not np.isfinite(tol) or tol <= 0:
        raise FairsplineError(f"tolerance={tolerance!r} must be a finite number > 0 (a bound on the RMS "
                              f"distance, in the points' units)")
    return tol

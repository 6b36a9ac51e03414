r"""Fair B-spline curves through (interpolation) or near (approximation) points in any dimension.

The paper's §2: the stretching-and-bending energy :math:`E = \int \alpha |w'|^2 + \beta |w''|^2 du`
(eq. 1) of a uniform B-spline is minimised over additional data points (ADP) inserted where the
points are sparse (Fig. 2), and over the free end conditions of interpolation (eq. 7).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from .acp import acp_layout, check_dof
from .bspline import UniformBSpline, check_degree, collocation, stiffness
from .energies import check_weights
from .errors import FairsplineError, FairsplineWarning
from .parameterize import _point_array, adp_counts, check_method, expand
from .search import least_segments, tolerance_test
from .smoothing import PenalizedCurve, periodic_wrap, solve_for_tolerance
from .solvers import AxisSolver, EliminatedInterpolation

__all__ = ["CurveFit", "interpolate_curve", "approximate_curve"]

# a smoothed fit takes the coarsest segments (halving from the points' resolution) whose plain least-squares
# fit is within this share of the tolerance, leaving the rest to lambda
_RESOLVE = 0.8
# tolerance="auto" on a curve: the noise estimate plus this many of its standard errors (measured: 7.5 % over
# 40 seeds of a 400-point curve, 1.5/sqrt(n) for n stencils), so that an estimate low by chance does not
# make the fit follow the noise
AUTO_MARGIN = 3.0
# points above which a curve's interpolation eliminates its constraints (EliminatedInterpolation: O(N)
# memory, 3x faster at 10^7 points); below, the banded saddle-point system costs less (its assembly has
# fewer steps: 0.9 against 1.4 ms at 10 points, 11 against 15 ms at 10^4 with inserted points) and the two
# agree to 1e-13
_ELIMINATE = 20_000
# points per block of the per-point passes (chords, residuals): their temporaries stay some 1.5 MB
_BLOCK = 1 << 16


@dataclass(frozen=True, eq=False)
class CurveFit:
    """Result of a fair curve fit; ``curve`` is a :class:`~fairspline.core.bspline.UniformBSpline`."""

    curve: UniformBSpline
    parameters: np.ndarray  #: parameter of each input point
    inserted: np.ndarray  #: parameters of the inserted (ADP) points
    inserted_points: np.ndarray  #: their solved positions (the paper's squares)
    segments: int
    rms_error: float  #: sqrt(E_A), eq. (15), over the measured points
    energy: float  #: sum over coordinates of V^T K V, eq. (5)
    mode: str
    smoothing: float = 0.0  #: lambda of the penalised fit (0: the paper's formulation)
    tolerance: float | None = None  #: the tolerance met (the estimated noise for tolerance="auto")
    noise: float | None = None  #: the noise estimate, when tolerance="auto" asked for it
    closed: bool = False
    #: indices of the input points the robust fit rejected as outliers (None: not robust)
    rejected: np.ndarray | None = None

    def to_scipy(self):
        return self.curve.to_scipy()


SMOOTHING = ("auto", "paper")


def check_smoothing(smoothing):
    """``"auto"``, ``"paper"`` or a number lambda >= 0 (see :func:`approximate_curve`)."""
    if isinstance(smoothing, str):
        low = smoothing.strip().lower()
        if low in SMOOTHING:
            return low
        raise FairsplineError(f"smoothing={smoothing!r}: choose 'auto', 'paper' or a number lambda >= 0")
    if isinstance(smoothing, bool) or not _number(smoothing) or not np.isfinite(float(smoothing)) or smoothing < 0:
        raise FairsplineError(f"smoothing={smoothing!r}: choose 'auto', 'paper' or a finite number lambda >= 0")
    return float(smoothing)


ADP_RULES = ("robust", "paper")


def check_adp(adp):
    """The ADP rule asked for: ``True``/``"robust"`` -> "robust", ``"paper"`` -> "paper", ``False`` -> None."""
    if adp is True or (isinstance(adp, str) and adp.strip().lower() == "robust"):
        return "robust"
    if isinstance(adp, str) and adp.strip().lower() == "paper":
        return "paper"
    if adp is False or adp is None:
        return None
    raise FairsplineError(
        f"adp={adp!r}: give True (insert where data is lacking, the robust rule), 'paper' (the "
        f"paper's rule, Fig. 2) or False"
    )


def _number(x):
    try:
        float(x)
        return np.ndim(x) == 0 and not isinstance(x, (str, bytes))
    except (TypeError, ValueError):
        return False


def _check_points(points, minimum):
    p = _point_array(points)
    if p.shape[0] == 0:
        raise FairsplineError(f"points is empty (shape {p.shape}); this fit needs at least {minimum} distinct points")
    # repeated consecutive points would give zero-length intervals; drop them (their parameter is the twin's)
    step = _chords(p)
    if not np.all(np.isfinite(step)):
        i = int(np.flatnonzero(~np.isfinite(step))[0])
        raise FairsplineError(
            f"the distance from point {i} to point {i + 1} overflows (coordinates up to "
            f"{float(np.abs(p).max()):.3g}); rescale the points, e.g. to units near 1"
        )
    scale = max(float(np.abs(p).max()) if p.size else 0.0, 1e-300)
    dup = np.concatenate([[False], step <= 1e-14 * scale])
    if dup.any():
        warnings.warn(
            f"dropped {int(dup.sum())} repeated consecutive point(s) (first at index {int(np.flatnonzero(dup)[0])})",
            FairsplineWarning,
            stacklevel=3,
        )
    keep = ~dup
    # index into the kept points of each input point (None: the identity, no per-point array)
    owner = np.cumsum(keep) - 1 if dup.any() else None
    q = p[keep] if dup.any() else p
    if q.shape[0] < minimum:
        what = "all points coincide" if q.shape[0] == 1 and p.shape[0] > 1 else f"{q.shape[0]} distinct point(s)"
        raise FairsplineError(f"{what}: this fit needs at least {minimum} distinct points")
    return q, owner


def _chords(p):
    """|p_{i+1} - p_i| by blocks of points (no (m, dim) difference array); inf where it overflows."""
    step = np.empty(max(p.shape[0] - 1, 0))
    with np.errstate(over="ignore", invalid="ignore"):
        for i in range(0, step.size, _BLOCK):
            step[i : i + _BLOCK] = np.linalg.norm(np.diff(p[i : i + _BLOCK + 1], axis=0), axis=1)
    return step


def _counts(points, parameterization, rule, closed):
    """Sub-interval counts n_i of the intervals (the closing one too when ``closed``)."""
    m = points.shape[0]
    if rule is None or parameterization == "uniform":
        return np.ones(m if closed else m - 1, np.int64)
    pts = np.concatenate([points, points[:1]]) if closed else points
    import inspect

    kw = {"rule": rule} if "rule" in inspect.signature(adp_counts).parameters else {}
    return adp_counts(pts, parameterization, **kw)


def _layout(points, parameterization, rule, closed):
    """(positions of the measured points in the extended sequence, its length N).  Closed: the extended
    sequence wraps, N points on N unit intervals."""
    pos, N = expand(_counts(points, parameterization, rule, closed))
    if closed:
        return pos[:-1], N - 1
    return pos, N


def _finish(points, V, t, pos, known, X, L, energy, mode, owner, degree, closed, **extra):
    curve = UniformBSpline(V, degree, closed=closed)
    t_known = t[pos]
    m = points.shape[0]
    ss = 0.0
    for i in range(0, m, _BLOCK):  # by blocks of points: no (m, dim) residual
        res = points[i : i + _BLOCK] - curve(t_known[i : i + _BLOCK])
        ss += float(np.einsum("ij,ij->", res, res))
    rms = float(np.sqrt(ss / max(m - 1, 1)))  # eq. (15)
    if not (np.isfinite(rms) and np.isfinite(energy) and np.all(np.isfinite(V))):
        raise FairsplineError(
            f"the fit of {m} points gave non-finite values (coordinates up to "
            f"{float(np.abs(points).max()):.3g} overflow the energy); rescale the points, "
            f"e.g. to units near 1"
        )
    params = t_known if owner is None else t_known[owner]
    return CurveFit(curve, params, t[~known], X, L, rms, energy, mode, closed=closed, **extra)


def _fit(points, layout, mode, segments, alpha, beta, degree, owner, closed=False, **extra):
    """The paper's fair interpolation (eq. 6-11) or approximation (eq. 12-15) with its ADP."""
    pos, N = layout
    known = np.zeros(N, bool)
    known[pos] = True
    if closed:
        V, X, t, L, energy = _closed_paper(known, mode, segments, degree, alpha, beta, points)
    else:
        if mode == "interpolate" and degree in (2, 3) and N > _ELIMINATE:  # O(N) memory, no saddle point
            solver = EliminatedInterpolation(known, degree=degree, alpha=alpha, beta=beta)
        else:
            solver = AxisSolver(known, mode=mode, segments=segments, degree=degree, alpha=alpha, beta=beta)
        V, X = solver.solve(points)
        with np.errstate(over="ignore", invalid="ignore"):
            energy = solver.energy(V)
        t, L = solver.t, solver.segments
        del solver  # its factorisation is the largest array here; free it before evaluating the curve
    return _finish(points, V, t, pos, known, X, L, energy, mode, owner, degree, closed, **extra)


def _closed_paper(known, mode, segments, degree, alpha, beta, points):
    """The paper's systems for a closed (periodic) curve: the same saddle points as :class:`AxisSolver`,
    on L periodic control points (cyclic bands, solved by a sparse LU)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    N, p = known.size, degree
    m, r = int(known.sum()), int((~known).sum())
    if mode == "interpolate":
        L = N
        t = np.arange(N, dtype=float)
    else:
        L = int(segments)
        if L < p + 1 or L > N:
            raise FairsplineError(
                f"segments={L}: {N} points (measured and inserted) of a closed curve determine "
                f"{p + 1} to {N} segments of degree {p}; give a number in that range"
            )
        t = np.arange(N) * (L / N)
    W = periodic_wrap(L, p)
    B = (collocation(t, L, p) @ W).tocsr()
    K = (W.T @ (alpha * stiffness(L, p, 1) + beta * stiffness(L, p, 2)) @ W).tocsr()
    K = K / max(float(K.diagonal().mean()), 1e-300)
    BK, BU = B[known], B[~known]
    what = f"fair {mode} of a closed curve with {m} measured and {r} inserted points"
    if mode == "interpolate":
        M = sp.bmat([[K, BK.T], [BK, None]], format="csc")
        rhs = np.zeros((L + m, points.shape[1]))
        rhs[L:] = points
    else:
        A = (B.T @ B).tocsr()
        if r == 0:
            M, rhs = A.tocsc(), BK.T @ points
        else:  # V, X and the multipliers of A V - B_U^T X = B_K^T P_K
            M = sp.bmat([[K, None, A], [None, None, -BU], [A, -BU.T, None]], format="csc")
            rhs = np.zeros((2 * L + r, points.shape[1]))
            rhs[L + r :] = BK.T @ points
    try:
        sol = spla.splu(M).solve(np.ascontiguousarray(rhs))
    except RuntimeError:
        raise FairsplineError(f"{what}: the system is singular; give more segments, adp=False or more points") from None
    if not np.all(np.isfinite(sol)):
        raise FairsplineError(f"{what}: the system is singular; give more segments, adp=False or more points")
    Vp = sol[:L]
    X = BU @ Vp if mode == "interpolate" or r == 0 else sol[L : L + r]
    energy = float(np.einsum("ij,ij->", Vp, (W.T @ (alpha * stiffness(L, p, 1) + beta * stiffness(L, p, 2)) @ W) @ Vp))
    return Vp[np.arange(L + p) % L], X, t, L, energy


def _penalized(points, layout, L, lam, alpha, beta, degree, owner, closed, pc=None, **extra):
    """A penalised fit (:mod:`fairspline.core.smoothing`) on L segments: the curve and (ss).  ``pc``: the
    system of these points on L segments, when the caller has it."""
    pos, N = layout
    known = np.zeros(N, bool)
    known[pos] = True
    t = np.arange(N) * (L / (N if closed else N - 1))
    if pc is None:
        pc = PenalizedCurve(t[pos], points, L, degree, alpha, beta, closed=closed)
    V, _ = pc.fit(lam)
    X = UniformBSpline(V, degree, closed=closed)(t[~known]) if (~known).any() else np.zeros((0, points.shape[1]))
    return _finish(
        points,
        V,
        t,
        pos,
        known,
        X,
        L,
        pc.energy(V),
        "approximate",
        owner,
        degree,
        closed,
        smoothing=float(lam),
        **extra,
    )


def _common(alpha, beta, parameterization, degree):
    degree = check_degree(degree)
    alpha, beta = check_weights(alpha, beta)
    check_method(parameterization)
    return alpha, beta, degree


def _closed_points(pts, owner, closed):
    """A closed curve given with its first point repeated at the end: drop the repeat (its parameter is
    the first point's)."""
    if (
        closed
        and pts.shape[0] > 2
        and np.allclose(pts[-1], pts[0], rtol=0, atol=1e-12 * max(np.abs(pts).max(), 1e-300))
    ):
        owner = np.arange(pts.shape[0]) if owner is None else owner
        owner = np.where(owner == pts.shape[0] - 1, 0, owner)
        return pts[:-1], owner
    return pts, owner


def interpolate_curve(
    points, *, alpha=1.0, beta=1.0, parameterization="chord", adp=True, degree=3, closed=False, dof="adp"
):
    r"""Fair B-spline interpolation with additional data points (paper eq. 6-11), or control points.

    The measured points sit at the joints of a uniform spline with unit knot spacing; ADP are inserted
    where the points are sparse (``parameterization`` measures the gaps, Fig. 2) and, with the end
    conditions, solved as the unknowns that minimise :math:`V^T K V`, :math:`K = \alpha K_1 + \beta K_2`
    (eq. 5).

    Parameters
    ----------
    points : (m, dim) array_like
        Points in order; repeated consecutive points are dropped with a :class:`FairsplineWarning`.
    alpha, beta : float
        Stretching and bending weights (>= 0, not both 0).
    parameterization : {"chord", "centripetal", "uniform"}
        How gaps are measured to place the additional data points.
    adp : {True, "paper", False}
        True: insert points only where data is lacking (the robust rule); ``"paper"``: the paper's rule
        (n_i = round(du_i / mean du), Fig. 2); False: only the end conditions are free.
    degree : int
        2 to 5 (3 = cubic).
    closed : bool
        A closed curve (a periodic uniform B-spline, no seam): the last point joins the first, and a
        first point repeated at the end is dropped.
    dof : {"adp", "acp"}
        The degrees of freedom of the energy.  ``"adp"``: the inserted data points and the end conditions,
        as above.  ``"acp"``: additional control points, the paper's baseline
        (:mod:`fairspline.core.acp`): two more unit knots in every data interval, so the data sit at
        t = 0, 3, 6, ... on L = 3(m - 1) segments (3m closed) and every control point is free;
        ``adp`` and ``parameterization`` (checked) place nothing there.

    Returns
    -------
    CurveFit
        ``fit.curve(t)`` for t in ``fit.curve.domain`` = (0, L), L = m + r - 1 (m + r when closed); with
        ``dof="acp"``, L = 3(m - 1) (3m closed) and no inserted points.

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data points,
    eq. (6)-(11) and Fig. 2.

    Examples
    --------
    Evenly spaced points get no additional ones; a gap (between x = 2 and x = 6) gets some, and the
    curve still passes through every point:

    >>> import numpy as np, fairspline as fs
    >>> x = np.arange(10.0)
    >>> fit = fs.interpolate_curve(np.c_[x, np.sin(x / 2)])
    >>> fit.segments, len(fit.inserted)
    (9, 0)
    >>> pts = np.array([[0, 0], [1, 1], [2, 0], [6, 1], [7, 0.0]])
    >>> fit = fs.interpolate_curve(pts, adp="paper")
    >>> len(fit.inserted) > 0, bool(np.allclose(fit.curve(fit.parameters), pts))
    (True, True)
    """
    alpha, beta, degree = _common(alpha, beta, parameterization, degree)
    pts, owner = _check_points(points, 2)
    pts, owner = _closed_points(pts, owner, closed)
    if closed and pts.shape[0] < 3:
        raise FairsplineError(f"{pts.shape[0]} distinct point(s): a closed curve needs at least 3")
    rule = check_adp(adp)
    if check_dof(dof) == "acp":  # the same system on fixed knots; its extra unknowns are control points
        fit = _fit(pts, acp_layout(pts.shape[0], closed), "interpolate", None, alpha, beta, degree, owner, closed)
        return replace(fit, inserted=np.zeros(0), inserted_points=np.zeros((0, pts.shape[1])))
    layout = _layout(pts, parameterization, rule, closed)
    return _fit(pts, layout, "interpolate", None, alpha, beta, degree, owner, closed)


def approximate_curve(
    points,
    *,
    segments=None,
    tolerance=None,
    alpha=0.0,
    beta=1.0,
    parameterization="chord",
    adp=True,
    degree=3,
    smoothing="auto",
    closed=False,
    robust=True,
):
    r"""Fair B-spline approximation with additional data points (paper eq. 12-15), or penalised.

    The N = m + r points (measured and inserted) get parameters :math:`t_k = kL/(N-1)` (:math:`kL/N` when
    closed) on L unit segments.  Give ``segments=L``, or ``tolerance`` (a number, or ``"auto"``: the noise
    estimated from the points) to meet with ``rms_error`` = :math:`\sqrt{E_A}` (eq. 15).

    Parameters
    ----------
    points : (m, dim) array_like
        Points in order.
    segments : int, optional
        The number of polynomial segments L.
    tolerance : float or "auto", optional
        A bound on ``rms_error``.
    alpha, beta : float
        Stretching and bending weights of the energy (eq. 1).  Stretching is off by default here: in a
        smoothing fit it shortens the curve and adds inflections (a noisy arc with 3 true inflections:
        4 to 12 with alpha = 1, 3 with alpha = 0; tests/core/test_smoothing.py); pass alpha=1 for the
        paper's own fits.
    parameterization, adp, degree, closed
        As for :func:`interpolate_curve`.
    smoothing : {"auto", "paper"} or float
        ``"auto"`` (default): with a tolerance, the penalised fit :math:`\|P - BV\|^2 + \lambda E(V)`
        (:mod:`fairspline.core.smoothing`): the segments are the coarsest of the points' resolution halved
        k times whose plain least-squares fit comes within 80 % of the tolerance, and :math:`\lambda`
        brings ``rms_error`` to the tolerance, so the energy fairs the measured points too; with
        ``segments``, the paper's fit.  ``"paper"``: the paper's formulation: the control points solve
        the least-squares system (13) whose right-hand side holds the inserted points as unknowns (14),
        chosen to minimise the energy, and a tolerance gives the least L meeting it while L - 1 does not
        (a bisection followed by steps, as in the paper).  A number :math:`\lambda \ge 0`: the penalised
        fit with that weight, on ``segments`` or on the least segments meeting the tolerance.
    robust : bool
        True (default): points the fit cannot explain within the noise (outliers) are rejected and
        become unknowns, left to the energy as inserted points are (:mod:`fairspline.core.robust`);
        ``fit.rejected`` lists them and ``rms_error`` counts the kept points.  It applies to the
        smoothed fits; the paper's formulation (``smoothing="paper"``, or ``segments`` with the default
        smoothing) fits every point, as interpolation does.

    Returns
    -------
    CurveFit
        With ``smoothing`` the lambda used (0 for the paper's fit) and ``tolerance`` the tolerance met.

    References
    ----------
    T. I. Vassilev, eq. (12)-(15) and "Controlling the approximation error"; P. Dierckx, Curve and Surface
    Fitting with Splines (1993), for the smoothing criterion.

    Examples
    --------
    >>> import numpy as np, fairspline as fs
    >>> t = np.linspace(0, 2 * np.pi, 200)
    >>> pts = np.c_[np.cos(t), np.sin(2 * t)] + np.random.default_rng(0).normal(0, 0.01, (200, 2))
    >>> fit = fs.approximate_curve(pts, tolerance=0.02)
    >>> bool(fit.rms_error <= 0.02), fit.tolerance
    (True, 0.02)
    >>> fs.approximate_curve(pts, segments=12).segments
    12
    """
    check = check_smoothing(smoothing)
    kw = dict(
        segments=segments,
        tolerance=tolerance,
        alpha=alpha,
        beta=beta,
        parameterization=parameterization,
        adp=adp,
        degree=degree,
        smoothing=smoothing,
        closed=closed,
    )
    if not robust or check == "paper" or (check == "auto" and segments is not None):
        return _approximate_curve(points, **kw)
    from .robust import robust_curve

    return robust_curve(lambda q: _approximate_curve(q, **kw), _point_array(points), tolerance, closed)


def _approximate_curve(points, *, segments, tolerance, alpha, beta, parameterization, adp, degree, smoothing, closed):
    """:func:`approximate_curve` without the robust loop."""
    alpha, beta, degree = _common(alpha, beta, parameterization, degree)
    smoothing = check_smoothing(smoothing)
    pts, owner = _check_points(points, degree + 1)
    pts, owner = _closed_points(pts, owner, closed)
    if (segments is None) == (tolerance is None):
        raise FairsplineError(
            "give exactly one of segments= (the number of polynomial segments L) or "
            "tolerance= (a bound on the RMS error, or 'auto')"
        )
    layout = _layout(pts, parameterization, check_adp(adp), closed)
    N = layout[1]
    paper = smoothing == "paper" or (smoothing == "auto" and segments is not None)
    # least squares needs a data point per control point; a penalised fit takes knots at the data
    lo, hi = (degree + 1, N) if closed else (1, N - degree if paper or smoothing == 0 else N - 1)
    if segments is not None:
        if not _integral(segments) or not lo <= segments <= hi:
            raise FairsplineError(
                f"segments={segments!r}: {pts.shape[0]} points ({N} with the inserted ones) "
                f"determine {lo} to {hi} segments of degree {degree}; give an integer in that range"
            )
    noise = None
    if tolerance is not None:
        if isinstance(tolerance, str) and tolerance.strip().lower() == "auto":
            from .noise import estimate_noise_curve

            # the estimate is per coordinate: the residual's RMS over the dim coordinates is sqrt(dim) times it
            from .robust import floored_noise_curve

            # the estimate is read with a margin of AUTO_MARGIN standard errors: the residual of a
            # penalised fit is a knife edge at the noise (0.95 of it: up to 7 sign changes of curvature on
            # a curve with 3; 1.0: 3), and a median-based estimate from n stencils errs by 1.5/sqrt(n)
            margin = 1.0 + AUTO_MARGIN * 1.5 / np.sqrt(max(pts.shape[0] - 7, 1))
            noise, tol = _auto_tolerance(
                lambda: np.sqrt(pts.shape[1]) * floored_noise_curve(estimate_noise_curve, pts),
                float(np.linalg.norm(np.ptp(pts, axis=0))),
                margin,
            )
        else:
            tol = _check_tolerance(tolerance)
    extra = dict(tolerance=None if tolerance is None else tol, noise=noise)
    if paper:
        fit = lambda L: _fit(pts, layout, "approximate", L, alpha, beta, degree, owner, closed, **extra)
    else:
        lam = smoothing
        fit = lambda L: _penalized(pts, layout, L, lam, alpha, beta, degree, owner, closed, **extra)
    if segments is not None:
        return fit(int(segments))
    if smoothing == "auto":
        return _smooth_to_tolerance(pts, layout, lo, hi, tol, tolerance, alpha, beta, degree, owner, closed, extra)
    meets = tolerance_test(fit, tol)
    cache = meets.fits
    L = least_segments(meets, lo, hi)
    if L is None:
        best = min((f.rms_error for f in cache.values()), default=float("inf"))
        raise FairsplineError(
            f"tolerance={tolerance!r} cannot be reached: up to {hi} segments the least RMS "
            f"error is {best:.3g}; give a larger tolerance"
        )
    return cache[L]


def _smooth_to_tolerance(pts, layout, lo, hi, tol, tolerance, alpha, beta, degree, owner, closed, extra):
    """Segments resolving the points (halving from ``hi`` while plain least squares stays within 80 % of
    the tolerance), then lambda bringing the RMS to the tolerance."""
    pos, N = layout
    m = pts.shape[0]
    sizes = []
    L = hi
    while L >= lo:
        sizes.append(L)
        if L == lo:
            break
        L = max(lo, -(-L // 2))
    # the coarsest size within _RESOLVE of the tolerance: searched from fine to coarse, since the plain
    # fit's RMS grows as the segments halve, so that a noise-level tolerance (the finest sizes) takes two
    # or three fits instead of one per size
    chosen = finest = None
    for L in sizes:
        t = np.arange(N) * (L / (N if closed else N - 1))
        pc = PenalizedCurve(t[pos], pts, L, degree, alpha, beta, closed=closed)
        try:
            _, ss = pc.fit(1e-9 * pc.scale)  # plain least squares, kept definite where gaps leave knots free
        except FairsplineError:
            continue
        rms = float(np.sqrt(ss / max(m - 1, 1)))
        finest = finest or (L, pc, rms)
        if rms > _RESOLVE * tol:
            break
        chosen = (L, pc, rms)
    last = chosen or finest
    if last is None or last[2] > tol:
        raise FairsplineError(
            f"tolerance={tolerance!r} cannot be reached: even {hi} segments give an RMS "
            f"error of {last[2] if last else float('nan'):.3g}; give a larger tolerance"
        )
    L, pc, _ = last
    lam, _, _ = solve_for_tolerance(pc.fit, tol, pc.scale, m)
    return _penalized(pts, layout, L, lam, alpha, beta, degree, owner, closed, pc=pc, **extra)


def _auto_tolerance(estimate, extent, margin=1.0):
    """(noise, tolerance) for tolerance="auto": the estimated noise (times ``margin``); where the data are
    too few to estimate it, 0.1 % of the extent (the bounding-box diagonal) with a warning; never 0
    (exact data)."""
    try:
        noise = float(estimate())
    except FairsplineError as e:
        warnings.warn(
            f"tolerance='auto': {e}; using 0.1% of the bounding-box diagonal ({1e-3 * extent:.3g})",
            FairsplineWarning,
            stacklevel=4,
        )
        return None, _check_tolerance(1e-3 * extent)
    return noise, _check_tolerance(max(margin * noise, 1e-12 * max(extent, 1e-300)))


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
        raise FairsplineError(
            f"tolerance={tolerance!r} must be a finite number > 0 (a bound on the RMS distance, in the points' units)"
        )
    return tol

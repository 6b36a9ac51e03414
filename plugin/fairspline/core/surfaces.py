r"""Fair tensor-product B-spline surfaces on (nu, nv, dim) grids (paper §3).

Additional rows and columns of data points are inserted where the grid is sparse: the count of an
interval along u is the maximum over all isoparametric curves (columns), likewise along v.

* **Complete grids** take the paper's separable path.  Eq. (24) is the curve problem of every column
  with one shared u-system, so pass 1 factorises that system once and solves all columns as one
  multi-right-hand-side solve; pass 2 does the same along v for every row, the rows filled in pass 1
  included; the result is the tensor interpolation (18) or approximation of the completed grid.  By
  linearity this is :math:`V = F_u P F_v^T`, with :math:`F` the curve operator of each direction.
* **Grids with missing cells** (``mask`` False: scanner dropouts, empty bins) solve every unknown — the
  missing cells, the inserted rows and columns and the end conditions — jointly in 2-D, minimising the
  ``energy``: ``"thin-plate"``, :math:`\alpha(|w_u|^2+|w_v|^2) + \beta(|w_{uu}|^2+2|w_{uv}|^2+|w_{vv}|^2)`
  (Celniker-Gossard), or ``"paper"``, the product functional (16), the default here: interpolating
  smooth sheets through a hole it fills far better (tests/test_holes.py: 0.008x vs 2.0x the error of
  ``griddata(cubic)`` at alpha = 0.01).  On noisy and real scans approximated with a mask thin-plate
  fills better (BENCHMARKS.md), so the surface filter defaults to it.  The product functional leaves
  any :math:`f(u) + g(v)` unpenalised, so a thin-plate term 1e-6 below it makes the minimiser unique.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bspline import UniformBSplineSurface, check_degree
from .curves import _check_tolerance, _integral
from .errors import FairsplineError
from .energies import ENERGIES, check_weights, grid_energy, grid_energy_terms
from .search import least_segments, tolerance_test
from .solvers import AxisSolver, _row_chunks, solve_masked_grid
from .parameterize import check_method, expand, grid_adp_counts

__all__ = ["SurfaceFit", "interpolate_surface", "approximate_surface", "ENERGIES"]


@dataclass(frozen=True, eq=False)
class SurfaceFit:
    """Result of a fair surface fit; ``surface`` is a :class:`~fairspline.core.bspline.UniformBSplineSurface`."""

    surface: UniformBSplineSurface
    parameters: tuple        #: (u of each grid row, v of each grid column)
    inserted: tuple          #: (u of the inserted rows, v of the inserted columns)
    segments: tuple          #: (Lu, Lv)
    rms_error: float         #: sqrt of eq. (15) over the measured cells
    energy: float            #: the chosen functional's value
    filled: int              #: missing cells solved as unknowns
    mode: str
    energy_name: str

    def to_scipy(self):
        return self.surface.to_scipy()

    def to_trimesh(self, samples=(50, 50)):
        return self.surface.to_trimesh(samples)

    def to_pyvista(self, samples=(50, 50)):
        return self.surface.to_pyvista(samples)

    def to_cad(self, path, *, footprint=None, units="mm", tolerance=None, overwrite=False):
        """Write the surface for CAD as a B-spline face: STEP, IGES or 3dm by the extension (``[cad]`` extra).

        Parameters
        ----------
        path : path or list of paths
            ``.step``/``.stp``, ``.iges``/``.igs``, ``.3dm``.
        footprint : (nu, nv) bool, optional
            The grid cells to keep (e.g. ``ScanGrid.footprint``): the face is trimmed to them by fair
            closed B-spline curves in (u, v).  None: the whole domain, untrimmed.
        units : str
            The grid's length unit (mm, cm, m, um, in, ft), written into the file; nothing is scaled.
        tolerance : float, optional
            The tolerance the fit was asked for, written into the file's metadata with ``rms_error``.

        Returns
        -------
        list of str
            The paths written (see :func:`fairspline.io.cad.write_surface_cad`).
        """
        from ..io.cad import write_surface_cad  # file I/O stays out of the numeric core's import
        return write_surface_cad(path, self.surface, footprint=footprint, parameters=self.parameters, units=units,
                                 tolerance=tolerance, rms_error=self.rms_error, overwrite=overwrite)


def _pair(x, name):
    try:
        if np.ndim(x) == 0:
            return (float(x), float(x))
        if len(x) != 2:
            raise FairsplineError(f"{name}={x!r}: give one number or a (u, v) pair")
        return (float(x[0]), float(x[1]))
    except (TypeError, ValueError) as e:
        if isinstance(e, FairsplineError):
            raise
        raise FairsplineError(f"{name}={x!r}: give one number or a (u, v) pair of numbers") from None


def _check_grid(grid, mask, minimum):
    try:
        g = np.asarray(grid, dtype=float)  # no copy of a float array
    except (TypeError, ValueError):
        raise FairsplineError("grid must be an (nu, nv, dim) array of numbers") from None
    if g.ndim != 3 or g.shape[2] < 1:
        raise FairsplineError(f"grid has shape {g.shape}; give an (nu, nv, dim) array, e.g. (rows, cols, 3)")
    if g.shape[0] < minimum or g.shape[1] < minimum:
        raise FairsplineError(f"grid is {g.shape[0]} x {g.shape[1]}; this fit needs at least {minimum} rows "
                              f"and columns")
    if mask is None:
        m = np.ones(g.shape[:2], bool)
    else:
        m = np.asarray(mask)
        if m.shape != g.shape[:2]:
            raise FairsplineError(f"mask has shape {m.shape} but the grid is {g.shape[0]} x {g.shape[1]}; give "
                                  f"one bool per grid cell (True = measured)")
        m = m.astype(bool)
    if not m.any():
        raise FairsplineError("the mask marks no cell as measured; there is nothing to fit")
    # g is never written (the caller's array when it is float) and its masked cells, which may hold
    # anything (NaN for a dropout), are never read: no full-size masked copy.  min and max over the
    # measured cells (``where=``, no temporaries) propagate NaN and reach inf, so they check finiteness too
    on = True if m.all() else m[..., None]
    big = max(-float(np.min(g, where=on, initial=np.inf)), float(np.max(g, where=on, initial=-np.inf)))
    if not np.isfinite(big):
        bad = m & ~np.isfinite(g).all(axis=2)
        i, j = map(int, np.argwhere(bad)[0])
        raise FairsplineError(f"grid cell ({i}, {j}) is marked measured but is {g[i, j].tolist()}; coordinates "
                              f"must be finite — set mask False there ({int(bad.sum())} such cells)")
    if big > 1e150:  # squared distances and energies would overflow
        raise FairsplineError(f"grid coordinates reach {big:.3g}, too large to square without overflow; rescale "
                              f"the grid, e.g. to units near 1")
    return g, m


def _layout(grid, mask, parameterization, adp):
    """Positions of the measured rows/columns in the extended grid, and its size (Nu, Nv)."""
    out = []
    for axis in (0, 1):
        n = grid.shape[axis]
        counts = grid_adp_counts(grid, mask, parameterization, axis) if adp else np.ones(n - 1, np.int64)
        out.append(expand(counts))
    return out


def _fit(grid, mask, layout, mode, segments, alpha, beta, degree, energy, total=None):
    (pos_u, Nu), (pos_v, Nv) = layout
    complete = bool(mask.all())
    dim = grid.shape[2]
    segments = segments or (None, None)
    if complete:
        su = AxisSolver(np.isin(np.arange(Nu), pos_u), mode=mode, segments=segments[0], degree=degree[0],
                        alpha=alpha[0], beta=beta[0])
        sv = AxisSolver(np.isin(np.arange(Nv), pos_v), mode=mode, segments=segments[1], degree=degree[1],
                        alpha=alpha[1], beta=beta[1])
        # B_u^T P, the one product over every cell, serves pass 1 and the RMS
        BtP = su.BK.T @ grid.reshape(grid.shape[0], -1) if mode == "approximate" else None
        Z, _ = su.solve(grid, block=BtP)                      # pass 1: every column along u (eq. 24)
        V, _ = sv.solve(np.transpose(Z, (1, 0, 2)))           # pass 2: every row along v
        V = np.ascontiguousarray(np.transpose(V, (1, 0, 2)))
        sums = None if BtP is None else _separable_sums(grid, BtP, V, su.BK, sv.BK, total)
        t_u, t_v, segs = su.t, sv.t, (su.segments, sv.segments)
    else:
        if mode == "interpolate":
            segs = (Nu - 1, Nv - 1)
            t_u, t_v = np.arange(Nu, dtype=float), np.arange(Nv, dtype=float)
        else:
            segs = tuple(int(s) for s in segments)
            t_u = np.arange(Nu) * (segs[0] / (Nu - 1))
            t_v = np.arange(Nv) * (segs[1] / (Nv - 1))
        V, sums = solve_masked_grid(grid, mask, mode=mode, segments=segs, degree=degree, alpha=alpha, beta=beta,
                                    energy=energy, t_u=t_u[pos_u], t_v=t_v[pos_v])
    surface = UniformBSplineSurface(V, tuple(degree))
    u, v = t_u[pos_u], t_v[pos_v]
    m = int(mask.sum())
    rms = _rms(grid, mask, complete, surface, u, v, m, sums)
    with np.errstate(over="ignore", invalid="ignore"):
        e = grid_energy(V, grid_energy_terms(energy, segs, degree, alpha, beta))
    if not (np.isfinite(rms) and np.isfinite(e) and np.all(np.isfinite(V))):
        raise FairsplineError(f"the fit of a {grid.shape[0]} x {grid.shape[1]} grid gave non-finite values "
                              f"(coordinates up to {float(np.abs(grid[mask]).max()):.3g} overflow the solve); "
                              f"rescale the grid, e.g. to units near 1")
    ins_u = np.setdiff1d(np.arange(t_u.size), pos_u)
    ins_v = np.setdiff1d(np.arange(t_v.size), pos_v)
    return SurfaceFit(surface, (u, v), (t_u[ins_u], t_v[ins_v]), segs, rms, e, int((~mask).sum()), mode, energy)


def _separable_sums(grid, BtP, V, Bu, Bv, total=None):
    r"""(ss, total) of eq. (15) on a complete grid without evaluating the surface at every cell:
    :math:`\|P - B_u V B_v^T\|^2 = \|P\|^2 - 2\langle B_u^T P B_v, V\rangle + \langle A_u V A_v, V\rangle`
    with :math:`A = B^T B`, all of control-net size given :math:`B_u^T P` -- the search for the least
    (Lu, Lv) spent most of its time evaluating.  ``total`` = :math:`\|P\|^2`, the same for every fit."""
    dim = grid.shape[2]
    BtP = BtP.reshape(Bu.shape[1], grid.shape[1], dim)
    if total is None:
        total = float(np.einsum("ijk,ijk->", grid, grid))
    cross = sum(float(np.sum((Bv.T @ BtP[:, :, d].T).T * V[:, :, d])) for d in range(dim))
    Au, Av = (Bu.T @ Bu).tocsr(), (Bv.T @ Bv).tocsr()
    fit = sum(float(np.sum((Av @ (Au @ V[:, :, d]).T).T * V[:, :, d])) for d in range(dim))
    return total - 2.0 * cross + fit, total


def _rms(grid, mask, complete, surface, u, v, m, sums=None):
    r"""sqrt of eq. (15) over the measured cells.

    Approximations bring (ss, total) of the normal-equation identity from their solve (``sums``:
    :func:`_separable_sums`, :func:`~fairspline.core.solvers.solve_masked_grid`).  Where the residual is too
    small for that difference to be exact (below 1e-6 of :math:`\|P\|^2`), and for interpolation, the
    cells are evaluated.
    """
    if sums is not None and sums[0] > 1e-6 * sums[1]:
        return float(np.sqrt(sums[0] / max(m - 1, 1)))
    ss = 0.0
    for rows in _row_chunks(mask.shape):  # evaluated a chunk of rows at a time: no full-size residual
        res = grid[rows] - surface(u[rows], v)
        flat = (res if complete else res[mask[rows]]).reshape(-1)
        ss += float(flat @ flat)
    return float(np.sqrt(ss / max(m - 1, 1)))


def _common(grid, mask, alpha, beta, parameterization, energy, degree, approximate):
    degs = tuple(degree) if np.ndim(degree) else (degree, degree)
    if len(degs) != 2:
        raise FairsplineError(f"degree={degree!r}: give one integer or a (u, v) pair, from 2 to 5 (3 = cubic)")
    pu, pv = (check_degree(int(d) if isinstance(d, (float, np.floating)) and float(d).is_integer() else d)
              for d in degs)
    au, av = _pair(alpha, "alpha")
    bu, bv = _pair(beta, "beta")
    check_weights(au, bu, "along u: ")
    check_weights(av, bv, "along v: ")
    check_method(parameterization)
    if energy not in ENERGIES:
        raise FairsplineError(f"energy is {energy!r}; choose one of {', '.join(ENERGIES)}")
    g, m = _check_grid(grid, mask, max(pu, pv) + 1 if approximate else 2)
    return g, m, (au, av), (bu, bv), (pu, pv)


def interpolate_surface(grid, *, mask=None, alpha=(1.0, 1.0), beta=(1.0, 1.0), parameterization="chord",
                        adp=True, energy="paper", degree=3):
    r"""Fair tensor-product interpolation of a grid with additional rows/columns (paper eq. 18-24).

    The measured cells sit at the joints (u_i, v_j) of a uniform spline with unit knot spacing; inserted
    rows, columns, missing cells and the end conditions are the unknowns minimising the energy.
    ``alpha``/``beta`` are numbers or (u, v) pairs; ``degree`` a number or a (pu, pv) pair.
    """
    g, m, a, b, d = _common(grid, mask, alpha, beta, parameterization, energy, degree, False)
    layout = _layout(g, m, parameterization, adp)
    return _fit(g, m, layout, "interpolate", None, a, b, d, energy)


def approximate_surface(grid, *, mask=None, segments=None, tolerance=None, alpha=(1.0, 1.0), beta=(1.0, 1.0),
                        parameterization="chord", adp=True, energy="paper", degree=3, max_segments=None):
    r"""Fair least-squares tensor-product approximation with additional data points.

    Give ``segments=(Lu, Lv)`` (or one number for both), or ``tolerance`` to search for a minimal pair:
    one whose ``rms_error`` meets the tolerance while neither (Lu - 1, Lv) nor (Lu, Lv - 1) does.
    The search bisects along the diagonal Lu : Lv = Nu : Nv (the extended grid's proportions), then
    bisects Lu with Lv fixed, then Lv with Lu fixed, then steps down in each direction while the
    tolerance is still met.  ``max_segments=(Lu, Lv)`` bounds the search (by default the grid's
    resolution): the cost of a masked fit grows like the 1.5th power of the control points, so a
    memory budget is a bound on the segments (the surface filter derives it from ``max_memory``).
    """
    g, m, a, b, d = _common(grid, mask, alpha, beta, parameterization, energy, degree, True)
    layout = _layout(g, m, parameterization, adp)
    (_, Nu), (_, Nv) = layout
    hi = (Nu - d[0], Nv - d[1])
    total = float(np.einsum("ijk,ijk->", g, g)) if m.all() else None  # ||P||^2, the same for every fit
    fit = lambda s: _fit(g, m, layout, "approximate", s, a, b, d, energy, total)
    if (segments is None) == (tolerance is None):
        raise FairsplineError("give exactly one of segments=(Lu, Lv) or tolerance= (a bound on the RMS error)")
    if segments is not None:
        segs = (segments, segments) if np.ndim(segments) == 0 else tuple(segments)
        if len(segs) != 2 or any(not _integral(s) or not 1 <= s <= h
                                 for s, h in zip(segs, hi)):
            raise FairsplineError(f"segments={segments!r}: a {Nu} x {Nv} grid (inserted rows and columns "
                                  f"included) determines 1 to {hi[0]} segments along u and 1 to {hi[1]} along v")
        return fit(tuple(int(s) for s in segs))
    tol = _check_tolerance(tolerance)
    full = hi
    if max_segments is not None:
        cap = (max_segments, max_segments) if np.ndim(max_segments) == 0 else tuple(max_segments)
        if len(cap) != 2 or any(not _integral(c) or c < 1 for c in cap):
            raise FairsplineError(f"max_segments={max_segments!r}: give one integer >= 1 or a (Lu, Lv) pair")
        hi = (min(hi[0], int(cap[0])), min(hi[1], int(cap[1])))
    meets = tolerance_test(fit, tol)
    cache = meets.fits
    ratio = hi[1] / hi[0]
    diag = lambda k: (k, min(hi[1], max(1, int(np.ceil(k * ratio)))))
    k = least_segments(lambda k: meets(diag(k)), 1, hi[0])
    if k is None:
        capped = " (max_segments)" if hi != full else ""
        raise FairsplineError(f"tolerance={tolerance!r} cannot be reached: even {hi[0]} x {hi[1]} segments{capped} "
                              f"give an RMS error of {cache[diag(hi[0])].rms_error:.3g}; give a larger tolerance")
    Lu, Lv = diag(k)
    Lu = least_segments(lambda k: meets((k, Lv)), 1, Lu, start=Lu)
    Lv = least_segments(lambda k: meets((Lu, k)), 1, Lv, start=Lv)
    while True:  # steps: until neither direction can lose a segment
        if Lu > 1 and meets((Lu - 1, Lv)):
            Lu -= 1
        elif Lv > 1 and meets((Lu, Lv - 1)):
            Lv -= 1
        else:
            return cache[(Lu, Lv)]

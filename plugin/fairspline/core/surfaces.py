r"""Fair tensor-product B-spline surfaces on (nu, nv, dim) grids (paper §3).

Additional rows and columns of data points are inserted where the grid is sparse (``adp``: the robust
rule, or ``"paper"``: the count of an interval is the maximum over all isoparametric curves).

* **Complete grids** take the paper's separable path.  Eq. (24) is the curve problem of every column
  with one shared u-system, so pass 1 factorises that system once and solves all columns as one
  multi-right-hand-side solve; pass 2 does the same along v for every row, the rows filled in pass 1
  included; the result is the tensor interpolation (18) or approximation of the completed grid.  By
  linearity this is :math:`V = F_u P F_v^T`, with :math:`F` the curve operator of each direction.
* **Interpolation with missing cells** (``mask`` False: scanner dropouts, empty bins) solves every
  unknown -- the missing cells, the inserted rows and columns and the end conditions -- jointly in 2-D,
  minimising the ``energy`` (:func:`~fairspline.core.solvers.solve_masked_grid`): ``"thin-plate"``,
  :math:`\alpha(|w_u|^2+|w_v|^2) + \beta(|w_{uu}|^2+2|w_{uv}|^2+|w_{vv}|^2)` (Celniker-Gossard), or
  ``"paper"``, the product functional (16), which leaves any :math:`f(u) + g(v)` unpenalised, so a
  thin-plate term 1e-6 below it makes the minimiser unique.
* **Approximation with missing cells** follows the paper's order: the missing data points are decided
  by the energy first (:func:`~fairspline.core.lattice_fill.fill_missing`, the energy on the cell lattice), then
  the completed grid is approximated, and ``rms_error`` counts the measured cells only.  A fill is thus
  bounded by its hole's rim at every tolerance, and a masked fit costs what a complete one does.
* **Smoothing** (``smoothing``, :mod:`fairspline.core.smoothing`): with a tolerance, by default the fit
  minimises :math:`\|P - BV\|^2 + \lambda E(V)` with enough segments to resolve the data and
  :math:`\lambda` such that ``rms_error`` equals the tolerance, so the energy acts on the measured data
  too; ``smoothing="paper"`` is the paper's formulation (the least segments meeting the tolerance).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .bspline import UniformBSplineSurface, check_degree
from .curves import _auto_tolerance, _check_tolerance, _integral, check_adp, check_smoothing
from .energies import (
    ENERGIES,
    _pair,
    check_energy,
    check_weights,
    grid_energy,
    grid_energy_terms,
)
from .errors import FairsplineError
from .lattice_fill import fill_missing
from .parameterize import check_method, expand, grid_adp_counts
from .search import least_segments, tolerance_test
from .smoothing import PenalizedGrid, penalty_basis, solve_for_tolerance
from .solvers import AxisSolver, _row_chunks, solve_masked_grid
from .stripes import check_anisotropy, directional_beta, stripe_ratio

__all__ = ["SurfaceFit", "interpolate_surface", "approximate_surface", "ENERGIES"]

# cells beyond the measured ones that a masked approximation's fill decides by the energy; farther cells
# (a scan's exterior) take the nearest decided value: the fit there is never output, and the knots near
# the footprint see a smooth continuation
_FILL_REACH = 8
# tolerance="auto" on a grid: the fit departs from the median measured cell by this many times the noise's median
# deviation.  An RMS bound at the noise estimate is not a fair surface on a real scan: scanner noise is
# correlated (face000: 0.011 from neighbouring cells, 0.026 every 2nd, 0.039 every 3rd), which a lattice
# estimate underrates, and the residual is heavy-tailed, so that bound leaves the stripes in (face000 at
# rms 0.011: p99 dihedral 20.7 degrees, more than the raw scan's 20.0).  2.5 times the noise in the median
# measured best between fidelity and fairness on face000 (BENCHMARKS.md: median distance 1.35x MeshLab's
# clean-up, p99 dihedral 0.97x); 2.25 once each side of an occlusion step is fitted by its own data
# (core/step_fit.py, the tessellation's steps trimmed): the steps' rims no longer hold the largest angles,
# and the fit may come closer (face000: median distance 1.15x MeshLab's, p99 dihedral 14.2 degrees)
AUTO_MEDIAN = 2.25
# alpha="auto" where nothing is held out to choose it (a complete grid, holes solved globally): the default
_AUTO_DEFAULT = 0.01
# a smoothed fit takes this many times the least segments whose plain least-squares fit meets the tolerance:
# room for lambda to fair the data (no pattern along the knot lines) at little cost (measured in BENCHMARKS.md)
_RESOLVE = 1.5


@dataclass(frozen=True, eq=False)
class SurfaceFit:
    """Result of a fair surface fit; ``surface`` is a :class:`~fairspline.core.bspline.UniformBSplineSurface`."""

    surface: UniformBSplineSurface
    parameters: tuple  #: (u of each grid row, v of each grid column)
    inserted: tuple  #: (u of the inserted rows, v of the inserted columns)
    segments: tuple  #: (Lu, Lv)
    rms_error: float  #: sqrt of eq. (15) over the measured cells
    energy: float  #: the chosen functional's value
    filled: int  #: missing cells solved as unknowns
    mode: str
    energy_name: str
    smoothing: float = 0.0  #: lambda of the penalised fit (0: the paper's formulation)
    tolerance: float | None = None  #: the tolerance met (the estimated noise for tolerance="auto")
    noise: float | None = None  #: the noise estimate, when tolerance="auto" asked for it
    alpha: tuple | None = None  #: the (u, v) tension alpha="auto" chose (None when alpha was given)
    #: (k, 2) row and column of the measured cells the robust fit rejected as outliers (None: not robust)
    rejected: np.ndarray | None = None
    #: the tiled fit's report (``tile=``): tiles, overlap and its decay and bound, memory, workers; else None
    tiling: dict | None = None
    #: the bending ratio beta_v / beta_u the fit applied (``anisotropy``); None for the isotropic energy
    anisotropy: float | None = None

    def to_scipy(self):
        return self.surface.to_scipy()

    def to_trimesh(self, samples=(50, 50)):
        return self.surface.to_trimesh(samples)

    def to_pyvista(self, samples=(50, 50)):
        return self.surface.to_pyvista(samples)


def _check_grid(grid, mask, minimum):
    try:
        g = np.asarray(grid, dtype=float)  # no copy of a float array
    except (TypeError, ValueError):
        raise FairsplineError("grid must be an (nu, nv, dim) array of numbers") from None
    if g.ndim != 3 or g.shape[2] < 1:
        raise FairsplineError(f"grid has shape {g.shape}; give an (nu, nv, dim) array, e.g. (rows, cols, 3)")
    if g.shape[0] < minimum or g.shape[1] < minimum:
        raise FairsplineError(
            f"grid is {g.shape[0]} x {g.shape[1]}; this fit needs at least {minimum} rows and columns"
        )
    if mask is None:
        m = np.ones(g.shape[:2], bool)
    else:
        m = np.asarray(mask)
        if m.shape != g.shape[:2]:
            raise FairsplineError(
                f"mask has shape {m.shape} but the grid is {g.shape[0]} x {g.shape[1]}; give "
                f"one bool per grid cell (True = measured)"
            )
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
        raise FairsplineError(
            f"grid cell ({i}, {j}) is marked measured but is {g[i, j].tolist()}; coordinates "
            f"must be finite — set mask False there ({int(bad.sum())} such cells)"
        )
    if big > 1e150:  # squared distances and energies would overflow
        raise FairsplineError(
            f"grid coordinates reach {big:.3g}, too large to square without overflow; rescale "
            f"the grid, e.g. to units near 1"
        )
    return g, m


def _layout(grid, mask, parameterization, rule):
    """Positions of the measured rows/columns in the extended grid, and its size (Nu, Nv).  Uniform
    parameters cannot show a gap, so no layout is computed for them."""
    out = []
    for axis in (0, 1):
        n = grid.shape[axis]
        if rule is None or parameterization == "uniform":
            counts = np.ones(n - 1, np.int64)
        else:
            counts = grid_adp_counts(grid, mask, parameterization, axis, **_rule_kw(rule))
        out.append(expand(counts))
    return out


def _rule_kw(rule):
    import inspect

    return {"rule": rule} if "rule" in inspect.signature(grid_adp_counts).parameters else {}


def _extended(grid, mask, layout):
    """The grid on the extended lattice (inserted rows and columns unknown) and its known cells."""
    (pos_u, Nu), (pos_v, Nv) = layout
    if Nu == grid.shape[0] and Nv == grid.shape[1]:
        return grid, mask
    Z = np.zeros((Nu, Nv, grid.shape[2]))
    known = np.zeros((Nu, Nv), bool)
    known[np.ix_(pos_u, pos_v)] = mask
    Z[np.ix_(pos_u, pos_v)] = np.where(mask[..., None], grid, 0.0)
    return Z, known


def _result(V, grid, mask, layout, t_u, t_v, mode, degree, alpha, beta, energy, sums=None, chosen_alpha=None, **extra):
    (pos_u, _), (pos_v, _) = layout
    surface = UniformBSplineSurface(V, tuple(degree))
    segs = surface.segments
    u, v = t_u[pos_u], t_v[pos_v]
    m = int(mask.sum())
    rms = _rms(grid, mask, bool(mask.all()), surface, u, v, m, sums)
    with np.errstate(over="ignore", invalid="ignore"):
        e = grid_energy(V, grid_energy_terms(energy, segs, degree, alpha, beta))
    if not (np.isfinite(rms) and np.isfinite(e) and np.all(np.isfinite(V))):
        raise FairsplineError(
            f"the fit of a {grid.shape[0]} x {grid.shape[1]} grid gave non-finite values "
            f"(coordinates up to {float(np.abs(grid[mask]).max()):.3g} overflow the solve); "
            f"rescale the grid, e.g. to units near 1"
        )
    ins_u = np.setdiff1d(np.arange(t_u.size), pos_u)
    ins_v = np.setdiff1d(np.arange(t_v.size), pos_v)
    return SurfaceFit(
        surface,
        (u, v),
        (t_u[ins_u], t_v[ins_v]),
        segs,
        rms,
        e,
        int((~mask).sum()),
        mode,
        energy,
        alpha=chosen_alpha,
        **extra,
    )


def _separable(values, layout, mode, segments, alpha, beta, degree, total=None, need_sums=True):
    """The paper's separable fit (eq. 24) of a complete grid: control points, parameters and, for
    approximation, (ss, total) of the residual over every cell."""
    (pos_u, Nu), (pos_v, Nv) = layout
    segments = segments or (None, None)
    su = AxisSolver(
        np.isin(np.arange(Nu), pos_u), mode=mode, segments=segments[0], degree=degree[0], alpha=alpha[0], beta=beta[0]
    )
    sv = AxisSolver(
        np.isin(np.arange(Nv), pos_v), mode=mode, segments=segments[1], degree=degree[1], alpha=alpha[1], beta=beta[1]
    )
    # B_u^T P, the one product over every cell, serves pass 1 and the RMS
    BtP = su.BK.T @ values.reshape(values.shape[0], -1) if mode == "approximate" else None
    Z, _ = su.solve(values, block=BtP)  # pass 1: every column along u (eq. 24)
    V, _ = sv.solve(np.transpose(Z, (1, 0, 2)))  # pass 2: every row along v
    V = np.ascontiguousarray(np.transpose(V, (1, 0, 2)))
    sums = _separable_sums(values, BtP, V, su.BK, sv.BK, total) if BtP is not None and need_sums else None
    return V, su.t, sv.t, sums


def _uniform_t(N, L):
    return np.arange(N) * (L / (N - 1))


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


def _options(alpha, beta, parameterization, energy, degree):
    """The checked (alpha, beta, degree) pairs of a surface fit."""
    degs = tuple(degree) if np.ndim(degree) else (degree, degree)
    if len(degs) != 2:
        raise FairsplineError(f"degree={degree!r}: give one integer or a (u, v) pair, from 2 to 5 (3 = cubic)")
    pu, pv = (
        check_degree(int(d) if isinstance(d, (float, np.floating)) and float(d).is_integer() else d) for d in degs
    )
    au, av = _pair(alpha, "alpha")
    bu, bv = _pair(beta, "beta")
    check_weights(au, bu, "along u: ")
    check_weights(av, bv, "along v: ")
    check_method(parameterization)
    check_energy(energy)
    return (au, av), (bu, bv), (pu, pv)


def _common(grid, mask, alpha, beta, parameterization, energy, degree, approximate):
    a, b, d = _options(alpha, beta, parameterization, energy, degree)
    g, m = _check_grid(grid, mask, max(d) + 1 if approximate else 2)
    return g, m, a, b, d


def interpolate_surface(
    grid,
    *,
    mask=None,
    alpha=(0.01, 0.01),
    beta=(1.0, 1.0),
    parameterization="chord",
    adp=True,
    energy="thin-plate",
    degree=3,
    local=True,
    tile=None,
    client=None,
    overlap=None,
    out=None,
    tile_progress=None,
    store=None,
):
    r"""Fair tensor-product interpolation of a grid with additional rows/columns (paper eq. 18-24).

    The measured cells sit at the joints (u_i, v_j) of a uniform spline with unit knot spacing; inserted
    rows, columns, missing cells and the end conditions are the unknowns minimising the energy.
    ``alpha``/``beta`` are numbers or (u, v) pairs; ``degree`` a number or a (pu, pv) pair; ``adp`` True
    (the robust rule), ``"paper"`` (the paper's rule) or False.

    The defaults (thin plate, alpha = 0.01) are the best of the fills measured on a noisy sheet and a real
    DEM with holes (BENCHMARKS.md): the product functional leaves f(u) + g(v) free and fills real
    terrain 2-5x worse, and stretching (alpha = 1) makes holes in smooth sheets sag.  The paper's own
    setting is ``energy="paper", alpha=1``.

    ``alpha="auto"`` (thin plate; for DEMs and other rough height fields): the tension is chosen from
    :data:`~fairspline.core.hole_windows.AUTO_ALPHAS` by predicting the measured cells next to each hole
    from beyond them (:func:`~fairspline.core.hole_windows.choose_alpha`), reported as ``fit.alpha``;
    where there is nothing to hold out (a complete grid) it is 0.01.

    ``local`` (default True): each hole is solved in its own window of the grid, 10 measured cells wider
    (:mod:`fairspline.core.hole_windows`), which equals the global solve to :math:`O(0.27^{10})` of the
    data's variation; the global solve is used where an inserted row or column crosses a window or the
    windows would cover the grid, and always with ``local=False``.

    Parameters
    ----------
    grid : (nu, nv, 3) array_like
        The scan grid; cells outside ``mask`` may hold anything (NaN too) and are not read.
    mask : (nu, nv) bool array_like, optional
        True where a cell is measured (default: every finite cell).
    alpha, beta : float or (float, float)
        Stretching and bending weights of the energy (paper eq. 1, 16), along u and v; ``alpha`` may
        be ``"auto"`` (thin plate only, see above).
    parameterization : {"chord", "centripetal", "uniform"}
        How the measured rows and columns are spaced before the additional data points are counted.
    adp : bool or "paper"
        Insert additional rows and columns where data is lacking: True the robust rule, ``"paper"``
        the paper's rule (its Fig. 2, per isoparametric curve, the maximum over the grid), False none.
    energy : str
        A name of :data:`fairspline.core.energies.ENERGIES`: ``"thin-plate"`` or ``"paper"``.
    degree : int or (int, int)
        The spline degree along u and v, 2 to 5.
    local : bool
        Solve each hole in its own window where that equals the global solve (see above).
    tile : int or (int, int), optional
        Fit tile by tile, each tile of this many grid cells solved on a window that overlaps its
        neighbours (:mod:`fairspline.core.tiles`); the control net is assembled into one and equals the
        single-domain fit to ``fit.tiling["bound"]`` of the relief.  ``grid`` and ``mask`` may then be
        memory maps or dask arrays, read one window at a time.
    client : optional
        Where the tiles run: None (one after another in this process, memory bounded by the tile), a
        ``dask.distributed.Client`` (on its workers, each task retried), or any executor with
        ``submit()`` returning futures.
    overlap : int or (int, int), optional
        Knot spans each window reaches beyond its tile; None chooses them from the decay of the
        influence (:func:`fairspline.core.tiles.overlap_for`).
    out : callable, optional
        ``out(shape, dtype)`` returns the array (e.g. a memory map) in which a tiled fit assembles its
        control net.
    tile_progress : callable, optional
        ``tile_progress(done, total)``, called in this process as each tile of a tiled fit is assembled.
    store : MutableMapping, optional
        Finished tiles of a tiled fit by key (resume): a tile found there is not solved again, and each
        tile solved is put there (a dict of its own control points and its shares of the residual and
        energy); ``fit.tiling["resumed"]`` counts the tiles taken from it.

    Returns
    -------
    SurfaceFit
        ``surface`` (evaluate on a grid: ``surface(u, v)``), ``parameters`` (u of each grid row, v of
        each column), ``inserted``, ``segments`` (Lu, Lv), ``rms_error`` (0 up to rounding),
        ``energy``, ``filled`` (the missing cells solved).

    Raises
    ------
    FairsplineError
        A grid that is not (nu, nv, 3), too few measured cells, or a bad parameter.

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, §3 (eq. 16-24).

    Examples
    --------
    >>> import numpy as np, fairspline as fs
    >>> u, v = np.meshgrid(np.arange(6.0), np.arange(5.0), indexing="ij")
    >>> grid = np.dstack([u, v, np.sin(u / 2) * np.cos(v / 3)])
    >>> mask = np.ones((6, 5), bool)
    >>> mask[2, 2] = False  # a missing cell: an unknown the energy fills
    >>> sfit = fs.interpolate_surface(grid, mask=mask)
    >>> sfit.segments, sfit.filled
    ((5, 4), 1)
    >>> bool(np.allclose(sfit.surface(*sfit.parameters)[mask], grid[mask]))
    True
    """
    auto = isinstance(alpha, str) and alpha.strip().lower() == "auto"
    if tile is not None:
        if auto:
            raise FairsplineError(
                "alpha='auto' chooses the tension from every hole of the grid at once; with tile= give a "
                "number (e.g. the alpha an untiled fit of a part of the grid chose)"
            )
        if not local:
            raise FairsplineError("a tiled fit decides each hole in its own window: give local=True with tile=")
        opts = dict(tile=tile, client=client, overlap=overlap, out=out, progress=tile_progress, store=store)
        return _tiled(
            grid,
            mask,
            "interpolate",
            opts,
            None,
            0.0,
            alpha,
            beta,
            parameterization,
            adp,
            energy,
            degree,
        )
    if auto and energy != "thin-plate":
        raise FairsplineError(
            f"alpha='auto' chooses the thin-plate tension; give energy='thin-plate' or a number (energy={energy!r})"
        )
    g, m, a, b, d = _common(grid, mask, _AUTO_DEFAULT if auto else alpha, beta, parameterization, energy, degree, False)
    layout = _layout(g, m, parameterization, check_adp(adp))
    (pos_u, Nu), (pos_v, Nv) = layout
    t_u, t_v = np.arange(Nu, dtype=float), np.arange(Nv, dtype=float)
    extra = {}
    if m.all():
        V, t_u, t_v, _ = _separable(g, layout, "interpolate", None, a, b, d)
    else:
        from .hole_windows import choose_alpha, hole_windows

        windows = hole_windows(m, max_share=np.inf) if local or auto else None
        chosen, fills = choose_alpha(g, m, windows, d, b) if auto else (None, None)
        if chosen is not None:
            a = extra["chosen_alpha"] = (chosen, chosen)
        V = _windowed(g, m, layout, windows, d, a, b, energy, fills) if local else None
        if V is None:
            Z, known = _extended(g, m, layout)
            V = solve_masked_grid(Z, known, degree=d, alpha=a, beta=b, energy=energy)
    return _result(V, g, m, layout, t_u, t_v, "interpolate", d, a, b, energy, **extra)


def _windowed(g, m, layout, windows, degree, alpha, beta, energy, fills=None):
    """The masked interpolation with each hole solved in its own window of the measured grid
    (:mod:`fairspline.core.hole_windows`), then the separable interpolation (eq. 24) of the completed grid,
    the paper's pass 1 and 2 with the inserted rows and columns as their unknowns.  None where the global
    solve is used: a window crossed by an inserted row or column (it couples to the hole), or windows
    covering more cells than the grid (nothing saved).  ``fills``: the windows' values already solved
    (:func:`~fairspline.core.hole_windows.choose_alpha`), None where a window is to be solved here."""
    from .hole_windows import _MAX_SHARE, window_fill

    if windows is None or sum(c.size for _, c in windows) >= _MAX_SHARE * m.size:
        return None
    (pos_u, _), (pos_v, _) = layout
    for win, _ in windows:
        for s, pos in zip(win, (pos_u, pos_v)):
            if pos[s.stop - 1] - pos[s.start] != s.stop - 1 - s.start:
                return None
    filled = np.where(m[..., None], g, 0.0)
    for k, (win, cells) in enumerate(windows):
        if fills is not None and fills[k] is not None:
            filled[win][cells] = fills[k]
            continue
        filled[win][cells] = window_fill(g[win], m[win], cells, degree, alpha, beta, energy)
    V, _, _, _ = _separable(filled, layout, "interpolate", None, alpha, beta, degree)
    return V


def approximate_surface(
    grid,
    *,
    mask=None,
    segments=None,
    tolerance=None,
    alpha=(0.01, 0.01),
    beta=(1.0, 1.0),
    parameterization="chord",
    adp=True,
    energy="thin-plate",
    degree=3,
    max_segments=None,
    smoothing="auto",
    robust=True,
    anisotropy=1.0,
    tile=None,
    client=None,
    overlap=None,
    out=None,
    tile_progress=None,
    store=None,
):
    r"""Fair least-squares tensor-product approximation with additional data points.

    Give ``segments=(Lu, Lv)`` (or one number for both), or ``tolerance`` (a number, or ``"auto"``: the
    noise estimated from the grid) to meet with ``rms_error``.

    ``smoothing``:

    * ``"auto"`` (default): with a tolerance, the penalised fit :math:`\|P - BV\|^2 + \lambda E(V)`:
      the segments are the coarsest of the grid's resolution halved k times whose plain least-squares
      fit comes within 80 % of the tolerance, and :math:`\lambda` brings ``rms_error`` to the tolerance.
      With ``segments`` the fit is the paper's.
    * ``"paper"``: the paper's formulation.  With a tolerance, a minimal pair of segments: one whose
      ``rms_error`` meets the tolerance while neither (Lu - 1, Lv) nor (Lu, Lv - 1) does; the search
      bisects along the diagonal Lu : Lv = Nu : Nv, then bisects Lu with Lv fixed, then Lv with Lu
      fixed, then steps down in each direction while the tolerance is still met.
    * a number :math:`\lambda \ge 0`: the penalised fit with that weight, on ``segments`` or on the
      least segments (as for ``"paper"``) meeting the tolerance.

    ``max_segments=(Lu, Lv)`` bounds the segments (by default the grid's resolution).

    ``robust`` (default True): measured cells the fit cannot explain within the noise (spikes, mixed
    pixels) are rejected and become unknowns that the energy fills, like missing cells
    (:mod:`fairspline.core.robust`); ``fit.rejected`` lists them, ``rms_error`` counts the kept cells.
    It applies to the smoothed fits; the paper's formulation (``smoothing="paper"``, or ``segments``
    with the default smoothing) is the paper's fit of every measured cell, as is interpolation.

    ``anisotropy`` (scanner stripes, :mod:`fairspline.core.stripes`): the ratio r of the bending
    weight along v to that along u, applied as :math:`(\beta_u/\sqrt r, \beta_v\sqrt r)` (the twist
    term :math:`2\sqrt{\beta_u\beta_v}|w_{uv}|^2` unchanged); 1 (default) is the isotropic energy.
    ``"auto"``: :math:`r = \hat\sigma_v^2/\hat\sigma_u^2` from the noise that the lattice
    differences along u and along v see (:func:`~fairspline.core.stripes.stripe_ratio`): stripes (an
    error shared along a scan line) read as noise across the lines, which then bend more.
    ``fit.anisotropy`` holds the ratio used.

    Parameters
    ----------
    grid : (nu, nv, 3) array_like
        The scan grid; cells outside ``mask`` are not read.
    mask : (nu, nv) bool array_like, optional
        True where a cell is measured (default: every finite cell).
    segments : int or (int, int), optional
        The segments (Lu, Lv); exclusive with ``tolerance``.
    tolerance : float or "auto", optional
        The bound on ``rms_error`` over the measured cells (paper eq. 15); ``"auto"`` derives it from
        the grid's estimated noise (``noise`` in the result).
    alpha, beta : float or (float, float)
        Stretching and bending weights of the energy (paper eq. 1, 16), along u and v.
    parameterization : {"chord", "centripetal", "uniform"}
    adp : bool or "paper"
        As for :func:`interpolate_surface`.
    energy : str
        A name of :data:`fairspline.core.energies.ENERGIES`.
    degree : int or (int, int)
        2 to 5.
    max_segments : (int, int), optional
        The most segments the tolerance search may take.
    smoothing : "auto", "paper" or float
        As above.
    robust : bool
        Reject and fill the outliers of a smoothed fit (see above).
    anisotropy : float or "auto"
        The bending ratio beta_v / beta_u (see above).
    tile, client, overlap, out, tile_progress, store
        Fit tile by tile, as for :func:`interpolate_surface`; needs ``segments`` and a numeric
        ``smoothing`` (lambda, or the paper's least squares), and ``robust=False``.

    Returns
    -------
    SurfaceFit
        ``surface``, ``parameters``, ``inserted``, ``segments`` (Lu, Lv), ``rms_error``, ``energy``,
        ``filled``, ``smoothing`` (the lambda used), ``tolerance`` (the one met), ``noise`` and
        ``rejected``.

    Raises
    ------
    FairsplineError
        Neither or both of ``segments`` and ``tolerance``, more segments than the data determines, a
        tolerance no fit meets, or a bad grid or parameter.

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, §3 (eq. 13-15 along each direction, 16-24 for the grid).

    Examples
    --------
    >>> import numpy as np, fairspline as fs
    >>> u, v = np.meshgrid(np.linspace(0, 1, 40), np.linspace(0, 1, 30), indexing="ij")
    >>> z = np.sin(3 * u) * np.cos(2 * v) + np.random.default_rng(0).normal(0, 0.01, u.shape)
    >>> sfit = fs.approximate_surface(np.dstack([u, v, z]), tolerance=0.02)
    >>> bool(sfit.rms_error <= 0.02)
    True
    >>> fs.approximate_surface(np.dstack([u, v, z]), segments=(8, 6)).segments
    (8, 6)
    """
    check = check_smoothing(smoothing)
    paper = check == "paper" or (check == "auto" and segments is not None)
    ratio = check_anisotropy(anisotropy)
    if ratio == "auto":
        from .noise import estimate_noise_directions

        if tile is not None:
            raise FairsplineError(
                "anisotropy='auto' estimates the noise along u and v on the whole grid; with tile= give a "
                "number (e.g. the fit.anisotropy an untiled fit of a part of the grid chose)"
            )
        g, m = _check_grid(grid, mask, 2)
        ratio = stripe_ratio(*estimate_noise_directions(g, m)) if g.shape[2] == 3 and m.sum() > 64 else 1.0
    if ratio != 1.0:
        beta = directional_beta(_pair(beta, "beta"), ratio)
    done = lambda fit: fit if ratio == 1.0 else dataclasses.replace(fit, anisotropy=ratio)
    if tile is not None:
        if (segments is None) == (tolerance is None):
            raise FairsplineError(
                "give exactly one of segments=(Lu, Lv) or tolerance= (a bound on the RMS error, or 'auto')"
            )
        if tolerance is not None and check != "auto":
            raise FairsplineError(
                f"a tiled fit to a tolerance chooses lambda and the segments from a sample of tiles "
                f"(smoothing='auto'); smoothing={smoothing!r} would search the segments over the whole grid: "
                f"give smoothing='auto', or segments= with this smoothing"
            )
        if robust and not paper:
            raise FairsplineError(
                "robust=True rejects outliers by refitting the whole grid; with tile= give robust=False "
                "(and mark known outliers False in the mask)"
            )
        lam = 0.0 if paper else None if tolerance is not None else float(check)
        if tolerance is not None:
            segments = ("tolerance", tolerance, max_segments)
        opts = dict(tile=tile, client=client, overlap=overlap, out=out, progress=tile_progress, store=store)
        return done(
            _tiled(grid, mask, "approximate", opts, segments, lam, alpha, beta, parameterization, adp, energy, degree)
        )
    kw = dict(
        segments=segments,
        tolerance=tolerance,
        alpha=alpha,
        beta=beta,
        parameterization=parameterization,
        adp=adp,
        energy=energy,
        degree=degree,
        max_segments=max_segments,
        smoothing=smoothing,
    )
    if not robust or paper:
        return done(_approximate_surface(grid, mask=mask, **kw))
    from .robust import robust_surface

    g, m = _check_grid(grid, mask, 2)
    return done(robust_surface(lambda mm: _approximate_surface(g, mask=mm, **kw), g, m, tolerance))


def _approximate_surface(
    grid,
    *,
    mask,
    segments,
    tolerance,
    alpha,
    beta,
    parameterization,
    adp,
    energy,
    degree,
    max_segments,
    smoothing,
):
    """:func:`approximate_surface` without the robust loop."""
    g, m, a, b, d = _common(grid, mask, alpha, beta, parameterization, energy, degree, True)
    smoothing = check_smoothing(smoothing)
    if (segments is None) == (tolerance is None):
        raise FairsplineError(
            "give exactly one of segments=(Lu, Lv) or tolerance= (a bound on the RMS error, or 'auto')"
        )
    layout = _layout(g, m, parameterization, check_adp(adp))
    (pos_u, Nu), (pos_v, Nv) = layout
    paper = smoothing == "paper" or (smoothing == "auto" and segments is not None)
    # least squares needs a data point per control point; a penalised fit takes knots at the data
    hi = (Nu - d[0], Nv - d[1]) if paper or smoothing == 0 else (Nu - 1, Nv - 1)
    if segments is not None:
        segs = (segments, segments) if np.ndim(segments) == 0 else tuple(segments)
        if len(segs) != 2 or any(not _integral(s) or not 1 <= s <= h for s, h in zip(segs, hi)):
            raise FairsplineError(
                f"segments={segments!r}: a {Nu} x {Nv} grid (inserted rows and columns "
                f"included) determines 1 to {hi[0]} segments along u and 1 to {hi[1]} along v"
            )
        segs = tuple(int(s) for s in segs)
    noise = median_target = None
    if tolerance is not None:
        if isinstance(tolerance, str) and tolerance.strip().lower() == "auto":
            from .noise import estimate_noise_grid
            from .robust import floored_noise_grid

            noise, tol = _auto_tolerance(lambda: floored_noise_grid(estimate_noise_grid, g, m), _extent(g, m))
            if noise is not None:
                median_target = AUTO_MEDIAN * 0.6745 * noise
        else:
            tol = _check_tolerance(tolerance)
    full = hi
    if max_segments is not None:
        cap = (max_segments, max_segments) if np.ndim(max_segments) == 0 else tuple(max_segments)
        if len(cap) != 2 or any(not _integral(c) or c < 1 for c in cap):
            raise FairsplineError(f"max_segments={max_segments!r}: give one integer >= 1 or a (Lu, Lv) pair")
        hi = (min(hi[0], int(cap[0])), min(hi[1], int(cap[1])))
    extra = dict(tolerance=None if tolerance is None else tol, noise=noise)
    if paper:
        return _paper_approximation(
            g,
            m,
            layout,
            segs if segments is not None else None,
            tol if tolerance is not None else None,
            hi,
            full,
            tolerance,
            a,
            b,
            d,
            energy,
            extra,
        )
    Z, known = _extended(g, m, layout)
    filled = Z if known.all() else fill_missing(Z, known, energy, a, b, reach=_FILL_REACH)
    terms_of = lambda s: grid_energy_terms(energy, s, d, a, b)

    def penalized(s):
        t_u, t_v = _uniform_t(Nu, s[0]), _uniform_t(Nv, s[1])
        pg = PenalizedGrid(t_u, t_v, filled, s, d, terms_of(s), penalty_basis(energy, s, d, a, b))
        return pg, t_u, t_v

    def rss(pg, V, t_u, t_v, ss=None):
        # the identity of pg.fit over every cell where all are measured and it is exact (see _rms)
        if known.all() and ss is not None and ss > 1e-6 * pg.total:
            return None
        return pg.masked_rss(V, known)

    def result(pg, V, t_u, t_v, lam, ss):
        sums = (ss, pg.total) if known.all() else None
        return _result(V, g, m, layout, t_u, t_v, "approximate", d, a, b, energy, sums, smoothing=float(lam), **extra)

    if segments is not None:  # a fixed lambda on fixed segments
        pg, t_u, t_v = penalized(segs)
        V, ss = pg.fit(smoothing)
        return result(pg, V, t_u, t_v, smoothing, ss)
    count = int(m.sum())
    if smoothing == "auto":

        def search(s, tol, median=None):
            pg, t_u, t_v = penalized(s)

            def fit(lam):
                V, ss = pg.fit(lam, rtol=1e-8, rss=known.all() and median is None)  # to 1e-8: enough to place lambda
                if median is not None:
                    med, r = pg.masked_median(V, known, judged)
                    return (V, r), med
                r = rss(pg, V, t_u, t_v, ss)
                return (V, ss), (ss if r is None else r)

            # the RMS's model: the measured cells' share of the residual over every cell (the filled cells are
            # smooth); the median's (tolerance="auto") keeps every cell's, whose lambda its figures were measured at
            share = None if median is not None or known.all() else count / known.size
            try:
                guess = pg.guess_lambda(tol * tol * (count - 1), share)
                lam, (V, ss), _ = solve_for_tolerance(
                    fit,
                    median or tol,
                    pg.scale,
                    count,
                    guess=guess,
                    measure=(lambda x: x) if median is not None else None,
                    # the model predicts an RMS: it guides the RMS search; the median's (tolerance="auto") keeps
                    # its steps, whose lambda the auto tolerance's figures were measured at
                    model=pg.rms_model(tol * tol * (count - 1), count, share) if median is None else None,
                )
            except FairsplineError as e:
                capped = " (max_segments)" if hi != full else ""
                raise FairsplineError(
                    f"tolerance={tolerance!r} cannot be reached: even {s[0]} x {s[1]} segments"
                    f"{capped} give an RMS error above it ({e}); give a larger tolerance"
                ) from None
            return pg, V, t_u, t_v, lam, ss

        if median_target is not None:
            judged = _not_planar(filled, known)
            # tolerance="auto": the fit whose median distance to the measured cells is AUTO_MEDIAN times the
            # noise's, found on half the resolution first for the RMS that then picks the segments
            half = (max(1, hi[0] // 2), max(1, hi[1] // 2))
            try:
                pg, V, t_u, t_v, lam, ss = search(half, tol, median_target)
                tol = float(np.sqrt(ss / max(count - 1, 1)))
                s = _resolving_segments(filled, known, g, m, layout, hi, tol, a, b, d, tolerance)
            except FairsplineError:  # half the resolution cannot come that close: the full one decides
                s = half = hi
            if s != half or s == hi:
                pg, V, t_u, t_v, lam, ss = search(s, tol, median_target)
            extra["tolerance"] = float(np.sqrt(ss / max(count - 1, 1)))
            return result(pg, V, t_u, t_v, lam, ss)
        s = _resolving_segments(filled, known, g, m, layout, hi, tol, a, b, d, tolerance)
        pg, V, t_u, t_v, lam, ss = search(s, tol)
        return result(pg, V, t_u, t_v, lam, ss)

    # a fixed lambda: the least segments meeting the tolerance, searched as in the paper's formulation
    def fixed(s):
        pg, t_u, t_v = penalized(s)
        V, ss = pg.fit(smoothing)
        return result(pg, V, t_u, t_v, smoothing, ss)

    return _least_segments_search(fixed, hi, full, tol, tolerance)


def _not_planar(Z, known):
    """The known cells that count in the median of tolerance="auto": all but those whose 3 x 3 neighbourhood is
    exactly planar (every second difference 0, as on a quantised image's constant background), where any
    fair fit is exact, so that a flat background half the grid wide cannot decide the median alone."""
    if min(known.shape) < 3:
        return known
    tiny = 1e-12 * max(float(np.abs(Z[known]).max()), 1e-300)
    flat = np.zeros(known.shape, bool)
    c = (slice(1, -1), slice(1, -1))
    du = np.abs(Z[2:, 1:-1] - 2 * Z[1:-1, 1:-1] + Z[:-2, 1:-1]).max(axis=2) <= tiny
    dv = np.abs(Z[1:-1, 2:] - 2 * Z[1:-1, 1:-1] + Z[1:-1, :-2]).max(axis=2) <= tiny
    around = known[2:, 1:-1] & known[:-2, 1:-1] & known[1:-1, 2:] & known[1:-1, :-2] & known[c]
    flat[c] = du & dv & around
    out = known & ~flat
    return out if out.sum() >= 16 else known


def _extent(g, m):
    pts = g[m]
    return float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0


def _masked_rss(values, known, surface, t_u, t_v):
    """Residual sum of squares over the known cells, evaluated a chunk of rows at a time."""
    ss = 0.0
    for rows in _row_chunks(known.shape):
        res = values[rows] - surface(t_u[rows], t_v)
        # squared distances first, then the known ones: gathering the (cells, dim) residuals cost more than
        # the evaluation
        ss += float(np.einsum("ijk,ijk->ij", res, res)[known[rows]].sum())
    return ss


def _resolving_segments(filled, known, g, m, layout, hi, tol, alpha, beta, degree, tolerance):
    """Segments that resolve the data at this tolerance: ``_RESOLVE`` times the least segments whose plain
    least-squares fit of the completed grid meets it (the paper's search, over the measured cells), at
    most ``hi``; ``hi`` itself where plain least squares cannot meet it (lambda decides there).

    Below the noise level a least-squares fit only gets closer by following the noise, so halving the
    resolution until it gets *within* the tolerance picked near-interpolating segments on noisy fields:
    30x slower than this and farther from the truth (scripts/bench, section 2)."""
    Nu, Nv = filled.shape[:2]
    trivial = ((np.arange(Nu), Nu), (np.arange(Nv), Nv))
    count = int(m.sum())
    ls_max = (min(hi[0], Nu - degree[0]), min(hi[1], Nv - degree[1]))  # a data point per control point
    total = float(np.einsum("ijk,ijk->", filled, filled)) if known.all() else None

    class _Fit:  # the least-squares rms, in the shape the paper's search reads
        def __init__(self, s):
            V, t_u, t_v, sums = _separable(filled, trivial, "approximate", s, alpha, beta, degree, total, known.all())
            if sums is not None and sums[0] > 1e-6 * sums[1]:
                ss = sums[0]
            else:
                ss = _masked_rss(filled, known, UniformBSplineSurface(V, tuple(degree)), t_u, t_v)
            self.rms_error = float(np.sqrt(ss / max(count - 1, 1)))

    try:
        least = _least_segments_search(_Fit, ls_max, ls_max, tol, tolerance).segments_
    except FairsplineError:  # not even the finest well-posed least squares meets it
        return hi
    return (min(hi[0], int(np.ceil(_RESOLVE * least[0]))), min(hi[1], int(np.ceil(_RESOLVE * least[1]))))


def _paper_approximation(g, m, layout, segs, tol, hi, full, tolerance, a, b, d, energy, extra):
    """The paper's formulation: the separable fit of the grid, its missing cells filled by the energy first."""
    G = g if m.all() else fill_missing(g, m, energy, a, b, reach=_FILL_REACH)
    total = float(np.einsum("ijk,ijk->", g, g)) if m.all() else None  # ||P||^2, the same for every fit

    def fit(s):
        V, t_u, t_v, sums = _separable(G, layout, "approximate", s, a, b, d, total, m.all())
        return _result(V, g, m, layout, t_u, t_v, "approximate", d, a, b, energy, sums, **extra)

    if segs is not None:
        return fit(segs)
    return _least_segments_search(fit, hi, full, tol, tolerance)


def _least_segments_search(fit, hi, full, tol, tolerance):
    """A minimal (Lu, Lv) meeting the tolerance (see :func:`approximate_surface`, ``smoothing="paper"``)."""
    meets = tolerance_test(fit, tol)
    cache = meets.fits
    ratio = hi[1] / hi[0]
    diag = lambda k: (k, min(hi[1], max(1, int(np.ceil(k * ratio)))))
    k = least_segments(lambda k: meets(diag(k)), 1, hi[0], error=lambda k: cache[diag(k)].rms_error / tol)
    if k is None:
        capped = " (max_segments)" if hi != full else ""
        best = min((f.rms_error for f in cache.values()), default=float("inf"))
        raise FairsplineError(
            f"tolerance={tolerance!r} cannot be reached: up to {hi[0]} x {hi[1]} segments{capped} the "
            f"least RMS error is {best:.3g} (plain least squares grows ill-posed as the segments "
            f"approach the grid's resolution); give a larger tolerance, or smoothing='auto'"
        )
    Lu, Lv = diag(k)
    Lu = least_segments(lambda k: meets((k, Lv)), 1, Lu, start=Lu)
    Lv = least_segments(lambda k: meets((Lu, k)), 1, Lv, start=Lv)
    while True:  # steps: until neither direction can lose a segment
        if Lu > 1 and meets((Lu - 1, Lv)):
            Lu -= 1
        elif Lv > 1 and meets((Lu, Lv - 1)):
            Lv -= 1
        else:
            out = cache[(Lu, Lv)]
            if not hasattr(out, "segments"):
                out.segments_ = (Lu, Lv)
            return out


def _tiled(
    grid,
    mask,
    mode,
    opts,
    segments,
    lam,
    alpha,
    beta,
    parameterization,
    adp,
    energy,
    degree,
):
    """The tiled fit (:mod:`fairspline.core.tiles`) behind ``tile=``: the global choices checked here, once;
    ``opts`` the tiling's own keywords (tile, client, overlap, out, progress, store)."""
    from .tiles import fit_tiled

    a, b, d = _options(alpha, beta, parameterization, energy, degree)
    rule = check_adp(adp)
    if not hasattr(grid, "shape") or len(grid.shape) != 3:
        grid = np.asarray(grid, dtype=float)
        if grid.ndim != 3:
            raise FairsplineError(f"grid has shape {grid.shape}; give an (nu, nv, dim) array, e.g. (rows, cols, 3)")
    nu, nv = grid.shape[:2]
    if rule is not None and parameterization != "uniform":
        if hasattr(grid, "__dask_graph__"):
            raise FairsplineError(
                f"adp with parameterization={parameterization!r} counts the inserted rows from the chord lengths "
                f"of the whole grid in one pass; for a dask array give adp=False (or parameterization='uniform'), "
                f"or pass a memory map"
            )
        m = None if mask is None else np.asarray(mask, bool)
        if m is None:
            m = np.ones((nu, nv), bool)
            for i in range(0, nu, 1024):
                m[i : i + 1024] = np.isfinite(np.asarray(grid[i : i + 1024], float)).all(axis=2)
        (_, Nu), (_, Nv) = _layout(np.asarray(grid, float), m, parameterization, rule)
        if (Nu, Nv) != (nu, nv):
            raise FairsplineError(
                f"the ADP rule inserts {Nu - nu} rows and {Nv - nv} columns into this grid; an inserted line spans "
                f"the whole grid and couples every tile it crosses, so a tiled fit cannot reproduce it: give "
                f"adp=False (or parameterization='uniform'), or tile=None"
            )
    segs = None
    extra = {}
    if mode == "approximate" and lam is None:  # to a tolerance: the segments and lambda from a sample of tiles
        _, tolerance, max_segments = segments
        segments, lam, extra = _sampled_choice(grid, mask, opts["tile"], tolerance, max_segments, a, b, energy, d)
    if mode == "approximate":
        hi = (nu - d[0], nv - d[1]) if lam == 0 else (nu - 1, nv - 1)
        segs = (segments, segments) if np.ndim(segments) == 0 else tuple(segments)
        if len(segs) != 2 or any(not _integral(s) or not 1 <= s <= h for s, h in zip(segs, hi)):
            raise FairsplineError(
                f"segments={segments!r}: a {nu} x {nv} grid determines 1 to {hi[0]} segments along u and 1 to "
                f"{hi[1]} along v"
            )
        segs = tuple(int(s) for s in segs)
    V, (t_u, t_v), (ss, count), e, filled, report = fit_tiled(
        grid,
        mask,
        mode=mode,
        segments=segs,
        lam=lam,
        alpha=a,
        beta=b,
        degree=d,
        energy=energy,
        reach=_FILL_REACH,
        **opts,
    )
    if extra:
        report["sample"] = extra.pop("sample")
    surface = UniformBSplineSurface(V, d)
    rms = float(np.sqrt(ss / max(count - 1, 1)))
    if not (np.isfinite(rms) and np.isfinite(e)):
        raise FairsplineError("the tiled fit gave non-finite values; rescale the grid, e.g. to units near 1")
    none = np.zeros(0)
    return SurfaceFit(
        surface,
        (t_u, t_v),
        (none, none),
        surface.segments,
        rms,
        float(e),
        filled,
        mode,
        energy,
        smoothing=float(lam),
        tiling=report,
        **extra,
    )


def _sampled_choice(grid, mask, tile, tolerance, max_segments, alpha, beta, energy, degree):
    """The segments and lambda of a tiled fit to a tolerance, chosen once for the whole grid: the
    single-domain fit to the tolerance (smoothing 'auto', no ADP) of up to four sample windows of one tile
    each, at the centres of the grid's quadrants (its centre along an axis shorter than two tiles); the
    segments are the windows' median knot density scaled to the grid, lambda the windows' median (lambda
    weighs the energy per data point, the same at the same density).  Returns (segments, lambda, extra)."""
    nu, nv = grid.shape[:2]
    T = (tile, tile) if np.ndim(tile) == 0 else tuple(tile)
    w = (min(int(T[0]), nu), min(int(T[1]), nv))

    def starts(n, k):
        pos = [(n - k) // 2] if n < 2 * k else [n // 4 - k // 2, (3 * n) // 4 - k // 2]
        return sorted({min(max(0, p), n - k) for p in pos})

    samples = []
    for i in starts(nu, w[0]):
        for j in starts(nv, w[1]):
            box = (slice(i, i + w[0]), slice(j, j + w[1]))
            gw = np.asarray(grid[box], float)
            mw = np.isfinite(gw).all(axis=2) if mask is None else np.asarray(mask[box], bool)
            if mw.sum() < 16 * max(degree) ** 2:
                continue
            f = _approximate_surface(
                gw,
                mask=mw,
                segments=None,
                tolerance=tolerance,
                alpha=alpha,
                beta=beta,
                parameterization="uniform",
                adp=False,
                energy=energy,
                degree=degree,
                max_segments=max_segments,
                smoothing="auto",
            )
            samples.append(
                {
                    "box": (i, j, w[0], w[1]),
                    "segments": f.segments,
                    "lambda": f.smoothing,
                    "tolerance": f.tolerance,
                    "rms_error": f.rms_error,
                    "noise": f.noise,
                }
            )
    if not samples:
        raise FairsplineError(
            f"no tile-sized sample window of the grid holds enough measured cells to choose the segments and "
            f"lambda for tolerance={tolerance!r}; give segments= and smoothing= instead"
        )
    dens = [np.median([s["segments"][k] / (w[k] - 1) for s in samples]) for k in (0, 1)]
    segs = tuple(int(min(max(1, round(dk * (n - 1))), n - 1)) for dk, n in zip(dens, (nu, nv)))
    lam = float(np.median([s["lambda"] for s in samples]))
    tol = float(np.median([s["tolerance"] for s in samples]))
    noise = [s["noise"] for s in samples if s["noise"] is not None]
    return segs, lam, {"sample": samples, "tolerance": tol, "noise": float(np.median(noise)) if noise else None}

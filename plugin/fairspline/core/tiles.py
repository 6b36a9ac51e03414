r"""One grid fitted tile by tile, with one seamless control net.

A B-spline surface is one control net, and any net gives a C2 surface, so tiles need no blending: each
tile is solved on a *window* of the grid that reaches ``M`` knot spans beyond it, and keeps only the
control points of its own part.  The knots, the parameters and the energy's weights are the global
ones (the window's knots are the global knots between its first and last span, its cells keep their
global parameters), so the window's problem is the global one restricted to the window's spans, with
free boundaries where the window ends inside the grid.  Its solution differs from the global fit by
the response to that cut, which decays geometrically into the window:

* fair interpolation (:math:`V = F_u Z F_v^T`, paper eq. 24): the rows of the interpolation operator F
  fall by :math:`\rho = 2 - \sqrt 3 \approx 0.27` per span for cubics (degree 5: 0.43), whatever alpha;
* penalised least squares :math:`(A_u \otimes A_v + \lambda K) V = B_u^T P B_v`: the inverse of the
  1-D operator :math:`A + \lambda_1 (\alpha K_1 + \beta K_2)` falls by a rate that grows towards 1
  with :math:`\lambda_1 = \lambda L_v / N_v`, the weight of the energy per data point of the mode
  constant along the other direction (the slowest: any variation along v adds energy and speeds the
  decay).

:func:`overlap_for` measures :math:`\rho` on the 1-D operator of the actual degree, weights, lambda
and data density, and takes the least M with :math:`\rho^M \le` ``eps`` (default 1e-8): the seam error
relative to the data's relief is then of the order of :math:`\rho^M` (tests/core/test_tiles.py measures
it against the single-domain fit, and that it grows when the overlap is cut).

Missing cells are decided before the tiles, each hole in its own window of the grid, exactly as the
single-domain fit decides them: interpolation with the holes' windows of
:mod:`~fairspline.core.hole_windows` (the default ``local=True`` path), approximation with the lattice
fill (:func:`~fairspline.core.lattice_fill.fill_missing`), which is local to each hole exactly (its
stencils reach two cells; windows aligned to its coarse blocks).  A tile boundary through a hole thus
sees the same fill on both sides.

Scheduling is duck-typed (this module imports no scheduler): ``client`` is None (tiles one after
another in this process), or anything with ``submit(fn, *args, **kw)`` returning futures with
``.result()``.  With a ``dask.distributed.Client`` each task is submitted with ``retries``
(:data:`TILE_RETRIES`, for exceptions in a task); a worker lost mid-run is handled by the scheduler,
which recomputes the tasks that were running or whose results lived on it (up to
``distributed.scheduler.allowed-failures`` losses per task, default 3).  A tile's window and mask are
scattered to the workers (``client.scatter``), not put in the task graph; data it was given is the one
thing dask cannot recompute, so a tile whose window was on a lost worker is sent again by the driver
(``"resent"`` in the report).

Memory per worker (:func:`memory_bound`): one task holds its window of W = (T + 2M/d)^2 cells
(T the tile in cells, d the spans per cell; larger where a hole's window reaches beyond it) and its
window's control net, so for ``dim`` coordinates

.. math:: \text{bytes} \approx 8\,\text{dim}\,(c_g W + c_n n_w) + 16 (n_u^2 + n_v^2) + \text{held} + \text{base},

with :math:`c_g` copies of the window's values (the window, its completed copy, the transposes of the
separable passes or the penalised system's data and right-hand side, the residual's; measured on the
resident set: about 9 for interpolation, 6 for approximation), :math:`c_n` control-net-sized vectors
(8 for the conjugate-gradient state, 2 for interpolation), :math:`n_u, n_v` the window's control points
per direction (the preconditioner's dense eigenbases) and the worker's base (Python, numpy, scipy,
dask: ~150 MB).  What a worker holds besides the running task: the inputs of the tasks queued on it
(the driver keeps two in flight per worker thread: one more window of :math:`(8\,\text{dim} + 1) W`
bytes), the results not yet gathered (:math:`8\,\text{dim}` bytes per own control point, two tasks'),
and the holes' fills, which stay on the workers until the fit ends (:math:`8\,\text{dim}` bytes per
missing cell, all of them, as one worker may hold them all, and on a dask worker some 6 kB of state per
hole's result).
"""

from __future__ import annotations

import inspect
import os
import time
from dataclasses import dataclass

import numpy as np

from .errors import FairsplineError

__all__ = [
    "overlap_for",
    "plan_axis",
    "memory_bound",
    "iter_grid_values",
    "fit_tiled",
    "TILE_RETRIES",
    "EPS",
]

#: the seam error bound, relative to the relief, that :func:`overlap_for` aims at
EPS = 1e-8
#: retries of a failed tile task (dask's ``retries=``): exceptions in the task, e.g. a MemoryError
TILE_RETRIES = 3
#: cells a hole window of a tiled approximation reaches beyond its hole: the lattice fill's stencils
#: reach 2 cells, its far cells (beyond ``_FILL_REACH`` = 8) read the nearest 4 x 4 blocks
APPROX_HOLE_MARGIN = 12
#: the lattice fill's coarse blocks (lattice_fill.fill_missing's ``coarse``): hole windows are aligned to them
_COARSE = 4
_BASE_BYTES = 150 << 20
#: what a dask worker holds per result beyond its data (its task's state and spec): 5.6 kB measured with
#: dask.distributed 2026.11 (10^4 results of 8 kB on one worker: 13.6 kB each of resident set)
_KEY_BYTES = 6 << 10
# the windows' conjugate gradients: tighter than a single-domain fit's 1e-10, so that the seams, not the
# solver, set the difference to the global fit
_RTOL = 1e-13


def _decay(column, mid):
    """The geometric rate at which |column| falls away from index ``mid`` (its envelope, both sides)."""
    a = np.abs(np.asarray(column, float))
    top = a.max()
    d = np.abs(np.arange(a.size) - mid)
    env = np.array([a[d >= k].max() for k in range(1, int(d.max()))]) / top
    k = np.arange(1, env.size + 1)
    ok = env > 1e-12  # above rounding
    ok[: min(3, ok.size)] = False  # the first spans carry the kernel's shape, not its rate
    if ok.sum() < 3:
        return 0.1
    # the envelope of an oscillating kernel (a penalised spline's) falls in steps: its fitted slope is the rate
    slope = np.polyfit(k[ok], np.log(env[ok]), 1)[0]
    return float(min(np.exp(slope), 0.999))


def overlap_for(mode, degree, alpha, beta, lam=0.0, density=1.0, eps=EPS, other_density=1.0):
    r"""Knot spans M a window must reach beyond its tile along one direction, and the decay rate.

    Parameters
    ----------
    mode : {"interpolate", "approximate"}
    degree : int
    alpha, beta : float
        The energy's weights along this direction.
    lam : float
        The penalised fit's lambda (approximation).
    density : float
        Cells per knot span along this direction (approximation).
    eps : float
        The relative seam error aimed at: :math:`\rho^M \le \varepsilon`.
    other_density : float
        Cells per knot span along the other direction: the energy per data point of the slowest mode
        is :math:`\lambda / \text{other\_density}`.

    Returns
    -------
    (int, float)
        M and :math:`\rho`, the influence's decay per knot span.
    """
    from .banded import _gram_bands
    from .bspline import _local, stiffness_bands

    p = int(degree)
    L = 160
    if mode == "interpolate":
        from .solvers import InterpolationOperator

        F = InterpolationOperator(L + 1, p, alpha, beta).F
        rho = _decay(F[:, L // 2], L // 2 + (p - 1) // 2)
    else:
        import scipy.linalg as sl

        N = max(int(round(density * L)), L + p) + 1
        t = np.arange(N) * (L / (N - 1))
        seg, vals = _local(t, L, p, 0)
        n = L + p
        AD = _gram_bands(seg, vals, n)
        KD = alpha * stiffness_bands(L, p, 1) + beta * stiffness_bands(L, p, 2)
        D = AD + (lam / max(other_density, 1e-300)) * KD
        M = np.zeros((n, n))
        for k in range(D.shape[0]):
            M += np.diag(D[k, : n - k], k) + (np.diag(D[k, : n - k], -k) if k else 0)
        e = np.zeros(n)
        e[n // 2] = 1.0
        col = sl.solve(M + 1e-14 * np.trace(M) / n * np.eye(n), e, assume_a="pos")
        rho = _decay(col, n // 2)
    M = int(np.ceil(np.log(eps) / np.log(rho))) + p
    return M, rho


def plan_axis(n_ctrl, L, tile_spans, M):
    """Tiles along one axis: the owns partition the ``n_ctrl`` = L + p control points, each window
    reaching ``M`` spans beyond its own (clipped to [0, L]); a last tile under a quarter of the others is
    merged into its neighbour.

    Parameters
    ----------
    n_ctrl : int
        Control points along the axis (L + p).
    L : int
        Knot spans along the axis.
    tile_spans : int
        Control points each tile owns (the last one: the rest).
    M : int
        The overlap in knot spans.

    Returns
    -------
    list of ((a, b), (k0, k1))
        Own control points [a, b) and window spans [k0, k1).
    """
    tile_spans = max(1, int(tile_spans))
    edges = list(range(0, L, tile_spans)) + [n_ctrl]
    if len(edges) > 2 and n_ctrl - edges[-2] < max(1, tile_spans // 4):  # no sliver at the edge
        edges.pop(-2)
    return [((a, b), (max(0, a - M), min(L, b + M))) for a, b in zip(edges[:-1], edges[1:])]


def _cells(L, N, k0, k1):
    """Cells i of the global parameters t_i = i L / (N - 1) with k0 <= t_i <= k1 (a slice)."""
    h = L / (N - 1)
    i0 = int(np.ceil(k0 / h - 1e-9))
    i1 = int(np.floor(k1 / h + 1e-9))
    return slice(max(0, i0), min(N, i1 + 1))


def memory_bound(window_cells, ctrl, dim=3, mode="approximate", *, tasks=1, own_ctrl=0, hole_cells=0, hole_tasks=0):
    """Bytes one worker holds at its peak (see the module's notes).

    Parameters
    ----------
    window_cells : int
        Cells of the largest window.
    ctrl : (int, int)
        Its control points (n_u, n_v).
    dim : int
        Coordinates per cell.
    mode : {"approximate", "interpolate"}
    tasks : int
        Tasks a worker thread is given at once (one runs, the rest wait with their inputs).
    own_ctrl : int
        Control points of the largest tile's own part (its result).
    hole_cells : int
        Missing cells: their fills stay on the workers until the fit ends.
    hole_tasks : int
        Holes (one task each): a scheduler's worker keeps some state per result it holds
        (:data:`_KEY_BYTES`).

    Returns
    -------
    int
        Bytes, the worker's base (Python and its libraries) included.
    """
    nu, nv = ctrl
    cg, cn = (6, 8) if mode == "approximate" else (9, 2)
    dense = 16 * (nu * nu + nv * nv) if mode == "approximate" else 8 * (nu * nu + nv * nv)
    task = 8 * dim * (cg * window_cells + cn * nu * nv) + dense
    held = (max(int(tasks), 1) - 1) * (8 * dim + 1) * window_cells + 8 * dim * (
        max(int(tasks), 1) * own_ctrl + hole_cells
    )
    held += _KEY_BYTES * int(hole_tasks)
    return int(task + held + _BASE_BYTES)


def iter_grid_values(sfit, rows=1024):
    """The fitted surface at the grid's cells, ``rows`` grid rows at a time, in bounded memory.

    Parameters
    ----------
    sfit : SurfaceFit
        A surface fit (tiled or not).
    rows : int
        Grid rows per block.

    Yields
    ------
    (slice, (rows, nv, dim) ndarray)
        The block's rows and the surface there: ``sfit.surface(*sfit.parameters)`` on those rows.
    """
    u, v = sfit.parameters
    for i in range(0, u.size, int(rows)):
        s = slice(i, min(i + int(rows), u.size))
        yield s, sfit.surface(u[s], v)


# ----------------------------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class _Spec:
    """What every tile task shares: the global fit's choices."""

    mode: str
    degree: tuple
    alpha: tuple
    beta: tuple
    energy: str
    lam: float
    shape: tuple  # (Nu, Nv) grid cells
    segments: tuple  # (Lu, Lv) global
    reach: int  # the lattice fill's reach (approximation)


def _fill_interp(Zw, mw, cells, spec):
    """The fill of one hole window by the masked interpolation (as the single-domain ``local=True``
    path): the values (cells, dim) of its ``cells``."""
    from .hole_windows import window_fill

    return window_fill(Zw, mw, cells, spec.degree, spec.alpha, spec.beta, spec.energy)


def _fill_approx(Zw, mw, cells, spec):
    from .lattice_fill import fill_missing

    return fill_missing(Zw, mw, spec.energy, spec.alpha, spec.beta, reach=spec.reach)[cells]


def _hole_task(Zw, mw, cells, spec):
    fill = _fill_interp if spec.mode == "interpolate" else _fill_approx
    return fill(np.asarray(Zw, float), np.asarray(mw, bool), cells, spec)


def _peak_rss():
    """This process's peak resident set in bytes: VmHWM where Linux has it (getrusage's ru_maxrss survives
    exec, so a worker started by a large process reports that process's size), else ru_maxrss."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024
    except (ImportError, OSError):
        return 0


def _tile_task(Zw, mw, box, holes, fills, own, spans, spec):
    """Solve one window; return its own control points and its share of the RSS and energy.

    ``Zw`` (cells of ``box``, dim), ``mw`` its mask; ``holes`` [(hole box, cells)] and ``fills`` their
    values; ``own`` ((a, b), (c, d)) the own control points, ``spans`` ((k0, k1), (l0, l1)) the window's."""
    from .bspline import UniformBSplineSurface
    from .energies import grid_energy, grid_energy_terms

    Z = np.where(np.asarray(mw, bool)[..., None], np.asarray(Zw, float), 0.0)
    mw = np.asarray(mw, bool)
    for (hb, cells), vals in zip(holes, fills):
        # the part of the hole's cells inside this window
        su = slice(max(hb[0].start, box[0].start), min(hb[0].stop, box[0].stop))
        sv = slice(max(hb[1].start, box[1].start), min(hb[1].stop, box[1].stop))
        if su.start >= su.stop or sv.start >= sv.stop:
            continue
        full = np.zeros(cells.shape + (Z.shape[2],))
        full[cells] = vals
        sub = (
            slice(su.start - hb[0].start, su.stop - hb[0].start),
            slice(sv.start - hb[1].start, sv.stop - hb[1].start),
        )
        dst = (
            slice(su.start - box[0].start, su.stop - box[0].start),
            slice(sv.start - box[1].start, sv.stop - box[1].start),
        )
        c = cells[sub]
        Z[dst][c] = full[sub][c]
    (k0, k1), (l0, l1) = spans
    Lw = (k1 - k0, l1 - l0)
    (Nu, Nv), (Lu, Lv) = spec.shape, spec.segments
    # the window's cells at their global parameters, shifted to the window's first knot
    t_u = np.arange(box[0].start, box[0].stop) * (Lu / (Nu - 1)) - k0
    t_v = np.arange(box[1].start, box[1].stop) * (Lv / (Nv - 1)) - l0
    t_u, t_v = np.clip(t_u, 0.0, Lw[0]), np.clip(t_v, 0.0, Lw[1])
    d = spec.degree
    if spec.mode == "interpolate":
        from .solvers import AxisSolver

        # the separable fair interpolation (eq. 24) of the completed window: every column, then every row
        axes = [
            AxisSolver(np.ones(n, bool), mode="interpolate", degree=p, alpha=al, beta=be)
            for n, p, al, be in zip(Z.shape[:2], d, spec.alpha, spec.beta)
        ]
        W, _ = axes[0].solve(Z)
        V, _ = axes[1].solve(np.transpose(W, (1, 0, 2)))
        V = np.transpose(V, (1, 0, 2))
    else:
        from .smoothing import PenalizedGrid, penalty_basis

        terms = grid_energy_terms(spec.energy, Lw, d, spec.alpha, spec.beta)
        pg = PenalizedGrid(t_u, t_v, Z, Lw, d, terms, penalty_basis(spec.energy, Lw, d, spec.alpha, spec.beta))
        V, _ = pg.fit(spec.lam, rtol=_RTOL, maxiter=1000)
    (a, b), (c, e) = own
    mine = V[a - k0 : b - k0, c - l0 : e - l0]
    # the residual over the measured cells whose parameters lie in the own spans
    su_, sv_ = (a, min(b, Lu)), (c, min(e, Lv))
    iu = (t_u + k0 >= su_[0]) & ((t_u + k0 < su_[1]) | (b > Lu) | (su_[1] == Lu))
    iv = (t_v + l0 >= sv_[0]) & ((t_v + l0 < sv_[1]) | (e > Lv) | (sv_[1] == Lv))
    surf = UniformBSplineSurface(V, tuple(d))
    ss, count = 0.0, 0
    if iu.any() and iv.any():
        R = np.asarray(Zw, float)[np.ix_(iu, iv)] - surf(t_u[iu], t_v[iv])
        mm = mw[np.ix_(iu, iv)]
        R = R[mm]
        ss, count = float(np.einsum("ij,ij->", R, R)) if R.size else 0.0, int(mm.sum())
    # the energy over the own spans: the controls of those spans with the terms of that many segments
    s_u, s_v = (su_[0], min(su_[1], Lu)), (sv_[0], min(sv_[1], Lv))
    energy = 0.0
    if s_u[1] > s_u[0] and s_v[1] > s_v[0]:
        Vs = V[s_u[0] - k0 : s_u[1] - k0 + d[0], s_v[0] - l0 : s_v[1] - l0 + d[1]]
        terms = grid_energy_terms(spec.energy, (s_u[1] - s_u[0], s_v[1] - s_v[0]), d, spec.alpha, spec.beta)
        energy = grid_energy(Vs, terms)
    return np.ascontiguousarray(mine), ss, count, energy, (os.uname().nodename, os.getpid()), _peak_rss()


# ------------------------------------------------------------------------------------------------ driver


class _Runner:
    """Submits tasks to ``client`` (duck-typed) or runs them here."""

    def __init__(self, client):
        self.client = client
        self.dasklike = client is not None and hasattr(client, "gather") and hasattr(client, "scheduler_info")
        kw = {}
        if client is not None:
            try:
                params = inspect.signature(client.submit).parameters
            except (TypeError, ValueError):
                params = {}
            if "retries" in params:
                kw["retries"] = TILE_RETRIES
            if "pure" in params:
                kw["pure"] = False
        self.kw = kw
        workers = 1
        if self.dasklike:
            try:
                workers = max(1, sum(self.client.nthreads().values()))
            except Exception:  # noqa: BLE001 - an unusual client: the default
                workers = 2
        elif client is not None:
            workers = getattr(client, "_max_workers", 2) or 2
        self.in_flight = 2 * workers
        self.per_worker = 1 if client is None else 2  # tasks a worker thread holds at once

    def submit(self, fn, *args):
        if self.client is None:
            return _Done(fn(*args))
        return self.client.submit(fn, *args, **self.kw)

    def window(self, grid, box, scatter=False):
        """The grid's cells in ``box``: a numpy array, or on a dask client a future: for a dask array its
        window computed on the cluster; with ``scatter`` the window sent to a worker (``client.scatter``)
        rather than inside the task graph, which dask warns of above 10 MB."""
        part = grid[box]
        if hasattr(part, "__dask_graph__"):
            if self.dasklike and hasattr(self.client, "compute"):
                return self.client.compute(part)
            return np.asarray(part)
        part = np.ascontiguousarray(part)
        if scatter and self.dasklike and hasattr(self.client, "scatter"):
            for attempt in range(TILE_RETRIES + 1):
                try:
                    return self.client.scatter(part, hash=False)
                except OSError:  # the worker it was sent to was lost meanwhile: the scheduler picks another
                    if attempt == TILE_RETRIES:
                        raise
                    time.sleep(1.0 + attempt)
        return part

    def lost(self, error):
        """Whether a task failed because a worker holding its scattered input was lost (dask cannot
        recompute data it was given): the driver sends the window again."""
        return self.dasklike and "CancelledError" in [c.__name__ for c in type(error).__mro__]

    def value(self, fut):
        """What a task argument needs: the future itself on a dask client (resolved on the worker)."""
        return fut if self.dasklike else fut.result()

    def describe(self):
        if self.client is None:
            return "in-process"
        try:
            return str(self.client.scheduler.address)
        except AttributeError:
            return type(self.client).__name__


class _Done:
    def __init__(self, value):
        self._v = value

    def result(self):
        return self._v


def _read_mask(grid, mask):
    """The mask as a bool ndarray (read whole: one byte per cell), and the finite-check and relief of the
    measured cells, a block of rows at a time (the grid is never read whole)."""
    nu, nv, dim = grid.shape
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != (nu, nv):
            raise FairsplineError(
                f"mask has shape {m.shape} but the grid is {nu} x {nv}; give one bool per grid cell (True = measured)"
            )
        m = m.astype(bool, copy=False)
    else:
        m = np.empty((nu, nv), bool)
    step = max(1, (1 << 21) // max(nv * dim, 1))
    lo, hi = np.full(dim, np.inf), np.full(dim, -np.inf)
    for i in range(0, nu, step):
        s = slice(i, min(i + step, nu))
        block = np.asarray(grid[s], float)
        if mask is None:
            m[s] = np.isfinite(block).all(axis=2)
        mb = m[s]
        if mb.any():
            pts = block[mb]
            if not np.isfinite(pts).all():
                bad = np.argwhere(mb & ~np.isfinite(block).all(axis=2))[0]
                raise FairsplineError(
                    f"grid cell ({int(bad[0]) + i}, {int(bad[1])}) is marked measured but is not finite; "
                    f"set mask False there"
                )
            lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
    if not m.any():
        raise FairsplineError("the mask marks no cell as measured; there is nothing to fit")
    if max(np.abs(lo).max(), np.abs(hi).max()) > 1e150:
        raise FairsplineError("grid coordinates reach above 1e150, too large to square; rescale the grid")
    return m, lo, hi


def _hole_boxes(m, mode):
    """[(box, cells)] of the holes, each decided in its own window as the single-domain fit does."""
    from .hole_windows import WINDOW_MARGIN, hole_windows

    margin = WINDOW_MARGIN if mode == "interpolate" else APPROX_HOLE_MARGIN
    wins = hole_windows(m, margin=margin, max_share=np.inf)
    if wins is None:
        raise FairsplineError("a hole's window holds no measured cell; there is nothing to fill it from")
    if mode == "interpolate":
        return wins
    out = []
    nu, nv = m.shape
    for win, cells in wins:  # aligned to the lattice fill's coarse blocks, so that its blocks are the global ones
        a0, b0 = (win[0].start // _COARSE) * _COARSE, (win[1].start // _COARSE) * _COARSE
        a1 = min(nu, -(-win[0].stop // _COARSE) * _COARSE)
        b1 = min(nv, -(-win[1].stop // _COARSE) * _COARSE)
        c = np.zeros((a1 - a0, b1 - b0), bool)
        c[win[0].start - a0 : win[0].stop - a0, win[1].start - b0 : win[1].stop - b0] = cells
        out.append(((slice(a0, a1), slice(b0, b1)), c))
    return out


def fit_tiled(
    grid,
    mask,
    *,
    mode,
    tile,
    client,
    segments,
    lam,
    alpha,
    beta,
    degree,
    energy,
    overlap=None,
    out=None,
    progress=None,
    reach=8,
    store=None,
):
    """The tiled fit (see the module's notes); the public doors are ``interpolate_surface`` and
    ``approximate_surface`` with ``tile=``, which check the options first.

    Parameters
    ----------
    grid, mask
        The grid (array, memory map or dask array) and its mask (or None: the finite cells).
    mode : {"interpolate", "approximate"}
    tile : int or (int, int)
        Tile size in grid cells.
    client
        None, or an executor with ``submit()`` (a dask Client).
    segments : (int, int) or None
        The global segments (approximation; interpolation: the cells' joints).
    lam : float
        The global lambda.
    alpha, beta, degree : pairs
        The energy's weights and the degrees along u and v.
    energy : str
    overlap : int or (int, int), optional
        Knot spans; None: :func:`overlap_for`.
    out : callable, optional
        ``out(shape, dtype)``: the array the net is assembled in.
    progress : callable, optional
        ``progress(done, total)`` per tile assembled.
    reach : int
        The lattice fill's reach (approximation).
    store : MutableMapping, optional
        Finished tiles by key ``"a-b_c-d"`` (own control points [a, b) x [c, d)): taken from it instead
        of solved, and each solved tile put there as {"mine", "ss", "count", "energy"}.  The caller keeps
        it to one plan (grid, tile and fit options).

    Returns
    -------
    (V, (t_u, t_v), (ss, count), energy, filled, report)
    """
    shape = tuple(grid.shape)
    if len(shape) != 3 or shape[2] < 1:
        raise FairsplineError(f"grid has shape {shape}; give an (nu, nv, dim) array, e.g. (rows, cols, 3)")
    nu, nv, dim = shape
    T = (tile, tile) if np.ndim(tile) == 0 else tuple(tile)
    if len(T) != 2 or any(not float(x).is_integer() or x < 1 for x in T):
        raise FairsplineError(
            f"tile={tile!r}: give a tile size in grid cells (an integer >= 1, or a (rows, cols) pair)"
        )
    T = (int(T[0]), int(T[1]))
    d = tuple(degree)
    if min(nu, nv) < max(d) + 1:
        raise FairsplineError(f"grid is {nu} x {nv}; this fit needs at least {max(d) + 1} rows and columns")
    m, lo, hi = _read_mask(grid, mask)
    relief = float(hi[-1] - lo[-1])
    L = (nu - 1, nv - 1) if mode == "interpolate" else tuple(segments)
    dens = ((nu - 1) / L[0], (nv - 1) / L[1])
    if overlap is None:
        Mu, ru = overlap_for(mode, d[0], alpha[0], beta[0], lam, dens[0], other_density=dens[1])
        Mv, rv = overlap_for(mode, d[1], alpha[1], beta[1], lam, dens[1], other_density=dens[0])
    else:
        if np.ndim(overlap) == 0:
            overlap = (overlap, overlap)
        Mu, Mv = (int(x) for x in overlap)
        if min(Mu, Mv) < 0:
            raise FairsplineError(f"overlap={overlap!r}: give knot spans >= 0 (None chooses them)")
        ru = overlap_for(mode, d[0], alpha[0], beta[0], lam, dens[0], other_density=dens[1])[1]
        rv = overlap_for(mode, d[1], alpha[1], beta[1], lam, dens[1], other_density=dens[0])[1]
    plan_u = plan_axis(L[0] + d[0], L[0], round(T[0] / dens[0]), Mu)
    plan_v = plan_axis(L[1] + d[1], L[1], round(T[1] / dens[1]), Mv)
    holes = _hole_boxes(m, mode) if not m.all() else []
    spec = _Spec(mode, d, tuple(alpha), tuple(beta), energy, float(lam), (nu, nv), L, int(reach))
    run = _Runner(client)
    # the holes first: each its own task; their futures go to the tiles that see them
    hole_futs = [run.submit(_hole_task, run.window(grid, hb), m[hb], cells, spec) for hb, cells in holes]
    net = (L[0] + d[0], L[1] + d[1], dim)
    V = np.empty(net) if out is None else out(net, np.float64)
    tiles = [(pu, pv) for pu in plan_u for pv in plan_v]
    pending, done = [], 0
    ss = count = 0
    energy_sum = 0.0
    workers, peaks = {}, {}
    biggest = 0

    resumed = resent = 0

    def key_of(own_u, own_v):
        return f"{own_u[0]}-{own_u[1]}_{own_v[0]}-{own_v[1]}"

    def collect(item):
        nonlocal ss, count, energy_sum, done, resent
        (own_u, own_v), fut, again = item
        if isinstance(fut, dict):  # taken from the store
            mine, s, c, e = fut["mine"], float(fut["ss"]), int(fut["count"]), float(fut["energy"])
            who, peak = None, 0
        else:
            for attempt in range(TILE_RETRIES + 1):
                try:
                    mine, s, c, e, who, peak = fut.result()
                    break
                except Exception as err:  # noqa: BLE001 - only a lost window is sent again
                    if attempt == TILE_RETRIES or not run.lost(err):
                        raise
                    resent += 1
                    fut = again()
            if store is not None:
                store[key_of(own_u, own_v)] = {"mine": mine, "ss": s, "count": c, "energy": e}
        V[own_u[0] : own_u[1], own_v[0] : own_v[1]] = mine
        ss, count, energy_sum = ss + s, count + c, energy_sum + e
        if who is not None:
            key = f"{who[0]}:{who[1]}"
            workers[key] = workers.get(key, 0) + 1
            peaks[key] = max(peaks.get(key, 0), peak)
        done += 1
        if progress is not None:
            progress(done, len(tiles))

    for (own_u, span_u), (own_v, span_v) in tiles:
        kept = None if store is None else store.get(key_of(own_u, own_v))
        if kept is not None:
            resumed += 1
            collect(((own_u, own_v), kept, None))
            continue
        box = (_cells(L[0], nu, *span_u), _cells(L[1], nv, *span_v))
        mine = [
            k
            for k, (hb, _) in enumerate(holes)
            if hb[0].start < box[0].stop
            and box[0].start < hb[0].stop
            and hb[1].start < box[1].stop
            and box[1].start < hb[1].stop
        ]
        cells_w = (box[0].stop - box[0].start) * (box[1].stop - box[1].start)
        biggest = max([biggest, cells_w] + [holes[k][1].size for k in mine])

        def submit(box=box, mine=mine, own=(own_u, own_v), spans=(span_u, span_v)):
            return run.submit(
                _tile_task,
                run.window(grid, box, scatter=True),
                run.window(m, box, scatter=True),
                box,
                [holes[k] for k in mine],
                [run.value(hole_futs[k]) for k in mine],
                own,
                spans,
                spec,
            )

        pending.append(((own_u, own_v), submit(), submit))
        while len(pending) >= run.in_flight:
            collect(pending.pop(0))
    while pending:
        collect(pending.pop(0))
    hole_futs.clear()  # the fills held on the workers are released
    win_ctrl = (
        max(k1 - k0 for _, (k0, k1) in plan_u) + d[0],
        max(k1 - k0 for _, (k0, k1) in plan_v) + d[1],
    )
    report = {
        "tile": T,
        "tiles": (len(plan_u), len(plan_v)),
        "overlap": (Mu, Mv),
        "decay": (ru, rv),
        "bound": (float(ru**Mu), float(rv**Mv)),
        "holes": len(holes),
        "window_cells": int(biggest),
        "memory_bound_bytes": memory_bound(
            biggest,
            win_ctrl,
            dim,
            mode,
            tasks=run.per_worker,
            own_ctrl=max(b - a for (a, b), _ in plan_u) * max(b - a for (a, b), _ in plan_v),
            hole_cells=int((~m).sum()),
            hole_tasks=len(holes) if run.dasklike else 0,
        ),
        "executor": run.describe(),
        "retries": TILE_RETRIES if "retries" in run.kw else 0,
        "workers": workers,
        "peak_rss_bytes": peaks,
        "relief": relief,
        "resumed": resumed,
        "resent": resent,
    }
    t_u = np.arange(nu) * (L[0] / (nu - 1))
    t_v = np.arange(nv) * (L[1] / (nv - 1))
    return V, (t_u, t_v), (ss, count), energy_sum, int((~m).sum()), report

"""Memory: what a surface solve is estimated to need, checked before any allocation, and the bound a
memory limit puts on a tolerance search."""

from __future__ import annotations

import math

from ..core.errors import FairsplineError

__all__ = ["available_memory", "estimate_memory", "estimate_tessellation", "check_tessellation"]

#: Peak bytes per lattice sample of the tessellation: the surface and its normal on the whole lattice
#: (the derivatives are evaluated block by block of rows), the curvature fields and directions, the
#: faces, and the layer the job runner writes.  Measured with tracemalloc on face000 at resolution 1, 2
#: and 3: 221, 258 and 272 bytes (454 before the block-wise evaluation); 1.4x the largest.
TESSELLATION_BYTES = 380


def available_memory():
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``).

    Returns
    -------
    int or None
        None where the system does not say (not Linux), and then no limit is applied by default.
    """
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def estimate_memory(grid_shape, segments, masked, mode):
    """Rough peak bytes of one surface solve: the grid and its chunked products, and the sparse factor.

    Complete grids take the separable path, a few grid-sized arrays.  A masked solve factorises a 2-D
    banded system of n unknowns in a nested-dissection order, whose factor grows like n^1.5; 40 n^1.5
    bytes is 1.6-2.1x the peaks measured on 80^2-1000^2 grids with holes (about 20-25 n^1.5, e.g.
    582 MB for a 300 x 300-segment approximation, 1075 MB for interpolating a 250 x 250 grid).

    Parameters
    ----------
    grid_shape : (int, int)
        The scan grid's cells (nu, nv).
    segments : (int, int)
        The spline's segments (Lu, Lv) (for interpolation, the grid's shape).
    masked : bool
        Whether the grid has missing cells (the joint 2-D solve) or not (the separable passes).
    mode : {"approximate", "interpolate"}

    Returns
    -------
    int
        Bytes.
    """
    nu, nv = grid_shape
    cells = nu * nv
    base = cells * 3 * 8 * 4  # the grid, chunked right-hand sides, evaluations
    if not masked:
        return base
    if mode == "interpolate":
        n = (nu + 2) * (nv + 2) + cells
    else:
        n = (segments[0] + 3) * (segments[1] + 3)
    return int(base + 40 * n**1.5 + 49 * 8 * n)  # + the matrix in band storage


def _mb(nbytes):
    x = nbytes / 2**20
    return f"{x:,.0f}" if x >= 10 else f"{x:.2g}"


def _memory_limit(limit_mb):
    """Bytes allowed: max_memory in MB, or (0) the memory available; None where unknown."""
    return float(limit_mb) * 2**20 if limit_mb else available_memory()


def _memory_error(need, limit_mb, what, mode="approximate"):
    """The refusal, advising only what the run can change (mode=approximate only during interpolation)."""
    limit = _memory_limit(limit_mb)
    # an interpolation has no segments to lower: its unknowns are the grid's
    fewer = (
        "mode=approximate rather than interpolate"
        if mode == "interpolate"
        else "fewer segments (segments_u, segments_v)"
    )
    return FairsplineError(
        f"{what} needs about {_mb(need)} MB, over the limit of {_mb(limit)} MB"
        f"{' (max_memory)' if limit_mb else ' (the memory available)'}; use a coarser grid "
        f"(a larger cell_size), {fewer}, or raise max_memory"
    )


def _check_memory(need, limit_mb, what, mode="approximate"):
    limit = _memory_limit(limit_mb)
    if limit is not None and need > limit:
        raise _memory_error(need, limit_mb, what, mode)


def _lattice_count(n, resolution):
    # the samples along one direction, as fairspline.core.tessellate.lattice counts them
    return max(2, int(round((n - 1) * float(resolution))) + 1)


def estimate_tessellation(grid_shape, resolution):
    """Rough peak bytes of tessellating and colouring a fit of a ``grid_shape`` grid at ``resolution``.

    The surface is sampled on the whole lattice (``resolution`` times the grid's density along each
    direction) before it is trimmed to the footprint, so the lattice, not the footprint, sets the peak.

    Parameters
    ----------
    grid_shape : (int, int)
        Rows and columns of the parameter grid.
    resolution : float
        Lattice density relative to the grid (the surface filter's ``resolution``).

    Returns
    -------
    int
        Bytes, :data:`TESSELLATION_BYTES` per lattice sample plus the grid itself.
    """
    nu, nv = grid_shape
    samples = _lattice_count(nu, resolution) * _lattice_count(nv, resolution)
    return int(nu * nv * 3 * 8 * 4 + TESSELLATION_BYTES * samples)


def check_tessellation(grid_shape, resolution, limit_mb):
    """Refuse a ``resolution`` whose tessellation is estimated to overrun the memory limit, before the
    fit, naming the largest resolution that fits.

    Parameters
    ----------
    grid_shape : (int, int)
        Rows and columns of the parameter grid.
    resolution : float
        The requested lattice density relative to the grid.
    limit_mb : float
        max_memory in MB; 0 means the memory available.

    Raises
    ------
    FairsplineError
        When the estimate is over the limit.
    """
    limit = _memory_limit(limit_mb)
    need = estimate_tessellation(grid_shape, resolution)
    if limit is None or need <= limit:
        return
    lo, hi = 0.0, float(resolution)  # the largest resolution that fits, to two digits
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if estimate_tessellation(grid_shape, mid) <= limit else (lo, mid)
    if lo > 0:  # rounded down to two digits, so that it still fits
        step = 10.0 ** (math.floor(math.log10(lo)) - 1)
        lo = math.floor(lo / step) * step
    fits = float(f"{lo:.2g}")
    samples = _lattice_count(grid_shape[0], resolution) * _lattice_count(grid_shape[1], resolution)
    advice = f"give resolution {fits:g} or less" if fits >= 0.05 else "use a coarser grid (a larger cell_size)"
    raise FairsplineError(
        f"resolution {resolution:g} samples the {grid_shape[0]} x {grid_shape[1]} grid at "
        f"{samples:,} points, which needs about {_mb(need)} MB, over the limit of {_mb(limit)} MB"
        f"{' (max_memory)' if limit_mb else ' (the memory available)'}; {advice}, or raise "
        f"max_memory"
    )


def _search_cap(shape, limit_mb):
    """The largest segments (Lu, Lv), in the grid's proportions, whose masked fit fits the memory limit.

    A tolerance search stops at the least segments meeting the tolerance, usually far below the grid's
    resolution, so the limit bounds the search rather than refusing the scan up front."""
    limit = _memory_limit(limit_mb)
    nu, nv = shape
    big = max(nu, nv)
    segs = lambda k: (max(1, k * nu // big), max(1, k * nv // big))
    if limit is None or estimate_memory(shape, segs(big), True, "approximate") <= limit:
        return None
    lo, hi = 0, big  # estimate(segs(lo)) fits (lo = 0: nothing), estimate(segs(hi)) does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if estimate_memory(shape, segs(mid), True, "approximate") <= limit else (lo, mid)
    return segs(lo) if lo >= 4 else ()

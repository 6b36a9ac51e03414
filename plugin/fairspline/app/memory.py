"""Memory: what a surface solve is estimated to need, checked before any allocation, and the bound a
memory limit puts on a tolerance search."""
from __future__ import annotations

from ..core.errors import FairsplineError

__all__ = ["available_memory", "estimate_memory"]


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
    return int(base + 40 * n ** 1.5 + 49 * 8 * n)  # + the matrix in band storage


def _mb(nbytes):
    x = nbytes / 2**20
    return f"{x:,.0f}" if x >= 10 else f"{x:.2g}"


def _memory_limit(limit_mb):
    """Bytes allowed: max_memory in MB, or (0) the memory available; None where unknown."""
    return float(limit_mb) * 2**20 if limit_mb else available_memory()


def _memory_error(need, limit_mb, what):
    limit = _memory_limit(limit_mb)
    return FairsplineError(f"{what} needs about {_mb(need)} MB, over the limit of {_mb(limit)} MB"
                           f"{' (max_memory)' if limit_mb else ' (the memory available)'}; use a coarser grid "
                           f"(a larger cell_size), fewer segments (segments_u, segments_v), mode=approximate "
                           f"rather than interpolate, or raise max_memory")


def _check_memory(need, limit_mb, what):
    limit = _memory_limit(limit_mb)
    if limit is not None and need > limit:
        raise _memory_error(need, limit_mb, what)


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

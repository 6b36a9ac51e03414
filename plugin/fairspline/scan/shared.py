# SPDX-License-Identifier: GPL-3.0-or-later
"""The scan grid (:class:`ScanGrid`) and what every strategy shares: vertex checks, PCA frames,
binning vertices into cells, orienting the grid and finishing it (islands, footprint, crop)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import FairsplineError
from .footprint import footprint

__all__ = ["ScanGrid"]


_MAX_CELLS = 50_000_000


@dataclass(frozen=True)
class ScanGrid:
    """A scan resampled on a rectangular parameter grid.

    grid : (nu, nv, 3) float64, NaN where not measured.
    mask : (nu, nv) bool, True = measured (floating islands already removed).
    vertex_cell : (n_vertices, 2) int, the (row, col) cell of each input vertex, -1 if dropped.
    strategy : the strategy used (``auto`` resolved).
    info : counts and parameters (cells, measured, collisions, islands_dropped, island_cells_dropped,
        spacing, ...).
    footprint : (nu, nv) bool, the cells to output: measured cells plus filled holes and cracks.
    """

    grid: np.ndarray
    mask: np.ndarray
    vertex_cell: np.ndarray
    strategy: str
    info: dict = field(default_factory=dict)
    footprint: np.ndarray | None = None

    @property
    def shape(self):
        """``(nu, nv)``, the grid's cells along u and v."""
        return self.mask.shape


def _as_vertices(vertices):
    v = np.asarray(vertices)
    if v.dtype.kind not in "biuf":  # a complex array would lose its imaginary part with only a warning
        raise FairsplineError(f"vertices must be real numbers, got dtype {v.dtype}; pass x, y, z as floats")
    v = v.astype(np.float64, copy=False)
    if v.ndim != 2 or v.shape[1] != 3:
        raise FairsplineError(f"vertices must be an (n, 3) array, got shape {v.shape}; pass x, y, z per row")
    if len(v) == 0:
        raise FairsplineError("the scan has no vertices; check that the file holds points")
    _check_range(v)
    return v


#: the largest coordinate extent the fits can square and multiply in double precision with room to spare
#: (sums of squares of n coordinates, products of the energy's matrices: about 1e308 / n)
_MAX_EXTENT = 1e150


def _check_range(v):
    """Refuse coordinates whose extent the fits' squares would overflow (one clear line, before the work).

    The stages centre the data and scale it by its extent where they form normal equations, so large
    offsets are harmless; an extent beyond :data:`_MAX_EXTENT` is not (its squares overflow), nor one so
    small against the offset that the coordinates no longer differ in double precision."""
    if np.isinf(v).any():
        raise FairsplineError("the scan holds infinite coordinates; remove them or re-export the scan")
    ok = np.isfinite(v).all(axis=1)
    if not ok.any():
        return  # no measured vertex: the strategies say so in their own words
    extent = float(np.max(v[ok].max(axis=0) - v[ok].min(axis=0)))
    if not extent <= _MAX_EXTENT:
        raise FairsplineError(
            f"the coordinates span {extent:.3g} units, beyond what the fits can square in double precision "
            f"({_MAX_EXTENT:.0e}); a vertex is corrupt or the units are wrong: remove it or rescale the scan"
        )


def _as_faces(faces, n):
    if faces is None:
        return None
    f = np.asarray(faces)
    if f.size == 0:
        return None
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise FairsplineError(f"faces must be an (k, 3) integer array of vertex indices, got {f.shape} {f.dtype}")
    if f.min() < 0 or f.max() >= n:
        raise FairsplineError(f"faces refer to vertices outside 0..{n - 1}; the mesh is corrupt, re-export it")
    return f.astype(np.int64)


def _unique_edges(faces, n):
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e.sort(axis=1)
    e = e[e[:, 0] != e[:, 1]]
    key = np.sort(e[:, 0] * np.int64(n) + e[:, 1])
    key = key[np.r_[True, key[1:] != key[:-1]]]
    return np.stack([key // n, key % n], axis=1)


def _pca(v):
    c = v.mean(axis=0)
    d = v - c
    w, vec = np.linalg.eigh(d.T @ d)
    return c, vec[:, ::-1].T, w[::-1]  # rows: largest, middle, smallest direction


def _face_normal_sum(v, faces):
    if faces is None:
        return None
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    return np.cross(b - a, c - a)


def _nn_spacing(points):
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    d, _ = tree.query(points, k=2)
    d = d[:, 1]
    d = d[np.isfinite(d) & (d > 0)]
    if len(d) == 0:
        raise FairsplineError("all vertices coincide; the scan has no extent to grid")
    return float(np.median(d))


def _phase(x):
    """Offset p so that x - p clusters on integers (circular mean)."""
    return np.angle(np.exp(2j * np.pi * x).mean()) / (2 * np.pi)


def _layer_fraction(cellkey, h, gap):
    """Fraction of multiply occupied cells whose heights split into layers more than ``gap`` apart."""
    order = np.lexsort((h, cellkey))
    k, hs = cellkey[order], h[order]
    same = k[1:] == k[:-1]
    if not same.any():
        return 0.0
    layered = np.unique(k[1:][same & (np.diff(hs) > gap)])
    multi = np.unique(k[1:][same])
    return len(layered) / len(multi)


def _bin(v, cells, shape, orient_ref=None, crop=True, periodic=None):
    """Average vertices into cells; returns grid, occupied mask, vertex_cell, collisions."""
    nu, nv = int(shape[0]), int(shape[1])
    if nu * nv > _MAX_CELLS:
        raise FairsplineError(f"the grid would have {nu} x {nv} cells (more than {_MAX_CELLS}); use a larger cell_size")
    flat = cells[:, 0] * nv + cells[:, 1]
    cnt = np.bincount(flat, minlength=nu * nv)
    sums = np.stack([np.bincount(flat, weights=v[:, k], minlength=nu * nv) for k in range(3)], axis=1)
    occupied = cnt > 0
    grid = np.full((nu * nv, 3), np.nan)
    grid[occupied] = sums[occupied] / cnt[occupied, None]
    collisions = int(len(flat) - occupied.sum())
    return grid.reshape(nu, nv, 3), occupied.reshape(nu, nv), cells.copy(), collisions


def _grid_normal(grid, mask, periodic=None):
    g = grid
    if periodic == "v":
        g = np.concatenate([grid, grid[:, :1]], axis=1)
        mask = np.concatenate([mask, mask[:, :1]], axis=1)
    du = g[1:, :-1] - g[:-1, :-1]
    dv = g[:-1, 1:] - g[:-1, :-1]
    ok = mask[1:, :-1] & mask[:-1, 1:] & mask[:-1, :-1]
    if not ok.any():
        return None
    return np.cross(du[ok], dv[ok]), ok


def _canonical_axes(v, idx):
    """Relabel integer lattice indices by a rule that depends only on the scan's world coordinates.

    A lattice recovered from a camera and one integrated along the mesh edges are the same up to the
    order of the two axes, their signs and a shift.  The rule picks one: ``u`` is the lattice axis whose
    world direction (least squares ``X ~ A [i, j, 1]``) is nearer to the world x axis, and it runs
    towards +x; the indices start at 0.  The sign of ``v`` is left to :func:`_orient` (``dS/du x dS/dv``
    outwards), which completes the frame.  So a door that hands over the scan without its camera gets
    the same grid, orientation and cells as one that keeps it.  Returns the (n, 2) indices.
    """
    pick = np.linspace(0, len(idx) - 1, min(len(idx), 20000)).astype(np.int64)
    rel = (idx[pick] - idx[pick].mean(axis=0)).astype(np.float64)
    # about the means and in units of the data's extent, so that far-off or huge coordinates do not
    # swamp the normal equations; least squares, so that a lattice one cell wide is not a singular matrix
    x = v[pick] - v[pick].mean(axis=0)
    x /= max(float(np.abs(x).max()), 1e-300)
    A = np.linalg.lstsq(rel, x, rcond=None)[0]  # X ~ A^T [i, j]
    unit = A / np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-300)
    out = idx.copy()
    if abs(unit[1, 0]) > abs(unit[0, 0]):
        out = out[:, ::-1].copy()
        A = A[::-1]
    if A[0, 0] < 0:
        out[:, 0] = -out[:, 0]
    return out - out.min(axis=0)


def _orient(grid, mask, vertex_cell, ref, periodic=None):
    """Flip v if dS/du x dS/dv disagrees with the reference normal(s)."""
    if ref is None:
        return grid, mask, vertex_cell, False
    res = _grid_normal(grid, mask, periodic)
    if res is None:
        return grid, mask, vertex_cell, False
    nrm, ok = res
    if callable(ref):
        s = float(np.einsum("ij,ij->", nrm, ref(ok)))
    else:
        s = float(nrm.sum(axis=0) @ np.asarray(ref, dtype=float))
    if s >= 0:
        return grid, mask, vertex_cell, False
    nv = mask.shape[1]
    vc = vertex_cell.copy()
    sel = vc[:, 1] >= 0
    vc[sel, 1] = nv - 1 - vc[sel, 1]
    return grid[:, ::-1].copy(), mask[:, ::-1].copy(), vc, True


def _finish(v, grid, occupied, vertex_cell, strategy, info, min_island, crop=True, periodic=None):
    fp, kept, finfo = footprint(occupied, min_island=min_island, periodic=periodic)
    vc = vertex_cell.copy()
    valid = vc[:, 0] >= 0
    dropped = np.zeros(len(vc), bool)
    dropped[valid] = ~kept[vc[valid, 0], vc[valid, 1]]
    vc[dropped] = -1
    grid = grid.copy()
    grid[~kept] = np.nan
    if crop and fp.any():
        rows = np.flatnonzero(fp.any(axis=1))
        r0, r1 = rows[0], rows[-1] + 1
        if periodic == "v":
            c0, c1 = 0, fp.shape[1]
        else:
            cols = np.flatnonzero(fp.any(axis=0))
            c0, c1 = cols[0], cols[-1] + 1
        grid, kept, fp = grid[r0:r1, c0:c1], kept[r0:r1, c0:c1], fp[r0:r1, c0:c1]
        sel = vc[:, 0] >= 0
        vc[sel] -= (r0, c0)
        info["crop_offset"] = (int(r0), int(c0))
    info.update(
        cells=int(kept.size),
        measured=int(kept.sum()),
        measured_fraction=float(kept.mean()) if kept.size else 0.0,
        vertices_dropped=int((vc[:, 0] < 0).sum()),
        islands_dropped=finfo["islands_dropped"],
        island_cells_dropped=finfo["island_cells"],
        holes_filled=finfo["holes_filled"],
        cracks_filled=finfo["cracks_filled"],
        footprint_cells=int(fp.sum()),
    )
    if periodic:
        info["periodic"] = periodic
    return ScanGrid(grid=grid, mask=kept, vertex_cell=vc, strategy=strategy, info=info, footprint=fp)

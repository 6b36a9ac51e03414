r"""Parameterization and the choice of additional data points (paper, Fig. 2 and §3).

The rule (curves): take the chord (or centripetal, or uniform) interval lengths :math:`\Delta u_i`,
their average :math:`\Delta u = \sum_i \Delta u_i / (m - 1)`, and split interval i into
:math:`n_i = \max(1, \lfloor \Delta u_i / \Delta u + 1/2 \rfloor)` sub-intervals, i.e. insert
:math:`n_i - 1` additional data points.  Every point, measured or inserted, then gets the next
integer index (paper step 4), which is what the uniform unit-knot energy is evaluated on.

For grids the count of an interval is the maximum over all isoparametric curves (paper §3, step 1),
each curve using its own average; only intervals between two measured cells are counted.
"""
from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = ["METHODS", "interval_lengths", "parameterize", "adp_counts", "grid_adp_counts", "expand"]

METHODS = ("chord", "centripetal", "uniform")


def check_method(method):
    if method not in METHODS:
        raise FairsplineError(f"parameterization is {method!r}; choose one of {', '.join(METHODS)}")
    return method


def interval_lengths(points, method="chord", axis=0):
    """Interval lengths along ``axis`` of an (..., dim) array of points (last axis = coordinates)."""
    check_method(method)
    d = np.linalg.norm(np.diff(points, axis=axis), axis=-1)
    if method == "centripetal":
        return np.sqrt(d)
    if method == "uniform":
        return np.ones_like(d)
    return d


def parameterize(points, method="chord"):
    """Cumulative parameters u_0 = 0, u_{i+1} = u_i + Δu_i of an (m, dim) point sequence."""
    return np.concatenate([[0.0], np.cumsum(interval_lengths(np.asarray(points, float), method))])


def _counts(lengths, valid):
    """n_i per interval from lengths (curves along axis 0) with a validity mask; max over curves."""
    lengths = np.where(valid, lengths, 0.0)
    nvalid = valid.sum(axis=0)
    total = lengths.sum(axis=0)
    avg = np.divide(total, nvalid, out=np.zeros_like(total), where=nvalid > 0)
    ratio = np.divide(lengths, avg, out=np.zeros_like(lengths), where=avg > 0)
    n = np.maximum(1, np.floor(ratio + 0.5)).astype(np.int64)  # round half up, never 0 (repeated points)
    n[~valid] = 1
    return n


def adp_counts(points, method="chord"):
    """Sub-interval count n_i of each of the m-1 intervals of an (m, dim) curve (n_i - 1 inserted)."""
    pts = np.asarray(points, float)
    lengths = interval_lengths(pts, method)
    return _counts(lengths[:, None], np.ones((lengths.size, 1), bool))[:, 0]


def grid_adp_counts(grid, mask=None, method="chord", axis=0):
    """Per-interval counts along ``axis`` of an (nu, nv, dim) grid: the max over the isoparametric curves.

    An interval between rows i and i+1 (axis 0) counts on column j only if both cells are measured.
    """
    g = np.moveaxis(np.asarray(grid, float), axis, 0)
    m = np.ones(g.shape[:2], bool) if mask is None else np.moveaxis(np.asarray(mask, bool), axis, 0)
    valid = m[1:] & m[:-1]
    lengths = interval_lengths(np.where(m[..., None], g, 0.0), method, axis=0)
    n = _counts(lengths, valid)
    return n.max(axis=1) if n.shape[1] else np.ones(n.shape[0], np.int64)


def expand(counts):
    """Positions of the measured points in the extended sequence, and its length N.

    ``counts`` are the n_i of the m-1 intervals; measured point i lands at index sum(counts[:i]).
    """
    counts = np.asarray(counts, np.int64)
    pos = np.concatenate([[0], np.cumsum(counts)])
    return pos, int(pos[-1]) + 1

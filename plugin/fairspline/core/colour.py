"""Scalar field -> RGBA colours with a robust range.

The range is the ``percentile`` and ``100 - percentile`` percentiles of the finite values, so a few
extreme values (scan borders, spikes) do not wash out the rest; for signed fields (curvatures that
change sign) it is made symmetric about zero, so zero is always the middle colour.  Returns the
colours and the range used, which the filters report.
"""

from __future__ import annotations

import numpy as np

__all__ = ["robust_range", "colorize", "saturated_fraction"]


# (position, r, g, b): a blue-white-red diverging map and a dark-to-yellow sequential map
_DIVERGING = np.array([[0.0, 0.23, 0.30, 0.75], [0.5, 0.87, 0.87, 0.87], [1.0, 0.71, 0.02, 0.15]])
_SEQUENTIAL = np.array(
    [
        [0.0, 0.27, 0.00, 0.33],
        [0.25, 0.23, 0.32, 0.55],
        [0.5, 0.13, 0.57, 0.55],
        [0.75, 0.37, 0.79, 0.38],
        [1.0, 0.99, 0.91, 0.14],
    ]
)


def robust_range(values, percentile=2.0, signed=True):
    """(lo, hi) from percentiles of the finite values; symmetric about 0 when ``signed``."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (-1.0, 1.0) if signed else (0.0, 1.0)
    lo, hi = np.percentile(x, [percentile, 100.0 - percentile])
    if signed:
        m = max(abs(lo), abs(hi))
        lo, hi = -m, m
    if not hi > lo:  # a constant field: centre it in a small range
        pad = max(abs(float(hi)), 1e-12)
        lo, hi = lo - pad, hi + pad
    return float(lo), float(hi)


def colorize(values, percentile=2.0, signed=True, value_range=None):
    """RGBA uint8 (n, 4) and the (lo, hi) range; values outside the range saturate, NaN is grey."""
    x = np.asarray(values, float)
    lo, hi = value_range if value_range is not None else robust_range(x, percentile, signed)
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    cmap = _DIVERGING if signed else _SEQUENTIAL
    rgb = np.stack([np.interp(t, cmap[:, 0], cmap[:, k]) for k in (1, 2, 3)], axis=-1)
    rgb[~np.isfinite(x)] = 0.5
    rgba = np.concatenate([rgb, np.ones(rgb.shape[:-1] + (1,))], axis=-1)
    return (np.rint(rgba * 255)).astype(np.uint8), (lo, hi)


def saturated_fraction(values, value_range):
    """Share of values at or beyond the ends of the range (how much of a colouring is clipped)."""
    x = np.asarray(values, float)
    lo, hi = value_range
    return float(np.mean((x <= lo) | (x >= hi))) if x.size else 0.0

# SPDX-License-Identifier: GPL-3.0-or-later
"""Spline files: a curve or surface (control points, knots, degree) as ``.npz``."""

from __future__ import annotations

import os

import numpy as np

from ..core.errors import FairsplineError
from .base import _CORRUPT
from .output import atomic_path, check_output

__all__ = ["save_spline", "load_spline"]


def save_spline(path, spline, *, overwrite=False, input_paths=()):
    """Save a curve or surface (control points, knots, degree) as ``.npz``, loadable by :func:`load_spline`.

    Parameters
    ----------
    path : str or PathLike
        A ``.npz`` file, checked and written as meshes are (:func:`fairspline.io.check_output`).
    spline : UniformBSpline or UniformBSplineSurface
    overwrite, input_paths
        As for :func:`fairspline.io.check_output`.

    Returns
    -------
    str
        The path written.
    """
    path, _, _ = check_output(path, overwrite=overwrite, input_paths=input_paths, formats=(".npz",))
    deg = np.atleast_1d(np.asarray(spline.degree))
    knots = {
        f"knots_{k}": np.arange(-d, s + d + 1, dtype=float)
        for k, (d, s) in enumerate(zip(deg, np.atleast_1d(spline.segments)))
    }
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "wb") as fh:
        np.savez(
            fh,
            coefficients=spline.coefficients,
            degree=deg,
            kind=np.array("surface" if deg.size == 2 else "curve"),
            **knots,
        )
    return path


def load_spline(path):
    """A spline saved by :func:`save_spline`.

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    UniformBSpline or UniformBSplineSurface
    """
    from ..core.bspline import UniformBSpline, UniformBSplineSurface

    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            c, deg, kind = np.asarray(z["coefficients"], float), [int(d) for d in z["degree"]], str(z["kind"])
    except FileNotFoundError:
        raise FairsplineError(f"{path}: no such file") from None
    except _CORRUPT as e:
        raise FairsplineError(
            f"{path}: not a fairspline spline file ({e}); it needs arrays coefficients, "
            f"degree and kind, as written by save_spline / --spline"
        ) from None
    if kind == "surface" and c.ndim == 3 and len(deg) == 2:
        return UniformBSplineSurface(c, tuple(deg))
    if kind == "curve" and c.ndim == 2 and len(deg) == 1:
        return UniformBSpline(c, deg[0])
    raise FairsplineError(f"{path}: inconsistent spline file (kind {kind}, coefficients {c.shape}, degree {deg})")

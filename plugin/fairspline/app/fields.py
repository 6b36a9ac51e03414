# SPDX-License-Identifier: GPL-3.0-or-later
"""The curvature fields the surface filter can show in vertex colour and quality: a registry.

Each field is computed from the exact curvature dict of :meth:`UniformBSplineSurface.curvature`
(``gaussian``, ``mean``, ``k1`` >= ``k2``).  The filter catalogue's ``curvature`` choices are these
names plus ``none``; signed fields get a colour map symmetric about zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Field", "CURVATURE_FIELDS", "curvature_field"]


@dataclass(frozen=True)
class Field:
    """A scalar field of the curvature dict: how to compute it, whether it is signed, what it is."""

    name: str
    compute: object  # curvature dict -> (n,) array
    signed: bool
    help: str


#: name -> Field, in the order the catalogue offers them (the first is the default)
CURVATURE_FIELDS = {
    f.name: f
    for f in (
        Field("mean", lambda c: c["mean"], True, "mean curvature H = (k1 + k2) / 2"),
        Field("gaussian", lambda c: c["gaussian"], True, "Gaussian curvature K = k1 k2"),
        Field("k1", lambda c: c["k1"], True, "the larger principal curvature"),
        Field("k2", lambda c: c["k2"], True, "the smaller principal curvature"),
        Field(
            "rms",
            lambda c: np.sqrt(0.5 * (c["k1"] ** 2 + c["k2"] ** 2)),
            False,
            "root mean square curvature sqrt((k1^2 + k2^2) / 2)",
        ),
        Field("abs", lambda c: np.abs(c["k1"]) + np.abs(c["k2"]), False, "absolute curvature |k1| + |k2|"),
    )
}


def curvature_field(curv, name):
    """The scalar field ``name`` of a curvature dict.

    Parameters
    ----------
    curv : dict
        ``gaussian``, ``mean``, ``k1``, ``k2`` arrays of one shape.
    name : str
        A key of :data:`CURVATURE_FIELDS`.

    Returns
    -------
    ndarray
        The field, of the shape of ``curv["mean"]``.
    """
    return CURVATURE_FIELDS[name].compute(curv)

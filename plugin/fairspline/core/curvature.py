r"""Exact curvature from derivatives.

Curves (derivatives r', r'', r''' with respect to any parameter):

.. math:: \kappa = \frac{|r' \times r''|}{|r'|^3}, \qquad \tau = \frac{(r' \times r'') \cdot r'''}{|r' \times r''|^2}

and for planar curves the signed :math:`\kappa = (x'y'' - y'x'') / |r'|^3` (positive turning left).

Surfaces, from the first (E, F, G) and second (L, M, N) fundamental forms with the unit normal
:math:`n = r_u \times r_v / |r_u \times r_v|`:

.. math:: K = \frac{LN - M^2}{EG - F^2}, \qquad H = \frac{EN - 2FM + GL}{2(EG - F^2)},
          \qquad k_{1,2} = H \pm \sqrt{H^2 - K}.

With this sign convention a sphere whose normal points outward has :math:`H = -1/R`.  The principal
directions are the eigenvectors of the shape operator, returned as 3-D unit vectors.
"""

from __future__ import annotations

import numpy as np

__all__ = ["curve_curvature", "surface_curvature"]

_TINY = 1e-300


def curve_curvature(d1, d2, d3=None):
    """dict with ``curvature`` (signed for 2-D input) and, for 3-D input, ``torsion``."""
    d1 = np.asarray(d1, float)
    d2 = np.asarray(d2, float)
    speed = np.linalg.norm(d1, axis=-1)
    dim = d1.shape[-1]
    if dim == 2:
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        return {"curvature": cross / np.maximum(speed, _TINY) ** 3}
    if dim == 1:
        return {"curvature": np.zeros(d1.shape[:-1])}
    if dim > 3:  # |r' ^ r''| from the Gram determinant: |r'|^2 |r''|^2 - (r'.r'')^2
        area2 = np.maximum((d1 * d1).sum(-1) * (d2 * d2).sum(-1) - (d1 * d2).sum(-1) ** 2, 0.0)
        return {"curvature": np.sqrt(area2) / np.maximum(speed, _TINY) ** 3}
    c = np.cross(d1, d2)
    cn = np.linalg.norm(c, axis=-1)
    out = {"curvature": cn / np.maximum(speed, _TINY) ** 3}
    if d3 is not None:
        out["torsion"] = np.divide((c * d3).sum(-1), cn * cn, out=np.zeros_like(cn), where=cn * cn > 0)
    return out


def surface_curvature(ru, rv, ruu, ruv, rvv):
    """dict: ``gaussian``, ``mean``, ``k1`` >= ``k2``, ``dir1``/``dir2`` (unit 3-D), ``normal``."""
    n = np.cross(ru, rv)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), _TINY)
    E, F, G = (ru * ru).sum(-1), (ru * rv).sum(-1), (rv * rv).sum(-1)
    L, M, N = (ruu * n).sum(-1), (ruv * n).sum(-1), (rvv * n).sum(-1)
    det = np.maximum(E * G - F * F, _TINY)
    K = (L * N - M * M) / det
    H = (E * N - 2 * F * M + G * L) / (2 * det)
    disc = np.sqrt(np.maximum(H * H - K, 0.0))
    k1, k2 = H + disc, H - disc

    # shape operator S = I^-1 II; eigenvector (a, b) for k1 solves (L - k E) a + (M - k F) b = 0
    def direction(k):
        a1, b1 = -(M - k * F), (L - k * E)
        a2, b2 = -(N - k * G), (M - k * F)
        use2 = a1 * a1 + b1 * b1 < a2 * a2 + b2 * b2
        a, b = np.where(use2, a2, a1), np.where(use2, b2, b1)
        d = a[..., None] * ru + b[..., None] * rv
        bad = np.linalg.norm(d, axis=-1) < 1e-12 * np.sqrt(E)  # umbilic: any tangent direction
        d = np.where(bad[..., None], ru, d)
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), _TINY)

    return {"gaussian": K, "mean": H, "k1": k1, "k2": k2, "dir1": direction(k1), "dir2": direction(k2), "normal": n}

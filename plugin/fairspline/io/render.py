# SPDX-License-Identifier: GPL-3.0-or-later
"""Pictures: off-screen renders of coloured meshes (pyvista) and paper-style curve plots (matplotlib).

Both come with the ``render`` extra (``pip install fairspline[render]``); :func:`require_backend` says
so before any work when it is missing.  Every PNG is written atomically (a temporary file in the same
folder, then a rename).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import require
from .output import atomic_path

__all__ = ["render_meshes", "plot_curve", "require_backend"]


def require_backend(curve=False, what="--png"):
    """Import what the picture needs (matplotlib for a curve plot, pyvista for a mesh render) or raise
    :class:`fairspline.core.errors.MissingExtraError` naming the ``render`` extra.

    Parameters
    ----------
    curve : bool
        A curve plot (:func:`plot_curve`) rather than a mesh render (:func:`render_meshes`).
    what : str
        What asks for it, for the message.

    Returns
    -------
    module
        ``matplotlib`` or ``pyvista``.
    """
    return require("matplotlib" if curve else "pyvista", "render", what)


def _polydata(vertices, faces):
    pv = require_backend()
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    return pv.PolyData(np.asarray(vertices, float), np.c_[np.full(len(f), 3), f].ravel())


def _quiet_vtk():
    """Keep VTK's own logger to errors: its warnings go to stderr in ANSI colour, e.g. "bad X server
    connection" on every headless render, just before VTK falls back to an off-screen (EGL) window."""
    try:
        from vtkmodules.vtkCommonCore import vtkLogger
    except ImportError:  # an older VTK without the logger prints no such warnings
        return
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)


def render_meshes(path, meshes, *, window=None, view=None):
    """Render meshes side by side into one PNG, off screen (pyvista).

    Parameters
    ----------
    path : str or PathLike
        The PNG, written atomically.
    meshes : list of dict
        ``vertices``, ``faces``, optional ``vertex_colors`` (n, 4) uint8 or ``face_colors`` (k, 4) uint8
        (what a filter added, say), ``title``, and ``loops``: closed polylines ((m, 3) arrays) drawn
        over the mesh as thick red lines (holes left open, say).
    window : (int, int), optional
        Pixels (default: 800 x 800 per mesh).
    view : (3,) array_like, optional
        The direction to look along (default: against the mean vertex normal of the first mesh, i.e.
        facing it, so a scan is seen from its scanner's side).

    Returns
    -------
    str
        ``path``.
    """
    pv = require_backend()
    _quiet_vtk()
    pv.OFF_SCREEN = True
    first = _polydata(meshes[0]["vertices"], meshes[0]["faces"])
    if view is None:
        n = first.compute_normals(cell_normals=False)["Normals"].mean(0)
        view = -n / max(np.linalg.norm(n), 1e-12)
    window = window or (800 * len(meshes), 800)
    plotter = pv.Plotter(off_screen=True, shape=(1, len(meshes)), window_size=list(window), border=False)
    for k, m in enumerate(meshes):
        plotter.subplot(0, k)
        if k:  # the default light kit lights the first viewport only
            plotter.enable_lightkit(only_active=True)
        poly = first if k == 0 else _polydata(m["vertices"], m["faces"])
        col, fcol = m.get("vertex_colors"), m.get("face_colors")
        if fcol is not None:  # per face: what a filter added, say
            poly.cell_data["face_rgba"] = np.asarray(fcol, np.uint8)
            plotter.add_mesh(poly, scalars="face_rgba", rgb=True, preference="cell", smooth_shading=True)
        elif col is not None:
            poly["rgba"] = np.asarray(col, np.uint8)
            plotter.add_mesh(poly, scalars="rgba", rgb=True, smooth_shading=True)
        else:
            plotter.add_mesh(poly, color="lightgrey", smooth_shading=True)
        for loop in m.get("loops", ()):
            pts = np.asarray(loop, float)
            plotter.add_mesh(
                pv.lines_from_points(np.r_[pts, pts[:1]]), color="red", line_width=6, render_lines_as_tubes=True
            )
        if m.get("title"):
            plotter.add_text(m["title"], font_size=10)
        c = np.asarray(poly.center)
        d = poly.length
        plotter.camera.position = tuple(c - np.asarray(view) * 2.2 * d)
        plotter.camera.focal_point = tuple(c)
        up = np.array([0.0, 1.0, 0.0]) if abs(view[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
        plotter.camera.up = tuple(up)
        plotter.reset_camera()
    with atomic_path(path) as tmp:
        plotter.screenshot(tmp)
    plotter.close()
    return path


def plot_curve(path, points, fit, *, title="", samples=40, percentile=0.0, markers=120):
    """The paper's figure style (its Fig. 4-7): the curve with its data (crosses) and inserted points
    (squares) above, its curvature along the parameter below (x and y of the points are drawn).

    A long polyline would bury the curve under its markers, so at most ``markers`` of each kind are
    drawn, evenly spread, and the legend says how many of how many.  With ``percentile`` p > 0 the
    curvature axis spans the p-th to (100 - p)-th percentile of the curvature, so that one spike does
    not flatten the rest; the axis label says so and gives the extremes left off.

    Parameters
    ----------
    path : str or PathLike
        The PNG, written atomically.
    points : (m, dim) array_like
        The data points.
    fit : CurveFit
        The fitted curve (:func:`fairspline.interpolate_curve` or :func:`fairspline.approximate_curve`).
    title : str
        Default: the segments and the RMS error.
    samples : int
        Curve samples per segment.
    percentile : float
        Clip the curvature axis at this percentile and its complement (0: the whole range).
    markers : int
        Most data markers, and most inserted-point markers, drawn.

    Returns
    -------
    str
        ``path``.

    References
    ----------
    T. I. Vassilev, Fair B-spline interpolation and approximation by insertion of additional data
    points, Fig. 4-7 (curve above, curvature below).
    """
    import matplotlib.pyplot as plt

    fig = _curve_figure(points, fit, title, samples, percentile, markers)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _curve_figure(points, fit, title, samples, percentile, markers):
    """The matplotlib figure :func:`plot_curve` saves (its two axes: the curve, the curvature)."""
    require_backend(curve=True).use("Agg")
    import matplotlib.pyplot as plt

    pts = np.asarray(points, float)
    t = np.linspace(0.0, fit.segments, fit.segments * samples + 1)
    xy = fit.curve(t)
    kappa = fit.curve.curvature(t)["curvature"]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6), gridspec_kw={"height_ratios": [2, 1]})
    a.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue", lw=1.2, label="fair curve", zorder=3)
    shown, label = _thinned(pts, markers, "data")
    a.plot(shown[:, 0], shown[:, 1], "kx", ms=6 if len(shown) < len(pts) or len(pts) < 60 else 4, label=label)
    if len(fit.inserted):
        q, label = _thinned(fit.curve(fit.inserted), markers, "inserted (ADP)")
        a.plot(q[:, 0], q[:, 1], "s", color="tab:red", mfc="none", ms=6, label=label)
    a.set_aspect("equal", adjustable="datalim")
    a.legend(loc="best", fontsize=8)
    a.set_title(title or f"L = {fit.segments}, rms = {fit.rms_error:.3g}")
    b.plot(t, kappa, "k-", lw=0.6 if len(t) > 5000 else 1)
    b.axhline(0, color="grey", lw=0.5)
    b.set_xlabel("parameter u")
    ylabel = "curvature"
    finite = kappa[np.isfinite(kappa)]
    if percentile > 0 and finite.size:
        lo, hi = np.percentile(finite, [percentile, 100.0 - percentile])
        if hi > lo and (finite.min() < lo or finite.max() > hi):
            pad = 0.05 * (hi - lo)
            b.set_ylim(lo - pad, hi + pad)
            ylabel = "curvature (clipped)"
            b.set_title(
                f"curvature axis clipped to its {percentile:g}-{100 - percentile:g} percentiles; "
                f"range {finite.min():.3g} .. {finite.max():.3g}",
                fontsize=8,
            )
    b.set_ylabel(ylabel)
    fig.tight_layout()
    return fig


def _thinned(points, most, name):
    """At most ``most`` of ``points``, evenly spread (the first and last kept), and their legend label."""
    n = len(points)
    if n <= most:
        return points, name
    keep = np.unique(np.round(np.linspace(0, n - 1, most)).astype(int))
    return points[keep], f"{name}: {len(keep)} of {n} shown"

# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 2. a noisy height field to a tolerance."""

from __future__ import annotations

import time

import numpy as np

import fairspline as fs

from .common import fmt_mb, fmt_t, g, quiet, rms, roughness, table


# ------------------------------------------------------------------------------------------------
# 2. a noisy height field to a tolerance
# ------------------------------------------------------------------------------------------------
def height_truth(X, Y):
    return (
        0.2 * np.sin(4 * np.pi * X) * np.cos(3 * np.pi * Y)
        + 0.3 * np.exp(-((X - 0.35) ** 2 + (Y - 0.6) ** 2) / (2 * 0.08**2))
        + 0.1 * X
    )


def detail_truth(X, Y):
    """A field with detail at several scales: the smooth field's waves, a narrow bump and fine ripples."""
    return (
        0.2 * np.sin(4 * np.pi * X) * np.cos(3 * np.pi * Y)
        + 0.05 * np.sin(40 * np.pi * X * Y)
        + 0.3 * np.exp(-((X - 0.35) ** 2 + (Y - 0.6) ** 2) / (2 * 0.03**2))
    )


def _tolerance_field(ctx, T, x, Z, tol, full):
    """Rows of section 2 for one noisy field: fairspline's defaults and the paper's formulation against
    RectBivariateSpline (and, with ``full``, csaps, separable LSQ and the fixed 100 x 100 fits)."""
    from scipy.interpolate import RectBivariateSpline, make_lsq_spline

    n = len(x)
    X, Y = np.meshgrid(x, x, indexing="ij")
    G = np.dstack([X, Y, Z])
    h = x[1] - x[0]
    rough_truth = roughness(T, h, h)
    m = ctx.measure
    rows, res = [], {}

    def add(name, t, nrep, mb, Zfit, ncoef, note=""):
        rows.append(
            (
                name,
                fmt_t(t),
                nrep,
                fmt_mb(mb),
                g(rms(Zfit - Z), 4),
                g(rms(Zfit - T), 3),
                g(roughness(Zfit, h, h) / rough_truth, 3),
                f"{ncoef:,}",
                note,
            )
        )

    def fs_z(fit):
        W = fit.surface(*fit.parameters)
        return W[..., 2], W

    t, k, mb, f = m(quiet(lambda: fs.approximate_surface(G, tolerance=tol, adp=False)))
    res["fs"] = (t, mb)
    add(
        "fairspline approximate_surface(tolerance=) (defaults: smoothing='auto')",
        t,
        k,
        mb,
        fs_z(f)[0],
        int(np.prod(f.surface.coefficients.shape[:2])),
        f"segments {f.segments[0]} x {f.segments[1]}, lambda {f.smoothing:.3g}",
    )
    t, k, mb, fp = m(quiet(lambda: fs.approximate_surface(G, tolerance=tol, adp=False, smoothing="paper")))
    res["paper"] = (t, mb)
    segs = fp.segments
    add(
        "fairspline approximate_surface(tolerance=, smoothing='paper')",
        t,
        k,
        mb,
        fs_z(fp)[0],
        int(np.prod(fp.surface.coefficients.shape[:2])),
        f"segments {segs[0]} x {segs[1]} (the least meeting it)",
    )
    t, k, mb, fa = m(quiet(lambda: fs.approximate_surface(G, tolerance=tol, adp=True)), reps=1)
    add(
        "fairspline approximate_surface(tolerance=, adp=True)",
        t,
        k,
        mb,
        fs_z(fa)[0],
        int(np.prod(fa.surface.coefficients.shape[:2])),
        f"segments {fa.segments[0]} x {fa.segments[1]}; {len(fa.inserted[0])}+{len(fa.inserted[1])} rows+cols "
        "inserted (the robust rule: noise is no gap)",
    )
    t, k, mb, rb = m(lambda: RectBivariateSpline(x, x, Z, s=n * n * tol**2))
    res["scipy"] = (t, mb)
    tx, ty = rb.get_knots()
    add(
        "scipy RectBivariateSpline(s=N tol²)",
        t,
        k,
        mb,
        rb(x, x),
        (len(tx) - 4) * (len(ty) - 4),
        f"{len(tx) - 7} x {len(ty) - 7} knot intervals",
    )
    if not full:
        return rows, res, rough_truth
    # plain least squares at the paper's segments: scipy make_lsq_spline, separable (columns, then rows)
    knots = lambda L: np.r_[[0.0] * 3, np.linspace(0, 1, L + 1), [1.0] * 3]

    def lsq():
        C = make_lsq_spline(x, Z, knots(segs[0]), k=3).c  # (Lu+3, n)
        return make_lsq_spline(x, C.T, knots(segs[1]), k=3)  # coefficients (Lv+3, Lu+3)

    t, k, mb, sl = m(lsq)
    from scipy.interpolate import BSpline

    Zl = BSpline(knots(segs[0]), sl(x).T, 3)(x)  # rows along u of the v-evaluated coefficients
    add(
        f"scipy make_lsq_spline x2 (separable LSQ, {segs[0]} x {segs[1]})",
        t,
        k,
        mb,
        Zl,
        (segs[0] + 3) * (segs[1] + 3),
        "plain least squares, same knots",
    )
    try:
        import csaps

        def cs(p):
            return csaps.NdGridCubicSmoothingSpline([x, x], Z, smooth=p)

        # the smoothing parameter meeting the tolerance: bisection on log p (not timed), then one timed fit
        # p = 1 / (1 + 10^q): q < 0 is p near 1 (interpolation), q > 0 smoother; the residual grows with q
        lo, hi = -8.0, 14.0
        t_search = time.perf_counter()
        for _ in range(10 if ctx.quick else 13):
            mid = 0.5 * (lo + hi)
            if rms(cs(1 / (1 + 10**mid))([x, x]) - Z) <= tol * np.sqrt((n * n - 1) / (n * n)):
                lo = mid
            else:
                hi = mid
        t_search = time.perf_counter() - t_search
        p = 1 / (1 + 10**lo)
        t, k, mb, sp_ = m(lambda: cs(p))
        add(
            "csaps NdGridCubicSmoothingSpline (p meeting tol)",
            t,
            k,
            mb,
            sp_([x, x]),
            n * n,
            f"p = 1/(1+10^{lo:.2f}) (found by a {t_search:.1f} s bisection, not in the time)",
        )
    except ImportError:
        rows.append(("csaps", "not installed", "", "", "", "", "", "", ""))
    s100 = (100, 100) if not ctx.quick else (20, 20)
    t, k, mb, f100 = m(quiet(lambda: fs.approximate_surface(G, segments=s100, adp=False)))
    add(f"fairspline adp=False, fixed {s100[0]} x {s100[1]}", t, k, mb, fs_z(f100)[0], (s100[0] + 3) * (s100[1] + 3))
    res["fixed"] = (t, s100)
    return rows, res, rough_truth


def bench_tolerance(ctx):
    n = 1000 if not ctx.quick else 120
    sigma = 0.01
    tol = 1.02 * sigma
    x = np.linspace(0.0, 1.0, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    noise = sigma * np.random.default_rng(5).standard_normal(X.shape)
    input_mb = np.dstack([X, Y, X]).nbytes / 2**20
    out = {}
    for name, truth, full in (("smooth", height_truth, True), ("detail", detail_truth, False)):
        T = truth(X, Y)
        out[name] = (*_tolerance_field(ctx, T, x, T + noise, tol, full), T)
    for name in ("smooth", "detail"):
        res = out[name][1]
        ratio = res["fs"][0] / res["scipy"][0]
        ctx.target(
            f"{n}² to tolerance, {name} field, in <= 0.5x SciPy's time",
            ratio <= 0.5,
            f"fairspline {fmt_t(res['fs'][0])} (smoothing='paper': {fmt_t(res['paper'][0])}) vs "
            f"RectBivariateSpline {fmt_t(res['scipy'][0])}: {ratio:.2f}x"
            + (
                ""
                if ratio <= 0.5
                else " — faster than SciPy, short of the 0.5x target"
                if ratio < 1
                else " — SciPy wins"
            ),
        )
    t100, s100 = out["smooth"][1]["fixed"]
    ctx.target(f"complete {n}² at {s100[0]} x {s100[1]} segments <= 0.1 s", t100 <= 0.1, fmt_t(t100))
    lim = 4 * input_mb + 200
    peak = out["smooth"][1]["fs"][1]
    ctx.target(
        f"memory <= 4x input + 200 MB ({n}² to tolerance: input {input_mb:.0f} MB, limit {lim:.0f} MB)",
        peak <= lim,
        f"peak {fmt_mb(peak)}",
    )
    ctx.mem_input = (input_mb, peak)
    head = ("Method", "time (median)", "n", "peak mem", "RMS data", "RMS truth", "roughness / truth", "coefs", "notes")
    ctx.section(
        f"2. Noisy {n} x {n} height fields to a tolerance",
        [
            f"Smooth truth: `0.2 sin(4πx) cos(3πy) + 0.3 exp(-|(x,y)-(0.35,0.6)|²/(2·0.08²)) + 0.1x` on [0,1]²; "
            f"with detail: `0.2 sin(4πx) cos(3πy) + 0.05 sin(40πxy) + 0.3 exp(-|(x,y)-(0.35,0.6)|²/(2·0.03²))`. "
            f"Gaussian noise σ = {sigma}; tolerance = {tol:.4f} (1.02 σ) on the RMS residual (fairspline's "
            "`rms_error`, √(Σ|r|²/(N−1)); SciPy's `s = N·tol²` is the same bound on Σr²). "
            "`RMS data` / `RMS truth`: height residual against the noisy samples / the noise-free truth at the "
            "sample sites. `roughness`: Σ|∇²z|² ΔxΔy by central differences on the sample grid, relative to the "
            "truth's; 1 = as smooth as the truth. `coefs`: control points (csaps: its piecewise form has one knot "
            "per sample). The default, `smoothing='auto'`, takes 1.5 times the least segments whose plain fit "
            "meets the tolerance and lambda for the rest; `smoothing='paper'` is the least segments alone. "
            "Peak memory: see the header.",
            f"Smooth field (truth roughness {out['smooth'][2]:.4g}):",
            table(head, out["smooth"][0]),
            f"Field with detail (truth roughness {out['detail'][2]:.4g}):",
            table(head, out["detail"][0]),
        ],
    )

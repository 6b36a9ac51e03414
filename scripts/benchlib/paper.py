# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 1. the paper's tables 3 and 4."""

from __future__ import annotations

import time
import warnings

import numpy as np

import fairspline as fs

from .common import fmt_t, plt, quiet, table


# ------------------------------------------------------------------------------------------------
# 1. the paper's tables 3 and 4
# ------------------------------------------------------------------------------------------------
def face_profile(seed, doubles=7, noise=0.006):
    """A face profile (forehead, brow, nose, lips, chin) in side view, 119 points with gaps and noise.

    The profile is a closed-form curve x(s) (depth), y(s) = 1 - s (height), s in [0, 1], sampled at equal
    arc-length steps, ``doubles`` of them double (where a digitiser skips, e.g. under the nose), then
    Gaussian noise of ``noise`` (in units of the profile height) on both coordinates.
    """
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 20001)
    bump = lambda c, w, h: h * np.exp(-0.5 * ((s - c) / w) ** 2)
    x = (
        0.08 * np.sin(np.pi * s)
        + bump(0.25, 0.03, 0.03)
        - bump(0.33, 0.025, 0.035)  # brow, eye
        + bump(0.47, 0.045, 0.16)
        - bump(0.58, 0.02, 0.05)
        + bump(0.65, 0.02, 0.04)  # nose, under it, lip
        - bump(0.71, 0.012, 0.025)
        + bump(0.76, 0.02, 0.035)
        - bump(0.84, 0.03, 0.05)  # lips, chin hollow
        + bump(0.93, 0.04, 0.06)
    )
    C = np.c_[x, 1.0 - s]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(C, axis=0), axis=1))]
    steps = np.ones(118)
    steps[rng.choice(np.arange(5, 113), doubles, replace=False)] = 2.0
    at = np.r_[0.0, np.cumsum(steps)] / steps.sum() * arc[-1]
    P = np.c_[np.interp(at, arc, C[:, 0]), np.interp(at, arc, C[:, 1])]
    return P + noise * rng.standard_normal(P.shape)


# the paper's ADP rule and weights, whatever the library's defaults (its robust rule reads no noise as gaps)
PAPER = dict(adp="paper", alpha=1.0, beta=1.0)


def table3_profile():
    """The first seed whose profile gives the paper's L = 125 for fair interpolation with ADP (paper's rule)."""
    for noise in (0.006, 0.004, 0.003, 0.002):
        for doubles in range(7, -1, -1):
            for seed in range(20):
                P = face_profile(seed, doubles, noise)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    if fs.interpolate_curve(P, **PAPER).segments == 125:
                        return P, (seed, doubles, noise)
    return face_profile(0), (0, 7, 0.006)


def face_grid(nu=122, nv=123, seed=1):
    """A synthetic face as a noisy height field: head ellipsoid, brows, eye sockets, nose, lips, chin."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-0.75, 0.75, nv)
    y = np.linspace(-1.0, 1.0, nu)
    Y, X = np.meshgrid(y, x, indexing="ij")
    bump = lambda cx, cy, sx, sy, h: h * np.exp(-0.5 * (((X - cx) / sx) ** 2 + ((Y - cy) / sy) ** 2))
    Z = 0.6 * np.sqrt(np.clip(1 - (X / 0.85) ** 2 - (Y / 1.15) ** 2, 0.0, None))
    Z += bump(0, -0.05, 0.07, 0.22, 0.22) + bump(0, -0.28, 0.1, 0.05, 0.05)  # nose, its tip
    for sx in (-1, 1):
        Z += bump(sx * 0.28, 0.18, 0.12, 0.06, -0.08) + bump(sx * 0.28, 0.3, 0.16, 0.04, 0.04)  # eyes, brows
    Z += bump(0, -0.5, 0.18, 0.035, 0.04) - bump(0, -0.56, 0.15, 0.015, 0.02) + bump(0, -0.78, 0.2, 0.08, 0.05)
    return np.dstack([X, Y, Z + 0.004 * rng.standard_normal(Z.shape)])


def dense_fair_kkt(P, at, L):
    """Dense KKT of min V^T K V subject to B V = P on L unit segments, the data at parameters ``at``
    (numpy.linalg.solve of the (L + 3 + m) system): either scheme's cost without band solvers."""
    from fairspline.core.bspline import collocation
    from fairspline.core.energies import energy_matrix

    K = energy_matrix(L, 3).toarray()
    B = collocation(np.asarray(at, float), L, 3).toarray()
    n, k = K.shape[0], B.shape[0]
    M = np.block([[K, B.T], [B, np.zeros((k, k))]])
    return np.linalg.solve(M, np.vstack([np.zeros((n, P.shape[1])), P]))[:n]


def geometric_fairness(fit, samples=40001):
    """(integral of curvature^2 over arc length, inflections, largest |curvature|): the curve's bending,
    whatever its parameter."""
    t = np.linspace(*fit.curve.domain, samples)
    k = fit.curve.curvature(t)["curvature"]
    ds = np.linalg.norm(fit.curve.derivative(t, 1), axis=1) * (t[1] - t[0])
    sg = np.sign(k[np.abs(k) > 1e-6])
    return float(np.sum(k * k * ds)), int(np.sum(sg[1:] != sg[:-1])), float(np.abs(k).max())


def table3_acp(P, adp_fit, reps=30, big=100_000):
    """The paper's baseline on the Table 3 profile: fair interpolation with ACP (L = 3(m - 1)), timed
    interleaved with ADP (best of ``reps`` each, banded and dense), and its energies beside ADP's."""
    acp_call = quiet(lambda: fs.interpolate_curve(P, dof="acp", alpha=1.0, beta=1.0))
    adp_call = quiet(lambda: fs.interpolate_curve(P, **PAPER))
    acp = acp_call()
    dense = {
        "acp": lambda: dense_fair_kkt(P, acp.parameters, acp.segments),
        "adp": lambda: dense_fair_kkt(P, adp_fit.parameters, adp_fit.segments),
    }
    best = {k: float("inf") for k in ("acp", "adp", "acp dense", "adp dense")}
    try:  # one BLAS thread: on a shared machine, threads fighting over the cores swamp a 10 ms dense solve
        from threadpoolctl import threadpool_limits

        limit = threadpool_limits(1)
    except ImportError:
        limit = None
    for _ in range(reps):
        for k, fn in (("acp", acp_call), ("adp", adp_call), ("acp dense", dense["acp"]), ("adp dense", dense["adp"])):
            t0 = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    if limit is not None:
        limit.unregister()
    # eq. (1) depends on the parameter: the ACP curve on ADP's domain length, t' = t * L_adp / L_acp
    from fairspline.core.bspline import stiffness

    # and where the solve, not Python, dominates: m points sampled at random along a sine
    rng = np.random.default_rng(0)
    u = np.sort(rng.uniform(0.0, 1.0, big))
    Q = np.c_[u, np.sin(40.0 * u)]
    large = {}
    for _ in range(3):
        for k, kw in (("acp", dict(dof="acp", alpha=1.0, beta=1.0)), ("adp", PAPER)):
            t0 = time.perf_counter()
            f = quiet(lambda kw=kw: fs.interpolate_curve(Q, **kw))()
            large[k] = min(large.get(k, float("inf")), time.perf_counter() - t0)
            large[k + " L"] = f.segments
    V = acp.curve.coefficients
    e1, e2 = (float(np.einsum("id,ij,jd->", V, stiffness(acp.segments, 3, d).toarray(), V)) for d in (1, 2))
    s = acp.segments / adp_fit.segments
    return dict(
        fit=acp,
        best=best,
        large=large,
        big=big,
        energy_rescaled=s * e1 + s**3 * e2,
        fair_acp=geometric_fairness(acp),
        fair_adp=geometric_fairness(adp_fit),
        dense_agree=float(np.abs(dense["acp"]() - V).max() / np.abs(V).max()),
    )


def bench_paper(ctx):
    P, seed = table3_profile()
    m = ctx.measure
    rows3 = []
    paper = PAPER
    t, n, mb, fit = m(quiet(lambda: fs.interpolate_curve(P, **paper)))
    t_acp, _, _, _ = m(quiet(lambda: fs.interpolate_curve(P, dof="acp", alpha=1.0, beta=1.0)))
    acp = table3_acp(P, fit, big=10_000 if ctx.quick else 100_000)
    b = acp["best"]
    rows3.append(
        (
            "Fair interpolation with ACP",
            "— (Fig. 4b)",
            f"{acp['fit'].segments} (paper 354)",
            "71.3",
            fmt_t(t_acp),
            f"{71.3 / t_acp:,.0f}x",
            f"E = {acp['fit'].energy:.4g} on its 354 segments, {acp['energy_rescaled']:.4g} on ADP's "
            f"{fit.segments} (ADP: {fit.energy:.4g})",
        )
    )
    rows3.append(
        (
            "Fair interpolation with ADP",
            "—",
            f"{fit.segments} (paper 125)",
            "4.9",
            fmt_t(t),
            f"{4.9 / t:,.0f}x",
            f"{len(fit.inserted)} ADP",
        )
    )
    t, n, mb, fa = m(quiet(lambda: fs.approximate_curve(P, segments=70, adp=False, alpha=1.0, smoothing="paper")))
    rows3.append(
        ("Approximation (adp=False)", "Fig. 6a", "70", "0.05", fmt_t(t), f"{0.05 / t:,.0f}x", f"rms {fa.rms_error:.4f}")
    )
    t, n, mb, ff = m(quiet(lambda: fs.approximate_curve(P, segments=70, smoothing="paper", **paper)))
    rows3.append(
        (
            "Fair approximation with ADP",
            "Fig. 6b",
            "70",
            "1.2",
            fmt_t(t),
            f"{1.2 / t:,.0f}x",
            f"rms {ff.rms_error:.4f}, {len(ff.inserted)} ADP",
        )
    )
    ctx.t3 = dict(P=P, approx=fa, fair=ff)

    G = face_grid(122, 123) if not ctx.quick else face_grid(40, 41)
    segs = (56, 70) if not ctx.quick else (20, 25)
    rows4 = []
    paper4 = dict(energy="paper", alpha=1.0, beta=1.0)
    t_int, _, _, fi = m(quiet(lambda: fs.interpolate_surface(G, adp="paper", **paper4)))
    rows4.append(
        (
            "Fair interpolation",
            "—",
            "130 x 130",
            f"{fi.segments[0]} x {fi.segments[1]}",
            "21.1",
            fmt_t(t_int),
            f"{21.1 / t_int:,.0f}x",
            f"{len(fi.inserted[0])}+{len(fi.inserted[1])} rows+cols",
        )
    )
    t_ap, _, mb_ap, fa4 = m(
        quiet(lambda: fs.approximate_surface(G, segments=segs, adp=False, smoothing="paper", **paper4))
    )
    rows4.append(
        (
            "Approximation (adp=False)",
            "Fig. 8a",
            "56 x 70",
            f"{segs[0]} x {segs[1]}",
            "3.2",
            fmt_t(t_ap),
            f"{3.2 / t_ap:,.0f}x",
            f"rms {fa4.rms_error:.4f}",
        )
    )
    t_fa, _, mb_fa, ff4 = m(
        quiet(lambda: fs.approximate_surface(G, segments=segs, adp="paper", smoothing="paper", **paper4))
    )
    rows4.append(
        (
            "Fair approximation (adp='paper')",
            "Fig. 8b",
            "56 x 70",
            f"{segs[0]} x {segs[1]}",
            "6.8",
            fmt_t(t_fa),
            f"{6.8 / t_fa:,.0f}x",
            f"rms {ff4.rms_error:.4f}, {len(ff4.inserted[0])}+{len(ff4.inserted[1])} rows+cols",
        )
    )
    ctx.target(
        "Table 4 size (~15,000 samples, 56 x 70) approximation <= 50 ms",
        t_ap <= 0.05,
        f"adp=False {fmt_t(t_ap)}; adp=True {fmt_t(t_fa)}; fair interpolation {fmt_t(t_int)}",
    )
    # plot: the profile, plain vs fair approximation, with curvature
    fig, ax = plt.subplots(2, 2, figsize=(9, 7), gridspec_kw=dict(height_ratios=[3, 1.2]))
    for k, (f, title) in enumerate(
        ((fa, "a. approximation, L = 70 (adp=False)"), (ff, "b. fair approximation with ADP, L = 70"))
    ):
        tt = np.linspace(*f.curve.domain, 3000)
        xy = f.curve(tt)
        ax[0, k].plot(P[:, 0], P[:, 1], "kx", ms=4)
        ax[0, k].plot(xy[:, 0], xy[:, 1], "b-", lw=1)
        if len(f.inserted):
            q = f.curve(np.asarray(f.inserted, float))
            ax[0, k].plot(q[:, 0], q[:, 1], "rs", mfc="none", ms=5)
        ax[0, k].set_aspect("equal")
        ax[0, k].set_title(title, fontsize=9)
        ax[1, k].plot(tt / tt[-1], f.curve.curvature(tt)["curvature"], "k-", lw=0.8)
        ax[1, k].axhline(0, color="grey", lw=0.5)
        ax[1, k].set_ylim(-150, 150)
        ax[1, k].set_xlabel("curve parameter (normalised)")
    ax[1, 0].set_ylabel("curvature")
    fig.tight_layout()
    ctx.savefig(fig, "table3_profile.png")
    ctx.section(
        "1. The paper's Tables 3 and 4",
        [
            f"Table 3 data: a synthetic 119-point face profile (`face_profile(seed={seed[0]}, doubles={seed[1]}, "
            f"noise={seed[2]})` in scripts/bench: forehead, brow, eye, nose, lips, chin as Gaussian bumps on a "
            f"sine arc, sampled at {118 - seed[1]} single and {seed[1]} double equal arc-length steps; Gaussian "
            f"noise of {100 * seed[2]:g} % of the profile height on both coordinates). (noise, doubles, seed) is "
            "the first triple (noise and doubles from high to low) whose fair interpolation with ADP has the "
            "paper's L = 125; noise itself makes the ADP rule insert points. Paper: SGI Indy (1995); ours: "
            "this machine. `speed-up` = paper s / our s (hardware and algorithm together). Every fit here uses the "
            "paper's options (`adp='paper'`, `smoothing='paper'`, alpha = beta = 1, the product functional), "
            "whatever the library's defaults.",
            table(("Method", "Figure", "L", "paper (s)", "ours", "speed-up", "notes"), rows3),
            f"ACP against ADP on this profile (scripts/bench `table3_acp`: the fits timed interleaved, best of 30 "
            f"each, load as in the header). Banded (ours): ACP {fmt_t(b['acp'])}, ADP {fmt_t(b['adp'])}, a ratio "
            f"ACP / ADP of {b['acp'] / b['adp']:.1f} (the paper's: 71.3 s / 4.9 s = 14.6). The same KKT solved "
            f"densely (numpy.linalg.solve, one BLAS thread, as without band solvers): ACP "
            f"{fmt_t(b['acp dense'])} for {acp['fit'].segments + 3 + 119} unknowns, ADP {fmt_t(b['adp dense'])} "
            f"for {fit.segments + 3 + 119}, a ratio of {b['acp dense'] / b['adp dense']:.1f}. On "
            f"{acp['big']:,} points sampled at random along a sine (best of 3): ACP "
            f"{fmt_t(acp['large']['acp'])} on {acp['large']['acp L']:,} segments, ADP (the paper's rule) "
            f"{fmt_t(acp['large']['adp'])} on {acp['large']['adp L']:,}, a ratio of "
            f"{acp['large']['acp'] / acp['large']['adp']:.1f}. The dense ACP agrees with the banded one to "
            f"{acp['dense_agree']:.1g} (relative). Energy (1) depends on the parameter, so ACP's value on its "
            f"354 unit segments is not ADP's on {fit.segments}: rescaled to ADP's domain (t' = t {fit.segments}/354: "
            f"stretching x 354/{fit.segments}, bending x (354/{fit.segments})^3) it is "
            f"{acp['energy_rescaled']:.4g} against ADP's {fit.energy:.4g}. Independent of the parameter, the "
            f"curves' bending (integral of curvature^2 over arc length) and inflections: ACP "
            f"{acp['fair_acp'][0]:.4g}, {acp['fair_acp'][1]} inflections, largest curvature "
            f"{acp['fair_acp'][2]:.3g}; ADP {acp['fair_adp'][0]:.4g}, {acp['fair_adp'][1]} inflections, largest "
            f"curvature {acp['fair_adp'][2]:.3g} (the integral is dominated by the sharpest turns, where the "
            "noise makes the interpolant nearly cusp).",
            "![Table 3 profile](docs/bench/table3_profile.png)",
            f"Table 4 data: a synthetic face height field of {G.shape[0]} x {G.shape[1]} = {G.shape[0] * G.shape[1]:,} "
            "samples (`face_grid()`: head ellipsoid, nose, eye sockets, brows, lips, chin; noise 0.4 % of the "
            "height). The paper's fair interpolation had 130 x 130 segments; ours has the segments its ADP rule "
            "gives on this grid.",
            table(
                ("Method", "Figure", "paper L_u x L_v", "ours L_u x L_v", "paper (s)", "ours", "speed-up", "notes"),
                rows4,
            ),
        ],
    )

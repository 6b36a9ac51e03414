# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 5. scaling."""

from __future__ import annotations

import numpy as np

import fairspline as fs

from .common import fmt_mb, fmt_t, g, plt, quiet, table
from .holes import hole_mask
from .tolerance import height_truth


# ------------------------------------------------------------------------------------------------
# 5. scaling
# ------------------------------------------------------------------------------------------------
def dense_paper_interp(P):
    """The paper's dense formulation, eq. (6)-(11): V = A^-1 (D X + D0), K_A = A^-T K A^-1 with dense inverses.

    Uniform parameters (no ADP: X are the two end conditions, rows 0 and n of eq. 7), cubic, L = m - 1."""
    from fairspline.core.bspline import collocation
    from fairspline.core.energies import energy_matrix

    m = P.shape[0]
    L = m - 1
    n = L + 3
    B = collocation(np.arange(m, dtype=float), L, 3).toarray()  # (m, n)
    A = np.zeros((n, n))
    A[1:-1] = B  # interpolation rows
    A[0, :3] = [1, -2, 1]  # end-condition rows (second
    A[-1, -3:] = [1, -2, 1]  # differences), their values unknown
    Ainv = np.linalg.inv(A)
    K = energy_matrix(L, 3).toarray()
    KA = Ainv.T @ K @ Ainv
    D = np.zeros((n, 2))
    D[0, 0] = D[-1, 1] = 1.0
    D0 = np.zeros((n, P.shape[1]))
    D0[1:-1] = P
    X = np.linalg.solve(D.T @ KA @ D, -D.T @ KA @ D0)
    return Ainv @ (D @ X + D0)


def bench_scaling(ctx):
    rng = np.random.default_rng(3)
    sizes = [10**k for k in ((3, 4, 5, 6, 7) if not ctx.quick else (3, 4))]
    budget = 20.0
    mem_cap = 4096.0
    rec = {}

    def run(name, size, fn, step=10):
        if rec.get(name, {}).get("stopped"):
            return
        last = rec.get(name, {}).get("pts")
        if last and last[-1][1] * step > 3 * budget:  # the next size would take well over the budget
            rec[name]["stopped"] = f"not run beyond {last[-1][0]:,}: {step}x the size predicted over {3 * budget:g} s"
            return
        try:
            t, k, mb, _ = ctx.measure(quiet(fn), reps=1 if size >= 10**6 else None)
        except MemoryError:
            rec.setdefault(name, {"pts": []})["stopped"] = f"MemoryError at {size:,}"
            return
        d = rec.setdefault(name, {"pts": []})
        d["pts"].append((size, t, mb))
        if t > budget or mb > mem_cap:
            d["stopped"] = f"stopped after {size:,} ({fmt_t(t)}, {fmt_mb(mb)})"

    curve_t = None
    for N in sizes:
        s = np.linspace(0, 40 * np.pi, N)
        P = np.c_[np.cos(s) * (1 + 0.1 * s), np.sin(s) * (1 + 0.1 * s), 0.05 * s]
        P = P + 1e-4 * rng.standard_normal(P.shape)
        run("curve interpolate_curve", N, lambda P=P: fs.interpolate_curve(P))
        if N == 10**5 and rec["curve interpolate_curve"]["pts"]:
            curve_t = rec["curve interpolate_curve"]["pts"][-1][1]
        run("curve approximate_curve (L = N/10)", N, lambda P=P, N=N: fs.approximate_curve(P, segments=max(4, N // 10)))
        run("curve interpolate_curve adp=False", N, lambda P=P: fs.interpolate_curve(P, adp=False))
    for N in (250, 500, 1000, 2000, 4000, 8000) if not ctx.quick else (250, 500):
        s = np.linspace(0, 4 * np.pi, N)
        P = np.c_[np.cos(s), np.sin(s), 0.05 * s] + 1e-4 * rng.standard_normal((N, 3))
        name = "curve dense paper eq. (10)-(11), adp=False"
        d = rec.get(name)
        if d and d["pts"] and d["pts"][-1][1] * 8 > budget:
            d["stopped"] = (
                f"stopped at {d['pts'][-1][0]:,}: doubling (8x the O(N³) cost) predicted "
                f"{8 * d['pts'][-1][1]:.0f} s > {budget:g} s"
            )
            break
        run(name, N, lambda P=P: dense_paper_interp(P), step=2)
    for N in sizes:
        n = int(round(np.sqrt(N)))
        x = np.linspace(0, 1, n)
        X, Y = np.meshgrid(x, x, indexing="ij")
        G = np.dstack([X, Y, height_truth(X, Y) + 0.01 * rng.standard_normal(X.shape)])
        L = max(4, n // 10)
        run(
            "grid approximate_surface complete (L = n/10)",
            N,
            lambda G=G, L=L: fs.approximate_surface(G, segments=(L, L), adp=False),
        )
        mask = hole_mask((n, n), 0.10, "blobs", seed=4)
        Gm = G.copy()
        Gm[~mask] = np.nan
        run(
            "grid approximate_surface 10% holes (L = n/10)",
            N,
            lambda Gm=Gm, mask=mask, L=L: fs.approximate_surface(Gm, mask=mask, segments=(L, L), adp=False),
        )
        del G, Gm
    if curve_t is not None:
        ctx.target("10^5-point curve interpolation <= 1 s", curve_t <= 1.0, fmt_t(curve_t))
    for name in (
        "curve interpolate_curve",
        "curve approximate_curve (L = N/10)",
        "curve interpolate_curve adp=False",
        "grid approximate_surface complete (L = n/10)",
        "grid approximate_surface 10% holes (L = n/10)",
    ):
        pts = rec.get(name, {}).get("pts", [])
        if pts:  # the input curve or grid is N x 3 doubles
            limit = lambda N: 4 * N * 24 / 2**20 + 200
            over = [(N, mb) for N, _, mb in pts if not mb <= limit(N)]
            N, _, mb = pts[-1]
            ctx.target(
                f"memory <= 4x input + 200 MB at every size, {name}",
                not over,
                f"largest {N:,}: peak {fmt_mb(mb)}, limit {fmt_mb(limit(N))}"
                + (f"; over at {', '.join(f'{a:,}' for a, _ in over)}" if over else ""),
            )
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    rows = []
    for name, d in rec.items():
        pts = np.array(d["pts"])
        if not len(pts):
            continue
        ax[0].loglog(pts[:, 0], pts[:, 1], "o-", label=name)
        ax[1].loglog(pts[:, 0], np.maximum(pts[:, 2], 0.1), "o-", label=name)
        slope = np.polyfit(np.log(pts[:, 0]), np.log(pts[:, 1]), 1)[0] if len(pts) > 2 else float("nan")
        if len(pts) > 2:  # slope over the upper sizes, where fixed costs no longer dominate
            slope = np.polyfit(np.log(pts[-3:, 0]), np.log(pts[-3:, 1]), 1)[0]
        if name.startswith("curve dense"):
            rows.append([name] + ["see below"] * len(sizes) + [g(slope, 2), d.get("stopped", "")])
            continue
        rows.append(
            [name]
            + [next((f"{fmt_t(t)} / {fmt_mb(mb)}" for s_, t, mb in d["pts"] if s_ == N), "—") for N in sizes]
            + [g(slope, 2), d.get("stopped", "")]
        )
    dense_pts = rec.get("curve dense paper eq. (10)-(11), adp=False", {}).get("pts", [])
    dense_txt = ", ".join(f"{N:,}: {fmt_t(t)} / {fmt_mb(mb)}" for N, t, mb in dense_pts)
    ref = np.array([min(250, sizes[0]), sizes[-1]], float)
    ax[0].loglog(ref, 1e-6 * ref, "k:", lw=0.8, label="slope 1 (linear)")
    ax[0].set_xlabel("samples")
    ax[0].set_ylabel("time (s)")
    ax[1].set_xlabel("samples")
    ax[1].set_ylabel("peak memory rise (MB)")
    ax[1].loglog(ref, ref * 24 / 2**20 * 4 + 200, "k--", lw=0.8, label="4x input + 200 MB")
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    ctx.savefig(fig, "scaling.png")
    ctx.section(
        "5. Scaling from 10^3 to 10^7 samples",
        [
            "Curves: a noisy 3-D spiral of N points (`interpolate_curve`, `approximate_curve(segments=N/10)`). "
            "Grids: the height field of §2 at n x n ≈ N, `approximate_surface(segments=(n/10, n/10), "
            "adp=False)`, complete and with 10 % blob holes. The dense paper formulation builds A^-1 and "
            "K_A = A^-T K A^-1 as dense matrices (eq. 10-11; no ADP, the two end conditions as the unknowns). "
            f"A series stops after a size that took over {budget:g} s or {mem_cap:g} MB, or when ten times the "
            f"size is predicted (linear) over {3 * budget:g} s; the dense one doubles from 250 while 8x the last "
            f"time stays within {budget:g} s. Sizes ≥ 10^6 run once. "
            "Cells: time / peak memory rise; `slope`: log-log slope of time over the three largest sizes "
            "(1 = linear).",
            table(["workload"] + [f"{N:,}" for N in sizes] + ["slope", "stop"], rows),
            f"Dense paper formulation (N points: time / peak memory): {dense_txt}.",
            "![scaling](docs/bench/scaling.png)",
        ],
    )

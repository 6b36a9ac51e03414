# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: 6. batch."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time

import numpy as np


# ------------------------------------------------------------------------------------------------
# 6. batch
# ------------------------------------------------------------------------------------------------
def _batch_scan(path, seed, nu=160, nv=120):
    """A bumpy tilted sheet point cloud with a hole and dropouts (grid=plane), like sample_scans' sheet."""
    from fairspline.io import write_mesh

    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(nu, dtype=float), np.arange(nv, dtype=float), indexing="ij")
    z = (
        3.0 * np.exp(-((i - nu * 0.3) ** 2 + (j - nv * 0.4) ** 2) / (0.02 * nu * nv))
        - 2.0 * np.exp(-((i - nu * 0.7) ** 2 + (j - nv * 0.6) ** 2) / (0.03 * nu * nv))
        + 0.5 * np.sin(i / 7.0 + seed) * np.cos(j / 9.0)
    )
    pts = np.stack([i, j, z], -1) + rng.normal(0, 0.02, (nu, nv, 3)) * [0, 0, 1]
    mask = ((i - nu * 0.6) ** 2 + (j - nv * 0.3) ** 2 > 0.002 * nu * nv) & (rng.random((nu, nv)) > 0.03)
    write_mesh(path, pts[mask], None, overwrite=True)
    return path


def batch_throughput(n_scans=8, workers=(1, 2), *, size=(160, 120), params=None):
    """Scans per minute of ``fairspline.doors.batch.run`` on ``n_scans`` generated scans, for each local
    worker count: wall-clock time of the whole batch, pool start-up included (what a user waits for).
    Returns ``{workers: scans_per_minute}``; the scans are ``size`` point clouds fitted with ``params``
    (default: tolerance 0.05)."""
    from fairspline.doors import batch

    params = dict({"tolerance": 0.05}, **(params or {}))
    folder = tempfile.mkdtemp(prefix="fairspline-bench-")
    try:
        src = os.path.join(folder, "scans")
        os.makedirs(src, exist_ok=True)
        paths = [_batch_scan(os.path.join(src, f"scan{k:03d}.ply"), k, *size) for k in range(n_scans)]
        out = {}
        for w in workers:
            t0 = time.perf_counter()
            recs = batch.run(
                paths, os.path.join(folder, f"out{w}"), params=params, workers=w, resume=False, progress=False
            )
            dt = time.perf_counter() - t0
            bad = [r for r in recs if r["status"] != "ok"]
            if bad:
                raise RuntimeError(f"benchmark scan failed: {bad[0]['input']}: {bad[0]['error']}")
            out[w] = 60.0 * n_scans / dt
        return out
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def bench_batch(ctx):
    r = batch_throughput(n_scans=1, workers=(1,)) if ctx.quick else batch_throughput(n_scans=8, workers=(1, 2))
    ctx.section(
        "6. Batch throughput",
        [
            "`batch_throughput(n_scans=8, workers=(1, 2))` in scripts/bench (scans per minute by local workers):",
            "```\n" + json.dumps(r, indent=2, default=str) + "\n```",
        ],
    )

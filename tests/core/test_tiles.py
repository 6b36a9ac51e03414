# SPDX-License-Identifier: GPL-3.0-or-later
"""One grid fitted tile by tile (fairspline.core.tiles): the assembled control net against the
single-domain fit and against a direct sparse solve of the global normal equations; the overlap rule;
holes across tile boundaries; unequal edge tiles; memory maps and dask arrays; a real Dask cluster on
127.0.0.1 with a worker killed mid-run; the refusals."""

import os
import signal
import time

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import fairspline as fs
from fairspline.core.bspline import collocation
from fairspline.core.energies import grid_energy_terms
from fairspline.core.errors import FairsplineError
from fairspline.core.lattice_fill import fill_missing
from fairspline.core.tiles import overlap_for, plan_axis

A, B = (0.01, 0.01), (1.0, 1.0)


def _grid(nu, nv, seed=1, holes=((60, 90, 40, 75),)):
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(nu, dtype=float), np.arange(nv, dtype=float), indexing="ij")
    z = 10 * np.sin(u / 13) * np.cos(v / 11) + 0.05 * rng.normal(size=u.shape)
    m = np.ones(u.shape, bool)
    for a, b, c, d in holes:
        m[a:b, c:d] = False
    g = np.dstack([u, v, z])
    g[~m] = np.nan  # never read
    return g, m, float(np.ptp(z[m]))


def _direct(g, m, segments, lam):
    """The global penalised fit, (B^T B + lam K) vec V = B^T vec P on the lattice-filled grid, by a sparse
    direct solve of the Kronecker system: independent of the conjugate gradients and of the tiles."""
    nu, nv = m.shape
    F = fill_missing(np.where(m[..., None], g, 0.0), m, "thin-plate", A, B, reach=8)
    Bu = collocation(np.arange(nu) * segments[0] / (nu - 1), segments[0], 3)
    Bv = collocation(np.arange(nv) * segments[1] / (nv - 1), segments[1], 3)
    Bk = sp.kron(Bu, Bv).tocsr()
    K = sum(w * sp.kron(Mu, Mv) for w, Mu, Mv in grid_energy_terms("thin-plate", segments, (3, 3), A, B))
    x = spla.spsolve((Bk.T @ Bk + lam * K).tocsc(), Bk.T @ F.reshape(-1, 3))
    return x.reshape(segments[0] + 3, segments[1] + 3, 3)


def _diff(f1, f2, relief):
    return float(np.abs(f1.surface.coefficients - f2.surface.coefficients).max()) / relief


def test_overlap_rule_bounds_the_seam_and_cutting_it_grows_the_error():
    g, m, relief = _grid(161, 131)
    S, lam = (80, 65), 1.0
    ref = _direct(g, m, S, lam)
    errs = []
    for ov in (None, 12, 9, 6, 3):
        t = fs.approximate_surface(g, mask=m, segments=S, smoothing=lam, robust=False, adp=False, tile=50, overlap=ov)
        err = float(np.abs(t.surface.coefficients - ref).max()) / relief
        rho, M = t.tiling["decay"][0], t.tiling["overlap"][0]
        # the rule: the seam error relative to the relief stays below rho^M (above the solver's floor)
        assert err <= max(rho**M, 1e-9), (ov, M, rho, err)
        errs.append(err)
    assert errs[0] < 1e-8  # the chosen overlap: the global fit to the solver's precision
    assert all(b > 5 * a for a, b in zip(errs[1:], errs[2:])), errs  # each cut grows it
    assert errs[-1] > 1e-4  # three spans are not enough: the rule is not vacuous


def test_overlap_rule_interpolation_decays_like_the_cardinal_spline():
    M, rho = overlap_for("interpolate", 3, 0.01, 1.0)
    assert abs(rho - (2 - np.sqrt(3))) < 2e-3  # the cubic interpolating spline's cardinal function
    g, m, relief = _grid(140, 120, holes=())
    whole = fs.interpolate_surface(g, adp=False)
    errs = [_diff(fs.interpolate_surface(g, adp=False, tile=40, overlap=ov), whole, relief) for ov in (None, 8, 4, 2)]
    assert errs[0] < 1e-9
    assert errs[1] < errs[2] < errs[3] and errs[3] > 1e-4, errs
    for e, ov in zip(errs[1:], (8, 4, 2)):
        assert e <= rho**ov, (ov, e)


def test_tile_boundary_through_a_hole():
    # tile 50: boundaries at rows/cols 50 and 100 cut both holes
    g, m, relief = _grid(157, 141, holes=((40, 70, 35, 65), (95, 110, 90, 125)))
    whole = fs.interpolate_surface(g, mask=m, adp=False)
    tiled = fs.interpolate_surface(g, mask=m, adp=False, tile=50)
    assert tiled.tiling["holes"] == 2 and tiled.filled == whole.filled == int((~m).sum())
    assert _diff(tiled, whole, relief) < 1e-9
    u, v = tiled.parameters
    on = tiled.surface(u, v)[m]
    assert np.abs(on - g[m]).max() < 1e-8 * relief  # interpolation: through every measured cell
    S = (78, 70)
    whole = fs.approximate_surface(g, mask=m, segments=S, smoothing=0.5, robust=False, adp=False)
    tiled = fs.approximate_surface(g, mask=m, segments=S, smoothing=0.5, robust=False, adp=False, tile=50)
    assert _diff(tiled, whole, relief) < 1e-6  # the single-domain fit's own CG stops at 1e-10
    assert float(np.abs(tiled.surface.coefficients - _direct(g, m, S, 0.5)).max()) < 1e-8 * relief
    assert abs(tiled.rms_error - whole.rms_error) < 1e-6 * whole.rms_error
    assert abs(tiled.energy - whole.energy) < 1e-6 * whole.energy


def test_unequal_tiles_at_the_edges():
    g, m, relief = _grid(157, 113, holes=((150, 157, 0, 9),))  # a hole in a corner, at the edge tiles
    tiled = fs.interpolate_surface(g, mask=m, adp=False, tile=(40, 35))
    plan = plan_axis(157 + 2, 156, 40, 17)
    sizes = [b - a for (a, b), _ in plan]
    assert len(set(sizes)) > 1 and sum(sizes) == 159  # the edge tile differs; the owns partition the net
    assert tiled.tiling["tiles"] == (4, 4)  # along v: 35, 35, 35 and 10 control points
    assert _diff(tiled, fs.interpolate_surface(g, mask=m, adp=False), relief) < 1e-9
    # paper's least squares (smoothing 0) on segments that divide the cells unevenly
    whole = fs.approximate_surface(g, mask=m, segments=(61, 47), smoothing="paper", adp=False)
    tiled = fs.approximate_surface(g, mask=m, segments=(61, 47), smoothing="paper", adp=False, tile=(40, 35))
    assert _diff(tiled, whole, relief) < 1e-8


def test_memmap_and_dask_array_inputs(tmp_path):
    g, m, relief = _grid(120, 110)
    ref = fs.approximate_surface(g, mask=m, segments=(60, 50), smoothing=1.0, robust=False, adp=False, tile=45)
    mm = np.lib.format.open_memmap(tmp_path / "g.npy", mode="w+", dtype=np.float64, shape=g.shape)
    mm[:] = g
    mm.flush()
    mm = np.load(tmp_path / "g.npy", mmap_mode="r")
    got = fs.approximate_surface(mm, mask=m, segments=(60, 50), smoothing=1.0, robust=False, adp=False, tile=45)
    assert np.array_equal(got.surface.coefficients, ref.surface.coefficients)
    da = pytest.importorskip("dask.array")
    dg, dm = da.from_array(g, chunks=(32, 32, 3)), da.from_array(m, chunks=(32, 32))
    got = fs.approximate_surface(dg, mask=dm, segments=(60, 50), smoothing=1.0, robust=False, adp=False, tile=45)
    assert np.array_equal(got.surface.coefficients, ref.surface.coefficients)
    # mask=None: the finite cells (the holes hold NaN)
    got = fs.interpolate_surface(dg, adp=False, tile=45)
    assert _diff(got, fs.interpolate_surface(g, mask=m, adp=False), relief) < 1e-9
    # the net assembled in a memory map
    net = tmp_path / "net.npy"
    got = fs.approximate_surface(
        mm,
        mask=m,
        segments=(60, 50),
        smoothing=1.0,
        robust=False,
        adp=False,
        tile=45,
        out=lambda shape, dtype: np.lib.format.open_memmap(net, mode="w+", dtype=dtype, shape=shape),
    )
    assert np.array_equal(np.load(net), ref.surface.coefficients)


def test_a_tolerance_chooses_segments_and_lambda_once_from_a_sample_of_tiles():
    g, m, relief = _grid(240, 220)  # noise 0.05 planted everywhere
    f = fs.approximate_surface(g, mask=m, tolerance=0.05, robust=False, adp=False, tile=100)
    sample = f.tiling["sample"]
    assert len(sample) == 4 and all(abs(s["rms_error"] - 0.05) < 1e-3 for s in sample)
    assert f.smoothing == np.median([s["lambda"] for s in sample])
    dens = np.median([s["segments"][0] / 99 for s in sample])
    assert f.segments[0] == round(dens * 239)
    assert f.tolerance == 0.05 and abs(f.rms_error - 0.05) < 0.1 * 0.05  # the whole grid meets it to 10 %
    whole = fs.approximate_surface(g, mask=m, segments=f.segments, smoothing=f.smoothing, robust=False, adp=False)
    assert _diff(f, whole, relief) < 1e-6  # one global choice: the tiles are the single-domain fit


def test_refusals_say_what_to_use():
    g, m, _ = _grid(80, 70)
    kw = dict(mask=m, tile=30)
    with pytest.raises(FairsplineError, match="alpha='auto'"):
        fs.interpolate_surface(g, alpha="auto", **kw)
    with pytest.raises(FairsplineError, match="smoothing='auto'"):
        fs.approximate_surface(g, tolerance=0.1, smoothing="paper", robust=False, **kw)
    with pytest.raises(FairsplineError, match="exactly one of"):
        fs.approximate_surface(g, robust=False, **kw)
    with pytest.raises(FairsplineError, match="robust=False"):
        fs.approximate_surface(g, segments=(30, 30), smoothing=1.0, **kw)
    with pytest.raises(FairsplineError, match="tile size"):
        fs.interpolate_surface(g, mask=m, tile=0)
    # a gap in the rows: the ADP rule inserts rows, lines that span the grid
    rows = np.r_[np.arange(40), np.arange(40, 80) + 12.0]
    u, v = np.meshgrid(rows, np.arange(70.0), indexing="ij")
    gap = np.dstack([u, v, np.sin(u / 9) + np.cos(v / 7)])
    assert fs.interpolate_surface(gap).segments[0] > 79  # untiled, it inserts
    with pytest.raises(FairsplineError, match="inserts .* rows.*adp=False"):
        fs.interpolate_surface(gap, tile=30)
    assert fs.interpolate_surface(gap, tile=30, adp=False).segments == (79, 69)
    da = pytest.importorskip("dask.array")
    with pytest.raises(FairsplineError, match="dask array give adp=False"):
        fs.interpolate_surface(da.from_array(g), mask=m, tile=30)


# ---------------------------------------------------------------------------------- a real Dask cluster


def _worker_pids(client):
    return set(client.run(os.getpid).values())


def test_on_a_dask_cluster_equals_in_process_and_runs_on_the_workers(dask_client):
    g, m, relief = _grid(260, 240, holes=((40, 120, 80, 110), (150, 200, 170, 240), (230, 260, 10, 60)))
    kw = dict(mask=m, segments=(130, 120), smoothing=2.0, robust=False, adp=False, tile=60)
    here = fs.approximate_surface(g, **kw)
    there = fs.approximate_surface(g, client=dask_client, **kw)
    # the same computation in other processes (their BLAS may run another thread count): equal to rounding
    assert _diff(there, here, relief) < 1e-10
    rep = there.tiling
    pids = {int(k.rsplit(":", 1)[1]) for k in rep["workers"]}
    assert pids <= _worker_pids(dask_client) and len(pids) == 2 and os.getpid() not in pids
    assert rep["executor"].startswith("tcp://127.0.0.1:") and rep["retries"] >= 1
    assert max(rep["peak_rss_bytes"].values()) < 1 << 30  # under the workers' memory limit
    assert max(rep["peak_rss_bytes"].values()) < rep["memory_bound_bytes"] + (200 << 20)
    whole = fs.approximate_surface(g, mask=m, segments=(130, 120), smoothing=2.0, robust=False, adp=False)
    assert _diff(there, whole, relief) < 1e-5
    ti = fs.interpolate_surface(g, mask=m, adp=False, tile=100, client=dask_client)
    assert _diff(ti, fs.interpolate_surface(g, mask=m, adp=False), relief) < 1e-9
    # a dask array on a dask client: each window computed on the cluster and handed to its task as a future
    da = pytest.importorskip("dask.array")
    lazy = fs.approximate_surface(
        da.from_array(g, chunks=(64, 64, 3)), client=dask_client, **{**kw, "mask": da.from_array(m, chunks=(64, 64))}
    )
    assert _diff(lazy, here, relief) < 1e-10 and len(lazy.tiling["workers"]) == 2


def test_a_worker_killed_mid_run_is_replaced_and_its_tile_recomputed(dask_client):
    g, m, relief = _grid(300, 280, seed=3, holes=((100, 160, 100, 180), (250, 300, 20, 90)))
    kw = dict(mask=m, segments=(150, 140), smoothing=1.0, robust=False, adp=False, tile=50)
    here = fs.approximate_surface(g, **kw)
    killed = []

    def kill_one_busy_worker(done, total):
        if killed or done < 2:
            return
        # a worker that is running a tile now: its process is killed (SIGKILL, no clean-up)
        for addr, tasks in dask_client.processing().items():
            if any("_tile_task" in str(t) for t in tasks):
                pid = dask_client.run(os.getpid, workers=[addr])[addr]
                os.kill(pid, signal.SIGKILL)
                killed.append((addr, pid, len(tasks)))
                return

    there = fs.approximate_surface(g, client=dask_client, tile_progress=kill_one_busy_worker, **kw)
    assert killed and killed[0][2] >= 1, "no worker was busy when one was to be killed"
    assert _diff(there, here, relief) < 1e-10
    assert there.tiling["tiles"][0] * there.tiling["tiles"][1] == sum(there.tiling["workers"].values())
    # the nanny restarts the killed worker: the cluster has two workers again
    deadline = time.time() + 60
    while len(dask_client.scheduler_info()["workers"]) < 2 and time.time() < deadline:
        time.sleep(0.5)
    assert killed[0][1] not in _worker_pids(dask_client)


def test_each_workers_measured_peak_is_within_the_reported_memory_bound(dask_client):
    """The per-worker memory bound in ``fit.tiling`` bounds each worker's own measured peak resident set
    (VmHWM, start-up included): a height field with many holes, windows of ~0.66 million cells, on 2 workers."""
    dask_client.restart(timeout=120)  # fresh workers: their VmHWM is this fit's, not an earlier test's
    rng = np.random.default_rng(11)
    holes = [(a, a + h, b, b + w) for a, b, h, w in rng.integers([0, 0, 4, 4], [1340, 840, 40, 40], (80, 4))]
    g, m, _ = _grid(1400, 900, seed=11, holes=holes)
    t = fs.interpolate_surface(g[..., 2:], mask=m, adp=False, tile=(700, 900), client=dask_client)
    rep = t.tiling
    peaks = rep["peak_rss_bytes"]
    assert peaks and rep["holes"] > 40, rep  # one worker may run both tiles (where their windows were sent)
    print(
        f"\nbound {rep['memory_bound_bytes'] / 2**20:.0f} MiB, peaks", {k: round(v / 2**20) for k, v in peaks.items()}
    )
    assert max(peaks.values()) <= rep["memory_bound_bytes"], (peaks, rep["memory_bound_bytes"])


def test_windows_reach_the_workers_outside_the_task_graph(dask_client):
    """Windows of 12 MB (dask warns of task graphs above 10 MB) are scattered to the workers, not put in
    the graph: no large-graph warning, and the net is the in-process one."""
    import warnings

    g, m, relief = _grid(1400, 700, seed=4, holes=((300, 340, 500, 560), (690, 720, 100, 150)))
    kw = dict(mask=m, adp=False, tile=(700, 700))
    here = fs.interpolate_surface(g, **kw)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        there = fs.interpolate_surface(g, client=dask_client, **kw)
    assert there.tiling["window_cells"] * 3 * 8 > 10 << 20  # each window alone is above dask's threshold
    assert not [w for w in seen if "large graph" in str(w.message)], [str(w.message)[:80] for w in seen]
    assert _diff(there, here, relief) < 1e-10 and len(there.tiling["workers"]) == 2


def test_a_store_resumes_finished_tiles():
    g, m, relief = _grid(150, 130)
    kw = dict(mask=m, segments=(70, 60), smoothing=1.0, robust=False, adp=False, tile=40)
    store, seen = {}, []

    def stop_after_three(done, total):
        seen.append((done, total))
        if done == 3:
            raise KeyboardInterrupt  # an interrupted run: three tiles finished

    with pytest.raises(KeyboardInterrupt):
        fs.approximate_surface(g, store=store, tile_progress=stop_after_three, **kw)
    total = seen[-1][1]
    assert len(store) == 3 and seen[-1][0] == 3 and total > 3
    solved = []
    again = fs.approximate_surface(g, store=store, tile_progress=lambda d, t: solved.append(d), **kw)
    assert again.tiling["resumed"] == 3 and sum(again.tiling["workers"].values()) == total - 3
    assert solved[-1] == total and len(store) == total
    fresh = fs.approximate_surface(g, **kw)
    assert _diff(again, fresh, relief) == 0.0 and again.rms_error == pytest.approx(fresh.rms_error, rel=1e-12)


def test_a_thread_pool_executor_is_a_client_too():
    from concurrent.futures import ThreadPoolExecutor

    g, m, relief = _grid(150, 130)
    kw = dict(mask=m, segments=(70, 60), smoothing=1.0, robust=False, adp=False, tile=40)
    with ThreadPoolExecutor(2) as ex:
        pooled = fs.approximate_surface(g, client=ex, **kw)
    assert _diff(pooled, fs.approximate_surface(g, **kw), relief) < 1e-10
    assert pooled.tiling["executor"] == "ThreadPoolExecutor" and pooled.tiling["retries"] == 0


@pytest.mark.slow
def test_exact_on_3000_squared_with_holes_on_two_workers(dask_client):
    """The issue's exactness criterion: 3000 x 3000 with holes, the same segments and lambda, the tiled net
    on 2 workers equals the single-domain fit to 1e-5 of the relief, no worker over its memory limit."""
    n = 3000
    rng = np.random.default_rng(7)
    holes = [
        (int(a), int(a) + int(h), int(b), int(b) + int(w))
        for a, b, h, w in rng.integers([0, 0, 5, 5], [n - 80, n - 80, 80, 80], (60, 4))
    ]
    g, m, relief = _grid(n, n, seed=7, holes=holes)
    kw = dict(mask=m, segments=(1000, 1000), smoothing=1.0, robust=False, adp=False)
    t0 = time.time()
    whole = fs.approximate_surface(g, **kw)
    t1 = time.time()
    tiled = fs.approximate_surface(g, client=dask_client, tile=1000, **kw)
    t2 = time.time()
    err = _diff(tiled, whole, relief)
    peak = max(tiled.tiling["peak_rss_bytes"].values())
    print(
        f"\n3000^2: max |dV| / relief = {err:.3g}; single-domain {t1 - t0:.1f} s, tiled on 2 workers {t2 - t1:.1f} s; "
        f"per-worker peak RSS {peak / 2**20:.0f} MiB (limit 1024); {tiled.tiling}"
    )
    assert err < 1e-5
    assert peak < 1 << 30


def test_large_grids_label_their_holes_like_small_ones():
    from fairspline.core import hole_windows as hw

    m = np.random.default_rng(0).random((700, 900)) > 0.002
    grown = hw._grow(hw._grow(~m, 10, 0), 10, 1)
    lab, boxes = hw._pieces(grown)
    lab2, boxes2 = hw._pieces_ndimage(grown)
    assert len(boxes) > 50 and np.array_equal(lab, lab2) and boxes == boxes2


def test_a_workers_peak_memory_is_its_own_not_its_parents():
    """The per-worker peak in ``fit.tiling`` is the worker's own: getrusage's ru_maxrss survives exec, so a
    worker started by a large process (a test session, a notebook) would report that process's size."""
    import subprocess
    import sys

    big = np.ones(100_000_000)  # 800 MB in this process, touched
    code = "from fairspline.core.tiles import _peak_rss\nprint(_peak_rss())"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) < big.nbytes / 4

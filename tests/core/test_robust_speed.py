"""The fast paths of the robust first estimate (core/robust.py) against the plain computations they replace:
the sorting networks against every 0/1 input and against ``np.nanmedian``, and the second round judged by
tiles against that round judged on the whole grid."""

import itertools
import warnings

import numpy as np
import pytest

from fairspline.core import robust as R
from fairspline.core.noise import estimate_noise_grid


@pytest.mark.parametrize("n", sorted(R._NETWORKS))
def test_each_sorting_network_sorts_every_0_1_input(n):
    # the 0-1 principle: a comparator network that sorts every 0/1 sequence sorts every sequence
    bits = np.array(list(itertools.product((0.0, 1.0), repeat=n))).T  # (n, 2^n)
    got = R._sort_stack(bits.copy())
    assert np.array_equal(got, np.sort(bits, axis=0))


@pytest.mark.parametrize("depth", [3, 8, 9])
@pytest.mark.parametrize("trailing", [(), (3,)])
def test_the_stack_median_is_nanmedian(depth, trailing):
    rng = np.random.default_rng(depth)
    X = rng.normal(size=(depth, 40, 30) + trailing)
    X[rng.random(X.shape) < 0.3] = np.nan
    X[:, 0, 0] = np.nan  # a cell with no value at all
    X[:, 1, 1] = 2.0  # ties
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        want = np.nanmedian(X, axis=0)
    assert np.array_equal(R._nanmedian_stack(X), want, equal_nan=True)


def _spiky_grid(n=150, spikes=40, seed=3):
    x = np.linspace(0, 3, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    rng = np.random.default_rng(seed)
    Z = 0.4 * np.sin(X) * np.cos(1.3 * Y) + rng.normal(scale=0.01, size=X.shape)
    G = np.stack([X, Y, Z], -1)
    m = np.ones(X.shape, bool)
    m[(X - 1.2) ** 2 + (Y - 2.0) ** 2 < 0.1] = False  # a hole with a rim
    cells = rng.choice(n * n, spikes, replace=False)
    i, j = np.divmod(cells, n)
    G[i, j, 2] += 0.5
    G[np.minimum(i + 1, n - 1), j, 2] += 0.5  # pairs: the second round's work
    return G, m


def _reference(g, m, noise, looseness=1.0):
    """grid_suspects' two rounds, each judged on the whole grid."""
    out = np.zeros(m.shape, bool)
    r = R._reach(g, m, noise)  # the tangents' reach, decided once for the grid
    for _ in range(2):
        live = m & ~out
        found = R._grid_round(g, live, noise, R.HAMPEL / looseness, R.FAR / looseness, r) & live
        if not (found & ~out).any():
            break
        out |= found
    return out


@pytest.mark.parametrize("spikes", [3, 40, 400])
@pytest.mark.parametrize("looseness", [1.0, 2.0])
def test_the_second_round_by_tiles_is_the_whole_grids(spikes, looseness):
    G, m = _spiky_grid(spikes=spikes)
    want = _reference(G, m, 0.01, looseness)
    assert want.any()
    assert np.array_equal(R.grid_suspects(G, m, 0.01, looseness), want)


def test_blocks_that_only_the_second_round_finds():
    # 2 x 3 blocks of spikes: the first round finds their ends, the second (judged by tiles) the rest; one
    # block at the grid's edge, one at a tile's corner, one beside the hole
    G, m = _spiky_grid(spikes=0)
    rng = np.random.default_rng(7)
    for i, j in ((0, 40), (31, 63), (60, 80), (100, 147)):
        G[i : i + 2, j : j + 3, 2] += 0.5 * (1 + rng.random((2, 3)))[: G.shape[0] - i, : G.shape[1] - j]
    first = R._grid_round(G, m, 0.01, R.HAMPEL, R.FAR, R._reach(G, m, 0.01)) & m
    want = _reference(G, m, 0.01)
    assert want.sum() > first.sum()  # the second round found more
    assert np.array_equal(R.grid_suspects(G, m, 0.01), want)


def _stack_median(g, m):
    """The per-coordinate median of each cell's measured lattice neighbours by np.nanmedian (independent of
    the sorting networks), NaN where it has none."""
    nu, nv = m.shape
    G = np.where(m[..., None], g, np.nan)
    P = np.pad(G, ((1, 1), (1, 1), (0, 0)), constant_values=np.nan)
    nb = np.stack([P[1 + a : 1 + a + nu, 1 + b : 1 + b + nv] for a in (-1, 0, 1) for b in (-1, 0, 1) if a or b])
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(nb, axis=0)


def _height_field(n, sigma, seed, steep=40.0):
    """z-noise on a fine lattice over a steep field: the noise estimate (the normal's part) is a fraction of
    the local noise, which the screen must still judge right."""
    x = np.linspace(0, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    rng = np.random.default_rng(seed)
    Z = 0.2 * np.sin(4 * np.pi * X) * np.cos(3 * np.pi * Y) + 0.05 * np.sin(steep * np.pi * X * Y)
    return np.dstack([X, Y, Z + sigma * rng.standard_normal(X.shape)]), rng


def test_the_screen_bounds_every_cells_distance_from_its_neighbours_median():
    rng = np.random.default_rng(4)
    g = rng.normal(size=(60, 70, 3)) * [1.0, 2.0, 0.5]
    m = rng.random((60, 70)) > 0.3
    g[~m] = np.nan  # never read
    D = R._screen(g, m)
    med = _stack_median(g, m)
    dist = np.linalg.norm(g - med, axis=-1)
    ok = m & np.isfinite(med).all(-1)
    assert ok.sum() > 2500
    assert np.all(dist[ok] <= D[ok] * (1 + 1e-12))
    # and it is the bound of the proof, the per-coordinate extreme differences
    i, j = 30, 40
    q = np.array([g[i + a, j + b] for a in (-1, 0, 1) for b in (-1, 0, 1) if (a or b) and m[i + a, j + b]])
    if m[i, j] and len(q):
        assert D[i, j] == pytest.approx(np.sqrt(np.sum(np.max(np.abs(g[i, j] - q), axis=0) ** 2)))


def _cases():
    # a scan: lattice spacing far above the noise (the screen clears nothing), a hole, spikes and pairs
    G, m = _spiky_grid(n=120, spikes=30, seed=8)
    G[..., :2] *= 20.0  # spacing 0.5 against noise 0.01
    yield "scan", G, m, 0.01
    # fine lattices under z-noise: the screen clears most cells; spikes, a block, a hole, a random mask
    for seed, n, steep in ((1, 160, 40.0), (2, 200, 0.0)):
        H, rng = _height_field(n, 0.01, seed, steep)
        cells = rng.choice(n * n, 25, replace=False)
        i, j = np.divmod(cells, n)
        H[i, j, 2] += rng.choice([-1, 1], cells.size) * rng.uniform(0.1, 0.5, cells.size)
        H[40:42, 60:63, 2] += 0.4
        mh = rng.random((n, n)) > 0.1
        mh[100:120, 30:50] = False
        yield f"height {seed}", H, mh, float(estimate_noise_grid(H, mh))


@pytest.mark.parametrize("looseness", [1.0, 2.0])
def test_screened_verdicts_are_the_whole_grids_on_scans_and_fine_lattices(looseness):
    cleared = []
    for name, G, m, noise in _cases():
        want = _reference(G, m, noise, looseness)
        got = R.grid_suspects(G, m, noise, looseness)
        assert want.any(), name
        assert np.array_equal(got, want), name
        bound = R._screen_bound(noise, R.HAMPEL / looseness, R.FAR / looseness)
        todo = m & (R._screen(G, m) > bound)
        cleared.append(1 - todo.sum() / m.sum())
    assert cleared[0] == 0.0  # the scan: every cell judged
    # the fine lattices: the bound alone clears a share of the cells on the steep one, most on the other
    if looseness == 1.0:
        assert min(cleared[1:]) > 0.2 and max(cleared[1:]) > 0.9


def test_the_second_stage_clears_only_cells_the_round_finds_innocent(monkeypatch):
    monkeypatch.setattr(R, "_REFINE", 1.0)  # the stage on every share of cells left
    for name, G, m, noise in _cases():
        r = R._reach(G, m, noise)
        todo = m & (R._screen(G, m) > R._screen_bound(noise, R.HAMPEL, R.FAR))
        kept = R._refine(G, m, noise, R.HAMPEL, R.FAR, r, todo)
        full = R._grid_round(G, m, noise, R.HAMPEL, R.FAR, r) & m
        assert not (full & ~kept).any(), name  # no suspect of the whole round was cleared
        if name != "scan":
            assert kept.sum() < 0.5 * todo.sum(), name


def test_windows_judge_as_the_whole_grid_with_a_small_block(monkeypatch):
    # windows of a few tiles (bands and runs split): the same verdicts as one window
    H, rng = _height_field(150, 0.01, 3)
    m = np.ones(H.shape[:2], bool)
    noise = float(estimate_noise_grid(H))
    r = R._reach(H, m, noise)
    todo = rng.random(m.shape) < 0.3
    whole = R._grid_round(H, m, noise, 1.5, 1.0, r) & todo  # low thresholds: many verdicts True
    monkeypatch.setattr(R, "_BLOCK", 3000)
    got = R._judge(H, m, noise, 1.5, 1.0, r, todo)
    assert whole.sum() > 50 and np.array_equal(got, whole)

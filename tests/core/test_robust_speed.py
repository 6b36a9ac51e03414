"""The fast paths of the robust first estimate (core/robust.py) against the plain computations they replace:
the sorting networks against every 0/1 input and against ``np.nanmedian``, and the second round judged by
tiles against that round judged on the whole grid."""

import itertools

import numpy as np
import pytest

from fairspline.core import robust as R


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

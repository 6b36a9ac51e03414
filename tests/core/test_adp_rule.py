# SPDX-License-Identifier: GPL-3.0-or-later
"""The ADP rule: the paper's (Fig. 2, §3) kept exact, and the robust rule that inserts points only where
data is lacking (issue 11 item 1; DESIGN.md conventions 2, 6, 8).

Expected counts come from the paper's rule written out independently (tests/core/reference_dense.py
and loops below), from where the test put its gaps, sparse rows and steps, and from simulations whose
false-alarm bounds are derived from the rule's design rate ``ALPHA``; never from a run of the library.
"""

import warnings

import numpy as np
import pytest
import reference_dense as R

from fairspline.core import parameterize as P
from fairspline.core.errors import FairsplineError


def arc(n, sigma, gap_at=None, gap=1, dim=2, seed=0):
    """n points at unit spacing on a half circle (a helix in 3-D), interval ``gap_at`` ``gap`` spacings
    long, plus isotropic Gaussian noise of ``sigma`` spacings per coordinate."""
    s = np.arange(n, dtype=float)
    if gap_at is not None:
        s[gap_at + 1 :] += gap - 1
    radius = (n - 1) / np.pi
    pts = np.c_[radius * np.cos(s / radius), radius * np.sin(s / radius)]
    if dim == 3:
        pts = np.c_[pts * 0.95, 0.3 * s]
    return pts + np.random.default_rng(seed).normal(scale=sigma, size=pts.shape)


def inserted_at(counts):
    return set(np.flatnonzero(np.asarray(counts) > 1).tolist())


def by_hand_grid(grid, mask, method, axis):
    """The paper's §3 rule as loops: each isoparametric curve's own average over its valid intervals,
    n_ij = max(1, floor(d/avg + 1/2)), then the max (paper) and the lower median (robust's count)."""
    g = np.moveaxis(np.asarray(grid, float), axis, 0)
    m = np.ones(g.shape[:2], bool) if mask is None else np.moveaxis(np.asarray(mask, bool), axis, 0)
    n, c = g.shape[:2]
    counts = [[] for _ in range(n - 1)]
    for j in range(c):
        d = {i: float(np.linalg.norm(g[i + 1, j] - g[i, j])) for i in range(n - 1) if m[i, j] and m[i + 1, j]}
        if method == "centripetal":
            d = {i: v**0.5 for i, v in d.items()}
        if not d:
            continue
        avg = sum(d.values()) / len(d)
        for i, v in d.items():
            counts[i].append(max(1, int(np.floor(v / avg + 0.5))) if avg > 0 else 1)
    top = [max(k) if k else 1 for k in counts]
    low_median = [sorted(k)[(len(k) - 1) // 2] if k else 1 for k in counts]
    return np.array(top), np.array(low_median)


def sheet(nu=60, nv=80, xs=None, ys=None, sigma=0.0, seed=0):
    """A gently curved sheet on a unit lattice (rows at ``xs``, columns at ``ys``) plus noise."""
    x = np.arange(nu, dtype=float) if xs is None else np.asarray(xs, float)
    y = np.arange(nv, dtype=float) if ys is None else np.asarray(ys, float)
    X, Y = np.meshgrid(x, y, indexing="ij")
    G = np.dstack([X, Y, 3 * np.sin(X / 15) * np.cos(Y / 20)])
    return G + np.random.default_rng(seed).normal(scale=sigma, size=G.shape)


def spaced(n, wide):
    """n coordinates at unit spacing, interval i widened to wide[i] spacings."""
    step = np.ones(n - 1)
    for i, w in wide.items():
        step[i] = w
    return np.r_[0.0, np.cumsum(step)]


# --------------------------------------------------------------------------------------------
# The paper's tables and the paper's rule, exact under both rules
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rule", P.RULES)
@pytest.mark.parametrize("method", ["chord", "centripetal"])
def test_paper_tables_exact_under_both_rules(rule, method):
    assert list(P.adp_counts(R.TABLE1, method, rule=rule)) == list(R.adp_counts(R.TABLE1, method))
    assert list(P.adp_counts(R.TABLE2, method, rule=rule)) == list(R.adp_counts(R.TABLE2, method))
    # the figures the paper shows: Table 1 one point in intervals 1 and 4, Table 2 three in interval 4
    if method == "chord":
        assert list(P.adp_counts(R.TABLE1, rule=rule)) == [1, 2, 1, 1, 2, 1, 1, 1]
        assert list(P.adp_counts(R.TABLE2, rule=rule)) == [1, 1, 1, 1, 4, 1, 1, 1, 1]


@pytest.mark.parametrize("seed", range(12))
def test_paper_rule_is_the_literal_rule_on_any_curve(seed):
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.exponential(size=(int(rng.integers(3, 60)), int(rng.integers(1, 4)))), axis=0)
    for method in ("chord", "centripetal"):
        np.testing.assert_array_equal(P.adp_counts(pts, method, rule="paper"), R.adp_counts(pts, method))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("masked", [False, True])
def test_grid_paper_rule_is_the_max_over_isoparametric_curves(seed, masked):
    rng = np.random.default_rng(seed)
    nu, nv = int(rng.integers(3, 30)), int(rng.integers(2, 25))
    G = np.cumsum(rng.exponential(size=(nu, nv, 3)), axis=0) + np.cumsum(rng.exponential(size=(nu, nv, 3)), axis=1)
    mask = rng.random((nu, nv)) > 0.25 if masked else None
    if masked:
        G[~mask] = np.nan  # masked cells are never read
    for method in ("chord", "centripetal"):
        for axis in (0, 1):
            top, _ = by_hand_grid(G, mask, method, axis)
            np.testing.assert_array_equal(P.grid_adp_counts(G, mask, method, axis, rule="paper"), top)
    if not masked:
        nsu, nsv = R.grid_adp_counts(G)  # the dense reference's own max rule
        np.testing.assert_array_equal(P.grid_adp_counts(G, None, "chord", 0, rule="paper"), nsu)
        np.testing.assert_array_equal(P.grid_adp_counts(G, None, "chord", 1, rule="paper"), nsv)


@pytest.mark.parametrize("seed", range(10))
def test_robust_never_inserts_more_than_the_paper(seed):
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.exponential(size=(200, 2)) ** 2, axis=0)
    assert np.all(P.adp_counts(pts) <= P.adp_counts(pts, rule="paper"))
    G = sheet(40, 50, sigma=0.4, seed=seed)
    G[rng.integers(0, 40, 30), rng.integers(0, 50, 30), 2] += 20.0  # spikes
    mask = rng.random((40, 50)) > 0.1
    for axis in (0, 1):
        assert np.all(
            P.grid_adp_counts(G, mask, "chord", axis) <= P.grid_adp_counts(G, mask, "chord", axis, rule="paper")
        )


def test_uniform_inserts_nothing_under_both_rules():
    G = sheet(30, 20, xs=spaced(30, {10: 5.0}))
    for rule in P.RULES:
        np.testing.assert_array_equal(P.adp_counts(R.TABLE2, "uniform", rule=rule), np.ones(9))
        np.testing.assert_array_equal(P.grid_adp_counts(G, None, "uniform", 0, rule=rule), np.ones(29))
        np.testing.assert_array_equal(P.grid_adp_counts(G, None, "uniform", 1, rule=rule), np.ones(19))
        assert P.grid_adp_counts(G, None, "uniform", 0, rule=rule).dtype == np.int64


def test_bad_arguments_raise_fairspline_error():
    with pytest.raises(FairsplineError, match="ADP rule"):
        P.adp_counts(R.TABLE1, rule="max")
    with pytest.raises(FairsplineError, match="parameterization"):
        P.adp_counts(R.TABLE1, "arc")
    G = sheet(6, 5)
    with pytest.raises(FairsplineError, match="ADP rule"):
        P.grid_adp_counts(G, rule="Paper")
    with pytest.raises(FairsplineError, match="axis"):
        P.grid_adp_counts(G, axis=2)
    with pytest.raises(FairsplineError, match="mask has shape"):
        P.grid_adp_counts(G, np.ones((5, 6), bool))


# --------------------------------------------------------------------------------------------
# Curves: noise is not a gap, a gap is
# --------------------------------------------------------------------------------------------
# (noise sigma in spacings, gap length in spacings): the smallest gaps found in >= 95% of 40 seeds,
# from the rule's design (detection needs the gap's excess to clear ~5 robust SDs of the chords)
FOUND = [(0.0, 2), (0.0, 3), (0.1, 3), (0.25, 4), (0.5, 6), (0.5, 10), (1.0, 8), (1.0, 12)]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("sigma,gap", FOUND)
def test_arc_with_one_gap_inserts_only_inside_the_gap(sigma, gap, dim):
    """An interval ``gap`` spacings long in a 161-point arc with noise (gap near the start, in the
    middle, near the end): points go into the gap, and (almost) never elsewhere.

    Two things can put points elsewhere, both bounded by the design: a false gap of the noise, which
    the rule makes with probability ~ALPHA per test per curve (two tests; measured 0-4% of arcs at
    sigma = spacing), so at most 1 arc of 40 (sigma <= 0.25) or 3 (up to the spacing); and, once the
    noise is half the spacing or more, a point beside the gap displaced into it by 2.5 sigma, which
    splits the gap so that the data no longer says which of two intervals it is (measured 0.7% of
    arcs at sigma = spacing, gap 8): at most 1 arc of 40 placed one interval off, none below."""
    hits = elsewhere = beside = 0
    for seed in range(40):
        at = (5, 80, 150)[seed % 3]
        pts = arc(161, sigma, at, gap, dim, seed)
        counts = P.adp_counts(pts)
        where = inserted_at(counts)
        hits += at in where
        beside += bool(where & {at - 1, at + 1})
        elsewhere += bool(where - {at - 1, at, at + 1})
        if at in where:  # the gap's count is the paper's, round(chord / mean chord)
            chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            assert counts[at] == max(1, int(np.floor(chord[at] / chord.mean() + 0.5)))
    assert hits >= 38
    assert elsewhere <= (1 if sigma <= 0.25 else 3)
    assert beside <= (0 if sigma <= 0.25 else 1)


def test_noise_free_arc_with_gaps_matches_the_paper():
    # no noise: every interval the paper fills is a gap (two gaps of 3 and 7 spacings)
    s = spaced(120, {30: 3.0, 90: 7.0})
    pts = np.c_[s, np.sin(s / 9)]
    robust, paper = P.adp_counts(pts), P.adp_counts(pts, rule="paper")
    np.testing.assert_array_equal(robust, paper)
    assert inserted_at(paper) == {30, 90}


@pytest.mark.parametrize("dim", [2, 3])
def test_gap_free_arc_with_noise_equal_to_the_spacing_inserts_almost_nothing(dim):
    """160 points, noise SD = spacing in every coordinate, no gap: the paper's rule inserts ~27 points
    per arc (noise makes chords 1.5x their mean everywhere).  "Almost nothing": a false gap needs a
    chord (or a smoothed chord) beyond the ~1%-per-curve outlier threshold, so about 2% of such arcs
    get one false gap of 2-3 points: at most 10 of 200 arcs, and 0.15 points per arc on average."""
    robust = [int((P.adp_counts(arc(160, 1.0, dim=dim, seed=s)) - 1).sum()) for s in range(200)]
    paper = [int((P.adp_counts(arc(160, 1.0, dim=dim, seed=s), rule="paper") - 1).sum()) for s in range(200)]
    assert np.mean(paper) > 15
    assert sum(r > 0 for r in robust) <= 10
    assert np.mean(robust) <= 0.15


def test_long_noisy_arc_threshold_grows_with_the_curve():
    # the outlier threshold is set per curve, so 2000 noisy points are no likelier to get a false gap
    robust = [int((P.adp_counts(arc(2000, 1.0, seed=s)) - 1).sum()) for s in range(30)]
    assert sum(r > 0 for r in robust) <= 2


def test_gradual_change_of_spacing_is_not_a_gap_but_a_gap_on_it_is():
    # spacing growing steadily from 0 to ~1 (a profile turning away from the scanner): the paper fills
    # the sparse end, the robust rule sees no outlier; a 5-unit gap on top of it is found
    s = np.linspace(0, 1, 200) ** 2 * 100
    pts = np.c_[s, np.sin(s / 10)]
    assert len(inserted_at(P.adp_counts(pts, rule="paper"))) > 20
    assert inserted_at(P.adp_counts(pts)) == set()
    s[120:] += 5.0
    pts = np.c_[s, np.sin(s / 10)]
    assert inserted_at(P.adp_counts(pts)) == {119}


@pytest.mark.parametrize("factor", [1e-3, 7.3, 1e4])
def test_scaling_the_points_changes_nothing(factor):
    for seed in range(5):
        for pts in (arc(161, 0.5, 80, 6, 2, seed), arc(160, 1.0, seed=seed), R.TABLE1, R.TABLE2):
            for rule in P.RULES:
                for method in ("chord", "centripetal"):
                    np.testing.assert_array_equal(
                        P.adp_counts(pts * factor, method, rule=rule), P.adp_counts(pts, method, rule=rule)
                    )
    G = sheet(60, 50, xs=spaced(60, {20: 3.0}), sigma=0.3)
    for rule in P.RULES:
        for axis in (0, 1):
            np.testing.assert_array_equal(
                P.grid_adp_counts(G * factor, None, "chord", axis, rule=rule),
                P.grid_adp_counts(G, None, "chord", axis, rule=rule),
            )


def test_outlier_threshold_calibration():
    """The threshold: n chi(df) samples (chords that are pure noise), standardised by their own median
    and MAD, exceed it in about ALPHA of the draws (at most 2 ALPHA for n >= 40; the 1 + 1/sqrt(n)
    factor covers the sampling error of the median and MAD).  The chi median and MAD behind it are
    checked against scipy.stats.chi."""
    from scipy import stats
    from scipy.optimize import brentq

    for df in (1, 2, 3):
        med, s = P._chi_standardisation(df)
        d = stats.chi(df)
        mad = brentq(lambda t, d=d: d.cdf(d.median() + t) - d.cdf(d.median() - t) - 0.5, 1e-6, 5)
        assert med == pytest.approx(d.median(), rel=1e-12)
        assert s == pytest.approx(1.482602218505602 * mad, rel=1e-9)
    rng = np.random.default_rng(11)
    for df in (2, 3):
        for n in (40, 160, 1000):
            x = np.sqrt((rng.standard_normal((2000, n, df)) ** 2).sum(axis=2))
            med = np.median(x, axis=1, keepdims=True)
            z = ((x - med) / (1.482602218505602 * np.median(np.abs(x - med), axis=1, keepdims=True))).max(axis=1)
            assert np.mean(z > P._threshold(n, df)) <= 2 * P.ALPHA, (df, n)


# --------------------------------------------------------------------------------------------
# Grids: rows only where the grid really has sparse rows
# --------------------------------------------------------------------------------------------
def test_paper_gapped_grid_same_under_both_rules():
    x = np.array([0.0, 1.0, 2.0, 3.0, 7.0, 8.0, 9.0])  # test_surface_dense.gapped_grid
    y = np.array([0.0, 1.0, 2.0, 5.0, 6.0, 7.0])
    X, Y = np.meshgrid(x, y, indexing="ij")
    G = np.dstack([X, Y, 0.4 * np.sin(0.7 * X) * np.cos(0.5 * Y) + 0.05 * X * Y])
    for rule in P.RULES:
        assert list(P.grid_adp_counts(G, None, "chord", 0, rule=rule)) == [1, 1, 1, 3, 1, 1]
        assert list(P.grid_adp_counts(G, None, "chord", 1, rule=rule)) == [1, 1, 2, 1, 1]


@pytest.mark.parametrize("sigma", [0.0, 0.1, 0.3, 0.5])
def test_sparse_rows_get_rows_there_and_only_there(sigma):
    # rows 20-21 and 45-46 are 3 and 4 spacings apart, column 30-31 is 3 apart; the rest is a unit lattice
    xs, ys = spaced(60, {20: 3.0, 45: 4.0}), spaced(80, {30: 3.0})
    for seed in range(3):
        G = sheet(xs=xs, ys=ys, sigma=sigma, seed=seed)
        ru, rv = (P.grid_adp_counts(G, None, "chord", axis) for axis in (0, 1))
        assert inserted_at(ru) == {20, 45} and inserted_at(rv) == {30}
        for axis, r in ((0, ru), (1, rv)):
            top, low_median = by_hand_grid(G, None, "chord", axis)
            sparse = sorted(inserted_at(r))
            np.testing.assert_array_equal(r[sparse], low_median[sparse])  # the curves' typical count
            if sigma == 0:
                np.testing.assert_array_equal(r, top)  # = the paper's on clean data
            elif sigma >= 0.3:
                assert len(inserted_at(top)) > 20  # the paper reads noise as gaps


@pytest.mark.parametrize("sigma", [0.3, 1.0])
def test_noisy_grid_gets_no_rows(sigma):
    for seed in range(3):
        G = sheet(sigma=sigma, seed=seed)
        for axis in (0, 1):
            assert inserted_at(P.grid_adp_counts(G, None, "chord", axis)) == set()
            assert len(inserted_at(P.grid_adp_counts(G, None, "chord", axis, rule="paper"))) > 20


@pytest.mark.parametrize("height", [3.0, 10.0, 50.0])
@pytest.mark.parametrize("sigma", [0.0, 0.3])
def test_depth_step_across_the_whole_grid_gets_no_rows(height, sigma):
    """A step in z between rows 29 and 30 over every column (and one between columns 39 and 40 over
    every row): every isoparametric curve has a long chord there, so the paper's max inserts, and so
    would a median or a quorum over the curves; measured in the tangent plane it is a depth jump."""
    G = sheet(sigma=sigma)
    G[30:, :, 2] += height
    G[:, 40:, 2] += height
    assert inserted_at(P.grid_adp_counts(G, None, "chord", 0, rule="paper")) >= {29}
    for axis in (0, 1):
        assert inserted_at(P.grid_adp_counts(G, None, "chord", axis)) == set()


def test_depth_jumps_and_silhouettes_on_some_curves_get_no_rows_but_sparse_rows_still_do():
    G = sheet(xs=spaced(60, {12: 4.0}), sigma=0.1)
    G[30:, :32, 2] += 15.0  # a step under 40% of the columns
    G[40:44, 50:60, 2] -= 25.0  # a pit: two depth jumps on ten columns
    ru = P.grid_adp_counts(G, None, "chord", 0)
    assert inserted_at(ru) == {12}
    assert {29, 39, 43} <= inserted_at(P.grid_adp_counts(G, None, "chord", 0, rule="paper"))


def test_masked_cells_are_never_read_and_holes_do_not_hide_sparse_rows():
    G = sheet(xs=spaced(60, {20: 3.0, 45: 4.0}), ys=spaced(80, {30: 3.0}), sigma=0.2)
    I, J = np.meshgrid(np.arange(60), np.arange(80), indexing="ij")
    mask = ((I - 25) ** 2 + (J - 40) ** 2 > 64) & ((I - 50) ** 2 + (J - 15) ** 2 > 25)
    G[~mask] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ru, rv = (P.grid_adp_counts(G, mask, "chord", axis) for axis in (0, 1))
        for axis in (0, 1):
            np.testing.assert_array_equal(
                P.grid_adp_counts(G, mask, "chord", axis, rule="paper"), by_hand_grid(G, mask, "chord", axis)[0]
            )
    assert inserted_at(ru) == {20, 45} and inserted_at(rv) == {30}


def test_face000_rows_and_columns(face000_path, capsys):
    """pymeshlab's face000 is a camera lattice (regular angular steps): the paper's rule inserts rows
    and columns all over it from noise and depth jumps.  The robust rule inserts only where most
    measured curves see the interval far beyond their own typical one: checked here with plain chords,
    each over its curve's median, whose median over the curves must exceed EXCESS (these are the
    outermost lines and the bands where the head turns away from the scanner)."""
    from fairspline.io import read_scan
    from fairspline.scan import grid_from_scan

    sg = grid_from_scan(read_scan(face000_path))
    g, m = sg.grid, sg.mask
    figures = {}
    for axis in (0, 1):
        paper = P.grid_adp_counts(g, m, "chord", axis, rule="paper")
        robust = P.grid_adp_counts(g, m, "chord", axis)
        figures[axis] = (int((paper - 1).sum()), int((robust - 1).sum()))
        assert np.all(robust <= paper)
        assert (robust - 1).sum() <= 0.1 * (paper - 1).sum()
        gg, mm = np.moveaxis(g, axis, 0), np.moveaxis(m, axis, 0)
        for i in inserted_at(robust):
            ratios = []
            for j in np.flatnonzero(mm[i] & mm[i + 1]):
                col = [
                    np.linalg.norm(gg[k + 1, j] - gg[k, j]) for k in range(gg.shape[0] - 1) if mm[k, j] and mm[k + 1, j]
                ]
                ratios.append(np.linalg.norm(gg[i + 1, j] - gg[i, j]) / np.median(col))
            assert np.median(ratios) >= P.EXCESS, (axis, i)
    with capsys.disabled():
        print(
            f"\n  face000 {g.shape[0]} x {g.shape[1]}: rows inserted paper {figures[0][0]}, robust "
            f"{figures[0][1]}; columns paper {figures[1][0]}, robust {figures[1][1]}"
        )

# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 6: bad input gets a clear error (API and pipeline level), never a raw exception or a NaN.

Every error a user can cause is a FairsplineError (a ValueError) whose message says what is wrong,
where and what to do; inputs that can be repaired (repeated points) give a FairsplineWarning and a
finite result; degenerate inputs (zero-area sheets, masks with empty rows) give a finite valid
result or a clear error.  Property tests at the end: random grids, masks and parameters give a
finite fit that honours the contract, or a FairsplineError — nothing else.
"""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fairspline as fs
from fairspline import FairsplineError, FairsplineWarning
from fairspline.app import pipeline
from fairspline.core.tessellate import tessellate

P = np.array([[0.0, 0], [1, 1], [2, 0], [3, 1], [4, 0], [5, 1]])


def _grid(nu=6, nv=7):
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1.2, nv), indexing="ij")
    return np.stack([u, v, np.sin(2 * u + v)], -1)


G = _grid()


def _finite_fit(fit):
    assert isinstance(fit, (fs.CurveFit, fs.SurfaceFit))
    c = fit.curve.coefficients if isinstance(fit, fs.CurveFit) else fit.surface.coefficients
    assert np.all(np.isfinite(c)) and np.isfinite(fit.rms_error) and np.isfinite(fit.energy)
    return fit


def _clear(excinfo, *words):
    """The message is one non-empty line of substance naming the words (what / where / what to do)."""
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, ValueError) and len(msg) > 20 and "\n" not in msg, msg
    for w in words:
        assert w.lower() in msg.lower(), (w, msg)
    return msg


# ----------------------------------------------------------------------------- curves

CURVE_ERRORS = [
    ("nan point", lambda: fs.interpolate_curve([[0, 0], [np.nan, 1], [2, 2]]), ["point 1", "finite"]),
    ("inf point", lambda: fs.approximate_curve(np.r_[P[:2], [[np.inf, 0]], P[2:]], segments=1), ["point 2"]),
    ("one point", lambda: fs.interpolate_curve([[1.0, 2.0]]), ["at least 2"]),
    ("no points", lambda: fs.interpolate_curve(np.zeros((0, 3))), ["empty"]),
    ("too few for degree", lambda: fs.approximate_curve(P[:3], segments=1), ["at least 4"]),
    ("too few for degree 5", lambda: fs.approximate_curve(P[:5], segments=1, degree=5), ["at least 6"]),
    ("all equal", lambda: fs.interpolate_curve([[1.0, 1.0]] * 5), ["coincide"]),
    ("tolerance 0", lambda: fs.approximate_curve(P, tolerance=0), ["tolerance", "> 0"]),
    ("tolerance negative", lambda: fs.approximate_curve(P, tolerance=-1), ["tolerance", "> 0"]),
    ("tolerance nan", lambda: fs.approximate_curve(P, tolerance=float("nan")), ["tolerance"]),
    ("tolerance text", lambda: fs.approximate_curve(P, tolerance="small"), ["tolerance"]),
    (
        "tolerance unreachable",
        lambda: fs.approximate_curve(P + np.random.default_rng(1).random(P.shape), tolerance=1e-30),
        ["cannot be reached", "larger tolerance"],
    ),
    ("alpha=beta=0", lambda: fs.interpolate_curve(P, alpha=0, beta=0), ["alpha", "beta", "give alpha > 0"]),
    ("negative alpha", lambda: fs.interpolate_curve(P, alpha=-1), ["alpha", ">= 0"]),
    ("negative beta", lambda: fs.approximate_curve(P, beta=-0.5, segments=1), ["beta", ">= 0"]),
    ("alpha text", lambda: fs.interpolate_curve(P, alpha="x"), ["alpha", "numbers"]),
    ("alpha None", lambda: fs.interpolate_curve(P, alpha=None), ["alpha"]),
    ("too many segments", lambda: fs.approximate_curve(P, segments=100), ["segments=100", "1 to"]),
    ("zero segments", lambda: fs.approximate_curve(P, segments=0), ["segments=0"]),
    ("fractional segments", lambda: fs.approximate_curve(P, segments=1.5), ["segments=1.5"]),
    ("text segments", lambda: fs.approximate_curve(P, segments="two"), ["segments='two'"]),
    ("segments and tolerance", lambda: fs.approximate_curve(P, segments=1, tolerance=1), ["exactly one"]),
    ("unknown parameterization", lambda: fs.interpolate_curve(P, parameterization="arc"), ["arc", "chord"]),
    ("bad degree", lambda: fs.interpolate_curve(P, degree=7), ["degree", "2 to 5"]),
    ("strings", lambda: fs.interpolate_curve([["a", "b"], ["c", "d"]]), ["numbers"]),
    ("ragged", lambda: fs.interpolate_curve([[0, 0], [1]]), ["(m, dim)"]),
    ("3-d array", lambda: fs.interpolate_curve(np.zeros((2, 2, 2))), ["shape"]),
    ("overflowing coordinates", lambda: fs.interpolate_curve([[0, 0], [1e300, 1e300], [2e300, 0]]), ["rescale"]),
]


@pytest.mark.parametrize("fn", ["interpolate", "approximate"])
def test_repeated_consecutive_points_are_dropped_with_a_warning(fn):
    pts = np.array([[0, 0], [0, 0], [1, 1], [1, 1], [1, 1], [2, 0], [3, 1], [4, 0], [4, 0.0]])
    with pytest.warns(FairsplineWarning, match="repeated"):
        if fn == "interpolate":
            fit = fs.interpolate_curve(pts)
        else:
            fit = fs.approximate_curve(pts, tolerance=0.05)
    _finite_fit(fit)
    assert fit.parameters.shape == (len(pts),) and np.all(np.isfinite(fit.parameters))
    assert np.all(np.isfinite(fit.curve(np.linspace(*fit.curve.domain, 50))))
    if fn == "interpolate":  # still passes through every point, twins included
        np.testing.assert_allclose(fit.curve(fit.parameters), pts, atol=1e-9)


def test_collinear_curve_is_finite():
    fit = _finite_fit(fs.interpolate_curve([[0, 0, 0], [1, 1, 1], [3, 3, 3], [4, 4, 4]]))
    np.testing.assert_allclose(fit.curve(fit.parameters), [[0, 0, 0], [1, 1, 1], [3, 3, 3], [4, 4, 4]], atol=1e-9)


# ----------------------------------------------------------------------------- surfaces

_mask_rows = np.ones((6, 7), bool)
_mask_rows[2:4] = False
GN = G.copy()
GN[2, 3] = np.nan
GI = G.copy()
GI[4, 1, 2] = -np.inf

SURFACE_ERRORS = [
    ("nan cell", lambda: fs.interpolate_surface(GN), ["cell (2, 3)", "mask false"]),
    ("inf cell", lambda: fs.approximate_surface(GI, tolerance=0.1), ["cell (4, 1)"]),
    ("one row", lambda: fs.interpolate_surface(G[:1]), ["at least 2"]),
    ("too few for degree", lambda: fs.approximate_surface(G[:3, :3], segments=1), ["at least 4"]),
    ("2-d grid", lambda: fs.interpolate_surface(np.zeros((5, 5))), ["(nu, nv, dim)"]),
    ("mask wrong shape", lambda: fs.interpolate_surface(G, mask=np.ones((5, 5), bool)), ["mask", "6 x 7"]),
    ("mask transposed", lambda: fs.interpolate_surface(G, mask=np.ones((7, 6), bool)), ["mask", "(7, 6)"]),
    ("all-missing mask", lambda: fs.interpolate_surface(G, mask=np.zeros((6, 7), bool)), ["no cell"]),
    ("tolerance 0", lambda: fs.approximate_surface(G, tolerance=0), ["tolerance", "> 0"]),
    ("tolerance negative", lambda: fs.approximate_surface(G, tolerance=-1), ["tolerance"]),
    (
        "tolerance unreachable",
        lambda: fs.approximate_surface(G + 0.01 * np.random.default_rng(0).random(G.shape), tolerance=1e-30),
        ["cannot be reached"],
    ),
    ("alpha=beta=0", lambda: fs.interpolate_surface(G, alpha=0, beta=0), ["alpha = beta = 0"]),
    ("alpha=beta=0 along v", lambda: fs.interpolate_surface(G, alpha=(1, 0), beta=(1, 0)), ["along v"]),
    ("negative weight", lambda: fs.approximate_surface(G, alpha=-1, segments=1), [">= 0"]),
    ("weight triple", lambda: fs.interpolate_surface(G, alpha=(1, 2, 3)), ["(u, v) pair"]),
    ("weight text", lambda: fs.interpolate_surface(G, beta="stiff"), ["beta"]),
    ("too many segments", lambda: fs.approximate_surface(G, segments=100), ["segments=100", "1 to 3"]),
    ("segments triple", lambda: fs.approximate_surface(G, segments=(1, 2, 3)), ["segments"]),
    ("text segments", lambda: fs.approximate_surface(G, segments="a"), ["segments"]),
    ("unknown energy", lambda: fs.interpolate_surface(G, energy="elastic"), ["energy", "thin-plate"]),
    ("unknown parameterization", lambda: fs.interpolate_surface(G, parameterization="arc"), ["chord"]),
    ("degree out of range", lambda: fs.interpolate_surface(G, degree=(3, 9)), ["degree"]),
    ("fractional degree", lambda: fs.interpolate_surface(G, degree=3.5), ["degree"]),
    ("degree triple", lambda: fs.interpolate_surface(G, degree=(3, 3, 3)), ["degree"]),
    ("overflowing coordinates", lambda: fs.interpolate_surface(G * 1e200), ["rescale"]),
]


ENGINE_ERRORS = [("curve: " + c[0],) + c[1:] for c in CURVE_ERRORS] + [
    ("surface: " + c[0],) + c[1:] for c in SURFACE_ERRORS
]


@pytest.mark.parametrize("case", ENGINE_ERRORS, ids=[c[0] for c in ENGINE_ERRORS])
def test_engine_bad_input_is_a_clear_error(case):
    _, call, words = case
    with pytest.raises(FairsplineError) as e:
        call()
    _clear(e, *words)


def _line_grid():  # a zero-area sheet: every grid point on one line
    u, v = np.meshgrid(np.arange(6.0), np.arange(7.0), indexing="ij")
    t = u + 0.5 * v
    return np.stack([t, 2 * t, -t], -1)


def _mask_one_row():
    m = np.zeros((6, 7), bool)
    m[2] = True
    return m


def _mask_one_cell():
    m = np.zeros((6, 7), bool)
    m[0, 0] = True
    return m


def _mask_empty_col():
    m = np.ones((6, 7), bool)
    m[:, 0] = False
    return m


DEGENERATE = [
    ("collinear grid", _line_grid(), None),
    ("collinear grid, holes", _line_grid(), np.random.default_rng(3).random((6, 7)) > 0.3),
    ("all points equal", np.ones((6, 7, 3)), None),
    ("repeated row", np.concatenate([G[:1], G[:-1]]), None),
    ("whole rows missing", G, _mask_rows),
    ("whole first column missing", G, _mask_empty_col()),
    ("only one row measured", G, _mask_one_row()),
    ("only one cell measured", G, _mask_one_cell()),
]


@pytest.mark.parametrize("mode", ["interpolate", "approximate"])
@pytest.mark.parametrize("case", DEGENERATE, ids=[c[0] for c in DEGENERATE])
def test_degenerate_grids_give_a_finite_fit_or_a_clear_error(case, mode):
    _, grid, mask = case
    try:
        if mode == "interpolate":
            fit = fs.interpolate_surface(grid, mask=mask)
        else:
            fit = fs.approximate_surface(grid, mask=mask, tolerance=0.05)
    except FairsplineError as e:
        assert len(str(e)) > 20
        return
    _finite_fit(fit)
    u, v = fit.parameters
    S = fit.surface(np.linspace(u[0], u[-1], 9), np.linspace(v[0], v[-1], 9))
    assert np.all(np.isfinite(S))
    m = np.ones(grid.shape[:2], bool) if mask is None else mask
    if mode == "interpolate":
        np.testing.assert_allclose(fit.surface(u, v)[m], grid[m], atol=1e-6)
    else:
        assert fit.rms_error <= 0.05


@pytest.mark.parametrize("resolution", [0, -1, float("nan"), float("inf"), 1e9])
def test_tessellation_resolution_zero_or_huge(resolution):
    fit = fs.interpolate_surface(G)
    with pytest.raises(FairsplineError) as e:
        tessellate(fit.surface, fit.parameters, np.ones((6, 7), bool), resolution)
    _clear(e, "resolution")


# ----------------------------------------------------------------------------- the filters (pipeline)


def _sheet_scan(n=2500, seed=0):
    xy = np.random.default_rng(seed).random((n, 2)) * 10
    return {"vertices": np.c_[xy, np.sin(xy[:, 0] / 3)], "faces": None}


SHEET = _sheet_scan()

FILTER_ERRORS = [
    ("grid", "nonsense", ["'grid'", "plane"]),
    ("parameterization", "arc", ["'parameterization'", "chord"]),
    ("energy", "elastic", ["'energy'", "thin-plate"]),
    ("curvature", "gauss", ["'curvature'", "gaussian"]),
    ("mode", "fit", ["'mode'"]),
    ("tolerance", -1, ["'tolerance'", "at least 0"]),
    ("tolerance", "small", ["'tolerance'", "a number"]),
    ("alpha", -1, ["'alpha'"]),
    ("beta", float("nan"), ["'beta'", "finite"]),
    ("resolution", 0, ["'resolution'", "at least"]),
    ("resolution", 1e9, ["'resolution'", "at most"]),
    ("segments_u", -3, ["'segments_u'"]),
    ("segments_u", 2.5, ["'segments_u'", "integer"]),
    ("degree", 9, ["'degree'"]),
    ("max_memory", -1, ["'max_memory'"]),
    ("adp", "maybe", ["'adp'", "true or false"]),
    ("no_such_parameter", 1, ["unknown parameter", "known:"]),
]


@pytest.mark.parametrize("case", FILTER_ERRORS, ids=[f"{c[0]}={c[1]!r}" for c in FILTER_ERRORS])
def test_surface_filter_parameters_are_checked(case):
    name, value, words = case
    with pytest.raises(FairsplineError) as e:
        pipeline.run_surface(SHEET, **{name: value})
    _clear(e, *words)


def test_alpha_beta_zero_in_the_filter():
    with pytest.raises(FairsplineError) as e:
        pipeline.run_surface(SHEET, grid="plane", alpha=0, beta=0)
    _clear(e, "alpha = beta = 0")


def test_more_segments_than_the_grid_determines():
    with pytest.raises(FairsplineError) as e:
        pipeline.run_surface(SHEET, grid="plane", segments_u=100000, segments_v=100000)
    msg = _clear(e, "segments", "determines at most", "give fewer")
    assert "MB" not in msg  # not mistaken for a memory problem


def test_memory_estimate_and_refusal():
    assert (
        pipeline.estimate_memory((100, 100), (50, 50), True, "approximate")
        > pipeline.estimate_memory((10, 10), (5, 5), True, "approximate")
        > 0
    )
    assert pipeline.estimate_memory((300, 400), (300, 400), True, "interpolate") > pipeline.estimate_memory(
        (300, 400), (30, 40), True, "approximate"
    )
    with pytest.raises(FairsplineError) as e:
        pipeline.run_surface(SHEET, grid="plane", max_memory=1e-4)
    msg = _clear(e, "MB", "max_memory", "cell_size", "fewer segments")
    assert "about 0 MB" not in msg  # a figure, not a rounded-away zero
    # a generous limit lets the same fit through
    out = pipeline.run_surface(SHEET, grid="plane", max_memory=100000)
    assert np.all(np.isfinite(out["layers"][0]["vertices"]))


def _closed_bunny():
    from fairspline import io
    from fairspline.io.sample_data import pymeshlab_sample

    try:
        return io.read_scan(pymeshlab_sample("bunny.obj"))
    except FairsplineError as e:
        pytest.skip(str(e))


def _two_sheets():
    xy = np.random.default_rng(1).random((3000, 2))
    return {"vertices": np.r_[np.c_[xy, np.zeros(3000)], np.c_[xy, np.full(3000, 0.3)]], "faces": None}


NOT_GRIDS = [
    ("closed mesh, auto", "bunny", "auto", ["grid=cylinder"]),
    ("closed mesh, plane", "bunny", "plane", ["grid=cylinder"]),
    ("closed mesh, camera", "bunny", "camera", ["not a range map", "grid=plane"]),
    ("closed mesh, order", "bunny", "order", ["width", "grid=plane"]),
    ("two sheets, auto", "two", "auto", ["two sheets", "grid=cylinder"]),
    ("two sheets, plane", "two", "plane", ["two sheets"]),
    ("no faces, camera", "sheet", "camera", ["no faces", "grid=plane"]),
    ("no faces, order", "sheet", "order", ["width", "grid=plane"]),
]


@pytest.mark.parametrize("filter_", ["surface", "grid"])
@pytest.mark.parametrize("case", NOT_GRIDS, ids=[c[0] for c in NOT_GRIDS])
def test_meshes_that_are_not_scan_grids(case, filter_):
    _, which, strategy, words = case
    scan = {"bunny": _closed_bunny, "two": _two_sheets, "sheet": lambda: SHEET}[which]()
    run = pipeline.run_surface if filter_ == "surface" else pipeline.run_grid
    with pytest.raises(FairsplineError) as e:
        run(scan, grid=strategy)
    _clear(e, *words)


SCAN_ERRORS = [
    ("nan vertices", {"vertices": np.r_[SHEET["vertices"][:-1], [[np.nan, 0, 0]]], "faces": None}, ["nan"]),
    ("inf vertices", {"vertices": np.r_[SHEET["vertices"][:-1], [[0, np.inf, 0]]], "faces": None}, ["infinite"]),
    ("one vertex", {"vertices": np.ones((1, 3)), "faces": None}, ["no extent"]),
    ("all vertices equal", {"vertices": np.ones((50, 3)), "faces": None}, ["no extent"]),
    ("vertices on a line", {"vertices": np.outer(np.linspace(0, 1, 300), [1, 2, 3]), "faces": None}, ["at least"]),
    ("no vertices", {"vertices": np.zeros((0, 3)), "faces": None}, ["no vertices"]),
    ("vertices (n, 2)", {"vertices": np.zeros((10, 2)), "faces": None}, ["(n, 3)"]),
    ("faces out of range", {"vertices": SHEET["vertices"], "faces": np.array([[0, 1, 10**6]])}, ["outside"]),
]


CURVE_FILTER = [
    ("one point", {"vertices": np.ones((1, 3)), "faces": None}, ["at least 2"]),
    ("nan point", {"vertices": np.array([[0, 0, 0], [np.nan, 0, 0], [1, 0, 0.0]]), "faces": None}, ["point 1"]),
    ("all equal", {"vertices": np.ones((6, 3)), "faces": None}, ["coincide"]),
]
BAD_SCANS = [("surface", pipeline.run_surface) + c for c in SCAN_ERRORS] + [
    ("curve", pipeline.run_curve) + c for c in CURVE_FILTER
]


@pytest.mark.parametrize("case", BAD_SCANS, ids=[f"{c[0]}: {c[2]}" for c in BAD_SCANS])
def test_bad_scans_in_the_filters(case):
    _, run, _, scan, words = case
    with pytest.raises(FairsplineError) as e:
        run(scan)
    _clear(e, *words)


def test_curve_filter_drops_repeated_points_with_a_warning():
    v = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [2, 1, 0], [2, 1, 0], [3, 0, 0.0]])
    with pytest.warns(FairsplineWarning):
        out = pipeline.run_curve({"vertices": v, "faces": None})
    assert np.all(np.isfinite(out["layers"][0]["vertices"]))


# ----------------------------------------------------------------------------- property tests

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)


@SETTINGS
@given(
    seed=st.integers(0, 10**6),
    nu=st.integers(1, 8),
    nv=st.integers(1, 8),
    missing=st.sampled_from([0.0, 0.2, 0.6, 1.0]),
    degenerate=st.sampled_from(["none", "line", "point", "dup"]),
    mode=st.sampled_from(["interpolate", "approximate"]),
    tol=st.sampled_from([-1.0, 0.0, 1e-12, 0.01, 0.3]),
    alpha=st.sampled_from([0.0, 0.01, 1.0, -1.0]),
    beta=st.sampled_from([0.0, 1.0]),
    energy=st.sampled_from(["paper", "thin-plate", "bogus"]),
    degree=st.sampled_from([2, 3, 5]),
    adp=st.booleans(),
)
def test_random_grids_fit_or_fail_cleanly(
    seed, nu, nv, missing, degenerate, mode, tol, alpha, beta, energy, degree, adp
):
    rng = np.random.default_rng(seed)
    grid = (
        rng.normal(size=(nu, nv, 3))
        + np.arange(nu)[:, None, None] * [1, 0, 0]
        + np.arange(nv)[None, :, None] * [0, 1, 0]
    )
    if degenerate == "line":
        t = rng.random((nu, nv, 1))
        grid = t * [1.0, -2.0, 0.5]
    elif degenerate == "point":
        grid = np.ones((nu, nv, 3))
    elif degenerate == "dup" and nu > 1:
        grid[1] = grid[0]
    mask = rng.random((nu, nv)) >= missing
    grid[~mask] = np.nan
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FairsplineWarning)
            if mode == "interpolate":
                fit = fs.interpolate_surface(
                    grid, mask=mask, alpha=alpha, beta=beta, energy=energy, degree=degree, adp=adp
                )
            else:
                fit = fs.approximate_surface(
                    grid, mask=mask, tolerance=tol, alpha=alpha, beta=beta, energy=energy, degree=degree, adp=adp
                )
    except FairsplineError as e:
        assert str(e)
        return
    _finite_fit(fit)
    u, v = fit.parameters
    if mode == "interpolate":
        np.testing.assert_allclose(fit.surface(u, v)[mask], grid[mask], atol=1e-6 * (1 + np.abs(grid[mask]).max()))
    else:
        assert fit.rms_error <= tol


@SETTINGS
@given(
    seed=st.integers(0, 10**6),
    m=st.integers(0, 12),
    dim=st.integers(1, 3),
    dups=st.integers(0, 3),
    mode=st.sampled_from(["interpolate", "approximate"]),
    tol=st.sampled_from([-1.0, 0.0, 1e-12, 0.05, 1.0]),
    segments=st.sampled_from([None, 0, 1, 3, 50]),
    alpha=st.sampled_from([0.0, 1.0, -1.0]),
    beta=st.sampled_from([0.0, 1.0]),
    param=st.sampled_from(["chord", "centripetal", "uniform", "arc"]),
    degree=st.sampled_from([2, 3, 5]),
    bad=st.sampled_from([None, np.nan, np.inf]),
)
def test_random_polylines_fit_or_fail_cleanly(seed, m, dim, dups, mode, tol, segments, alpha, beta, param, degree, bad):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(m, dim)).cumsum(axis=0)
    for _ in range(dups if m else 0):
        i = int(rng.integers(0, m))
        pts = np.insert(pts, i, pts[i], axis=0)
    if bad is not None and len(pts):
        pts[int(rng.integers(0, len(pts)))] = bad
    kw = dict(alpha=alpha, beta=beta, parameterization=param, degree=degree)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FairsplineWarning)
            if mode == "interpolate":
                fit = fs.interpolate_curve(pts, **kw)
            elif segments is not None:
                fit = fs.approximate_curve(pts, segments=segments, **kw)
            else:
                fit = fs.approximate_curve(pts, tolerance=tol, **kw)
    except FairsplineError as e:
        assert str(e)
        return
    _finite_fit(fit)
    if mode == "interpolate":
        np.testing.assert_allclose(fit.curve(fit.parameters), pts, atol=1e-6 * (1 + np.abs(pts).max()))
    elif segments is None:
        assert fit.rms_error <= tol


def _dem_scan(n=120, seed=1):
    """A real-file height field with a disc of nodata, read back as users' scans are."""
    x = np.linspace(0, 12, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    z = np.sin(X / 3) * np.cos(Y / 4) + 0.01 * np.random.default_rng(seed).standard_normal(X.shape)
    z[(X - 6) ** 2 + (Y - 5) ** 2 < 4] = -9999.0
    return z, x[1] - x[0]


def test_memory_limit_bounds_a_tolerance_search_instead_of_refusing(tmp_path):
    # a masked tolerance search was refused when its full-resolution worst case overran the limit (a
    # 1000 x 1000 DEM: "about 58,871 MB"), though it stops at a few segments; the limit now caps it
    from fairspline import io

    z, h = _dem_scan()
    path = tmp_path / "dem.npz"
    np.savez(path, z=z, spacing=(h, h), nodata=-9999.0)
    scan = io.read_scan(path)
    shape = z.shape
    limit = 40.0  # MB: under the estimate at full resolution, far over the search's answer
    assert pipeline.estimate_memory(shape, shape, True, "approximate") > limit * 2**20
    out = pipeline.run_surface(scan, max_memory=limit)
    segs = out["measures"]["segments"]
    assert pipeline.estimate_memory(shape, segs, True, "approximate") <= limit * 2**20
    assert out["measures"]["rms_error"] <= out["measures"]["tolerance"]
    # a limit that bounds the search below what the tolerance needs: a clear error naming the bound
    # (a coarse tessellation, which the limit bounds too: 14,400 samples at resolution 1 need ~9 MB)
    with pytest.raises(FairsplineError) as e:
        pipeline.run_surface(scan, max_memory=1.6, tolerance=1e-4, resolution=0.1)
    _clear(e, "max_segments", "larger tolerance")


def test_max_segments_bounds_the_search():
    z, h = _dem_scan(40)
    x = np.arange(40) * h
    X, Y = np.meshgrid(x, x, indexing="ij")
    G, mask = np.dstack([X, Y, z]), z > -9999.0
    rms66 = fs.approximate_surface(G, mask=mask, segments=6, adp=False).rms_error
    tight = 0.97 * rms66
    for smoothing in ("paper", "auto"):  # the least segments, and the segments resolving the data for lambda
        free = fs.approximate_surface(G, mask=mask, tolerance=tight, adp=False, smoothing=smoothing)
        assert not (free.segments[0] <= 6 and free.segments[1] <= 6)
        fit = fs.approximate_surface(
            G, mask=mask, tolerance=1.01 * rms66, adp=False, max_segments=(6, 6), smoothing=smoothing
        )
        assert fit.segments[0] <= 6 and fit.segments[1] <= 6 and fit.rms_error <= 1.01 * rms66
        with pytest.raises(FairsplineError) as e:
            fs.approximate_surface(G, mask=mask, tolerance=tight, adp=False, max_segments=(6, 6), smoothing=smoothing)
        _clear(e, "6 x 6", "max_segments", "larger tolerance")
    for bad in (0, 2.5, (3,), "many"):
        with pytest.raises(FairsplineError) as e:
            fs.approximate_surface(G, mask=mask, tolerance=0.05, max_segments=bad)
        _clear(e, "max_segments")

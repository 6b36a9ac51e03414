# SPDX-License-Identifier: GPL-3.0-or-later
"""max_memory bounds every mode of the surface filter, the tessellation included, and is checked
before the memory is taken.

The tessellation estimate is held against the peak tracemalloc measures (numpy reports its buffers to
it) while the real pipeline tessellates and colours face000.
"""

import tracemalloc

import numpy as np
import pytest

from fairspline import FairsplineError, io
from fairspline.app import memory, pipeline


@pytest.fixture(scope="module")
def face(face000_path):
    return io.read_scan(face000_path)


@pytest.mark.parametrize("resolution", [1.0, 2.0])
def test_tessellation_estimate_bounds_the_measured_peak(face, monkeypatch, resolution):
    real, seen = pipeline.tessellate, {}

    def spy(*args, **kwargs):  # the real tessellation; only the peak is reset when it starts
        tracemalloc.reset_peak()
        seen["before"] = tracemalloc.get_traced_memory()[0]
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "tessellate", spy)
    tracemalloc.start()
    try:
        out = pipeline.run_surface(face, tolerance=0.5, resolution=resolution)
        peak = tracemalloc.get_traced_memory()[1] - seen["before"]  # tessellation, curvature, colour
    finally:
        tracemalloc.stop()
    shape = out["measures"]["grid_shape"]
    need = memory.estimate_tessellation(shape, resolution)
    print(f"\n  resolution {resolution}: measured {peak / 2**20:.0f} MB, estimated {need / 2**20:.0f} MB")
    assert peak <= need <= 2 * peak  # an upper bound, and not a wild one


def test_resolution_16_is_refused_before_anything_large_is_allocated(face):
    tracemalloc.start()
    try:
        with pytest.raises(FairsplineError) as e:
            pipeline.run_surface(face, tolerance=0.5, resolution=16, max_memory=4000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    need = memory.estimate_tessellation((308, 425), 16)
    assert need > 4000 * 2**20
    assert peak < 0.01 * need  # the grid and its search, not the 33 million samples
    assert "resolution 16" in str(e.value) and "max_memory" in str(e.value)


def _sheet(n=2500, seed=0):
    xy = np.random.default_rng(seed).random((n, 2)) * 10
    return {"vertices": np.c_[xy, np.sin(xy[:, 0] / 3)], "faces": None}


MODES = [
    ("interpolate", dict(mode="interpolate"), "mode=approximate rather than interpolate"),
    ("approximate, given segments", dict(segments_u=8, segments_v=6), "fewer segments"),
    ("approximate, tolerance search", dict(tolerance=1e-6), "fewer segments"),
    ("tessellation", dict(segments_u=4, segments_v=4, resolution=16), "give resolution"),
]


@pytest.mark.parametrize("case", MODES, ids=[m[0] for m in MODES])
def test_max_memory_bounds_every_mode(case):
    _, params, advice = case
    scan = _sheet()
    sg_cells = pipeline.run_grid(scan, grid="plane")["measures"]["grid_shape"]
    limit = {"tessellation": 2 * memory.estimate_memory(sg_cells, (4, 4), True, "approximate") / 2**20}.get(
        case[0], 1e-4
    )
    with pytest.raises(FairsplineError) as e:
        pipeline.run_surface(scan, grid="plane", max_memory=limit, **params)
    msg = str(e.value)
    assert "MB" in msg and "(max_memory)" in msg and advice in msg, msg
    if params.get("mode") != "interpolate":
        assert "mode=approximate" not in msg  # an approximate run is not told to approximate
    out = pipeline.run_surface(scan, grid="plane", max_memory=100000, **dict(params, resolution=1.0))
    assert np.all(np.isfinite(out["layers"][0]["vertices"]))  # a generous limit lets it through

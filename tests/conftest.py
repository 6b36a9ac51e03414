# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the real range scan shipped with pymeshlab, pymeshlab's sample meshes, and the
generated sample scans (sample_scans/make_samples.py, written into a temporary folder)."""

import contextlib
import importlib.util
import os
import signal

import pytest

try:  # CI runs the same hypothesis examples every time, so a red run can be reproduced
    from hypothesis import settings as _hsettings

    _hsettings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
    if os.environ.get("CI"):
        _hsettings.load_profile("ci")
except ImportError:
    pass

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A shell starts a background job (`bash scripts/test &`, nohup, some CI runners) with SIGINT ignored, and
# every process it starts inherits that: the Ctrl-C tests would then test nothing a user meets.  Run as
# from a terminal, where Ctrl-C reaches the command (children get the default action back at exec).
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _pymeshlab_sample(*parts):
    pymeshlab = pytest.importorskip("pymeshlab")
    path = os.path.join(os.path.dirname(pymeshlab.__file__), "tests", "sample_meshes", *parts)
    if not os.path.isfile(path):
        pytest.skip(f"pymeshlab does not ship {'/'.join(parts)}")
    return path


@pytest.fixture(scope="session")
def face000_path():
    """pymeshlab's real range scan (a head on a ~308 x 449 camera lattice); skipped if absent."""
    return _pymeshlab_sample("rangemaps", "face000.ply")


@pytest.fixture(scope="session")
def bunny_path():
    return _pymeshlab_sample("bunny.obj")


@pytest.fixture(scope="session")
def fill_in_fresh_process():
    """``run(src, out, *args, timeout=120)``: ``fairspline fill src -o out *args`` by ``cli.main`` in a fresh
    interpreter; returns (its return code as printed, the scipy modules it loaded (at most 3), the
    CompletedProcess), for the tests that a fill's imports stay off scipy."""
    import subprocess
    import sys

    def run(src, out, *args, timeout=120):
        code = (
            "import sys\nfrom fairspline.doors import cli\n"
            f"rc = cli.main(['-q', 'fill', {str(src)!r}, '-o', {str(out)!r}, *{list(args)!r}])\n"
            "print(rc, sorted(m for m in sys.modules if m == 'scipy' or m.startswith('scipy.'))[:3])\n"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
        rc, _, mods = r.stdout.strip().partition(" ")
        return rc, mods, r

    return run


@pytest.fixture(scope="session")
def make_samples():
    """The sample generator module (sample_scans/make_samples.py)."""
    spec = importlib.util.spec_from_file_location("make_samples", os.path.join(ROOT, "sample_scans", "make_samples.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def samples(make_samples, tmp_path_factory):
    """All generated sample scans with their truth, written once per session."""
    return make_samples.make_all(str(tmp_path_factory.mktemp("samples")))


def _local_cluster(**kw):
    """A real Dask ``LocalCluster``: a scheduler and two single-threaded worker processes on 127.0.0.1 (their
    nannies restart a killed one), no dashboards; ``kw`` overrides these."""
    distributed = pytest.importorskip("distributed")
    args = dict(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
    )
    return distributed.LocalCluster(**{**args, **kw})


@pytest.fixture(scope="session")
def make_local_cluster():
    """:func:`_local_cluster`, for a module that needs a cluster of its own (workers it makes die)."""
    return _local_cluster


@pytest.fixture(scope="session")
def session_cluster():
    """The Dask cluster of :func:`dask_cluster`, for fixtures of a module's or the session's scope (which
    wait for its workers themselves: ``wait_for_workers(2)``)."""
    with _local_cluster(memory_limit="1GiB") as cluster:
        yield cluster
        with contextlib.suppress(Exception):  # a worker still restarting would make closing raise
            cluster.wait_for_workers(2, timeout=120)


@pytest.fixture
def dask_cluster(session_cluster):
    """One real Dask ``LocalCluster`` for the session: a scheduler and two single-threaded worker processes
    (nannies restart a killed one) on 127.0.0.1, each limited to 1 GiB.  Each test gets it with both
    workers up, whatever an earlier test killed."""
    session_cluster.wait_for_workers(2, timeout=120)
    return session_cluster


@pytest.fixture(scope="session")
def _client(session_cluster):
    import distributed

    with distributed.Client(session_cluster, set_as_default=False) as client:
        yield client


@pytest.fixture
def dask_client(dask_cluster, _client):
    """A ``distributed.Client`` of :func:`dask_cluster` in this process."""
    return _client

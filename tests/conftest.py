# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the real range scan shipped with pymeshlab, pymeshlab's sample meshes, and the
generated sample scans (sample_scans/make_samples.py, written into a temporary folder)."""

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

# SPDX-License-Identifier: GPL-3.0-or-later
"""Two runs writing the same output, and a full disk: what the user is told and what is left.

The race is real: two CLI processes.  To make the losing order certain rather than likely, the first
process is held (by a ``sitecustomize`` audit hook on its PYTHONPATH, nothing in fairspline) just
before it moves its finished file into place, while the second runs to the end; the first then finds
the name taken.  Without the hook, two runs started together must also end with exactly one winner.
The full disk is a real tmpfs of a few kilobytes (skipped where mounting is refused).
"""

import os
import subprocess
import sys
import time

import pytest

import fairspline
from fairspline import io

HOLDER = """# written by tests/doors/test_concurrent_outputs.py
import os, sys, time

_ready, _go = os.environ["HOLD_READY"], os.environ["HOLD_GO"]
_done = []


def _hold(event, args):
    # os.chmod of the finished temporary file comes just before the rename into place
    if not _done and event == "os.chmod" and os.path.basename(str(args[0])).startswith(".conc.ply.tmp."):
        _done.append(1)
        open(_ready, "w").close()
        t = time.monotonic()
        while not os.path.exists(_go) and time.monotonic() - t < 240:
            time.sleep(0.05)


sys.addaudithook(_hold)
"""


@pytest.fixture(scope="module")
def scan(make_samples, tmp_path_factory):
    return make_samples.make_sheet(str(tmp_path_factory.mktemp("conc_scan")), nu=24, nv=16)["ply"]


def cli(*args, env=None, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "fairspline.doors.cli", *map(str, args)],
        env=env or dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def finish(proc):
    out, err = proc.communicate(timeout=300)
    return proc.returncode, out, err


def test_the_second_writer_of_one_output_is_refused_and_the_first_file_kept(tmp_path, scan):
    holder = tmp_path / "site"
    holder.mkdir()
    (holder / "sitecustomize.py").write_text(HOLDER)
    ready, go = tmp_path / "ready", tmp_path / "go"
    out, rep = tmp_path / "conc.ply", tmp_path / "conc.json"
    env = dict(os.environ, PYTHONPATH=str(holder), HOLD_READY=str(ready), HOLD_GO=str(go))
    first = cli("surface", scan, "-o", out, "--report", rep, "--tolerance", "0.05", env=env)
    try:
        t = time.monotonic()
        while not ready.exists():  # the first run has checked the names, fitted and written its files
            assert first.poll() is None, first.communicate()
            assert time.monotonic() - t < 240
            time.sleep(0.05)
        assert not out.exists()
        code, _, err = finish(cli("surface", scan, "-o", out, "--report", rep, "--tolerance", "0.2"))
        assert code == 0, err
        second = out.read_bytes(), rep.read_bytes()
    finally:
        go.touch()
    code, stdout, err = finish(first)
    assert code == 2, err
    assert err.strip() == f"fairspline: error: {out}: already exists; pass --overwrite or choose another name"
    assert stdout == "" and "Traceback" not in err
    assert (out.read_bytes(), rep.read_bytes()) == second  # the second run's files, whole and together
    assert '"tolerance": 0.2' in rep.read_text()
    assert sorted(os.listdir(tmp_path)) == ["conc.json", "conc.ply", "go", "ready", "site"]  # no temporaries


def test_two_runs_started_together_leave_one_winner(tmp_path, scan):
    out = tmp_path / "conc.ply"
    runs = [cli("-q", "surface", scan, "-o", out, "--tolerance", tol) for tol in ("0.05", "0.2")]
    results = [finish(p) for p in runs]
    assert sorted(code for code, _, _ in results) == [0, 2], results
    (err,) = [err for code, _, err in results if code == 2]
    assert "already exists; pass --overwrite" in err
    assert len(io.read_scan(out)["vertices"]) > 0
    assert os.listdir(tmp_path) == ["conc.ply"]


def test_overwrite_still_replaces(tmp_path, scan):
    out = tmp_path / "x.ply"
    assert finish(cli("-q", "surface", scan, "-o", out, "--tolerance", "0.2"))[0] == 0
    before = out.read_bytes()
    code, _, err = finish(cli("-q", "surface", scan, "-o", out, "--tolerance", "0.05", "--overwrite"))
    assert code == 0, err
    assert out.read_bytes() != before


def test_place_refuses_an_existing_name_in_one_step(tmp_path):
    """The library step itself: a name taken after the check is refused, and the set is taken back."""
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    with pytest.raises(io.OutputExistsError) as e:
        with io.staged_outputs([a, b], overwrite=False) as (ta, tb):
            open(ta, "w").write("mine a")
            open(tb, "w").write("mine b")
            b.write_text("theirs")  # another writer got there first
    assert e.value.path == str(b)
    assert not a.exists() and b.read_text() == "theirs"
    assert sorted(os.listdir(tmp_path)) == ["b.json"]


@pytest.fixture
def tiny_disk(tmp_path):
    """A real tmpfs of 16 kB."""
    mnt = tmp_path / "full"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_a_full_disk_is_one_line_exit_2_and_nothing_partial(tmp_path, scan, tiny_disk):
    os.chdir(tmp_path)  # the message names the path as given
    code, stdout, err = finish(cli("surface", scan, "-o", "full/x.ply", "--report", "full/x.json", cwd=tmp_path))
    assert code == 2, err
    assert err.startswith("fairspline: error: no space left on the device writing full/x.ply;"), err
    assert len(err.strip().splitlines()) == 1 and stdout == ""
    assert os.listdir(tiny_disk) == []


def test_a_full_disk_through_the_api(scan, tiny_disk):
    import numpy as np

    with pytest.raises(fairspline.FairsplineError, match=r"no space left on the device writing .*big\.ply"):
        io.write_mesh(tiny_disk / "big.ply", np.random.default_rng(0).random((5000, 3)), None)
    assert os.listdir(tiny_disk) == []

# SPDX-License-Identifier: GPL-3.0-or-later
"""fairspline batch: local process pool and a real Dask cluster on 127.0.0.1 (no mocks).

Scans come from sample_scans/make_samples.py; one corrupt PLY (valid header, truncated body) is
among them.  Worker deaths are real and need nothing in fairspline: an audit hook (KILLER) SIGKILLs a worker process
(a child of a multiprocessing parent) the moment it opens ``crashme.ply``, as the kernel's OOM killer
would: a ``sitecustomize`` on the workers' PYTHONPATH (the ``worker_killer`` fixture) installs it in the
local pool's forkserver children and in Dask's nanny-spawned workers (``killing_cluster``).
"""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from fairspline.core.errors import FairsplineError
from fairspline.doors import batch, cli
from fairspline.io import read_scan

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FAST = ["--tolerance", "0.5"]
GOOD = ["dem.ply", "rangemap.ply", "sheet_ply.ply", "sheet_ptx.ply", "sub__sheet.ply"]


def _env(*pythonpath, **extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in [*pythonpath, env.get("PYTHONPATH", "")] if p)
    env.update(extra)
    return env


KILLER = """# written by tests/doors/test_batch.py (the worker_killer fixture); shadows the system's sitecustomize
import os, sys


def _kill_on_crashme(event, args):
    # a worker (a process with a multiprocessing parent) dies by SIGKILL when it opens crashme.ply
    if event == "open" and args and isinstance(args[0], str) and os.path.basename(args[0]) == "crashme.ply":
        mp = sys.modules.get("multiprocessing")
        if mp is not None and mp.parent_process() is not None:
            os.kill(os.getpid(), 9)


sys.addaudithook(_kill_on_crashme)
"""


@pytest.fixture(scope="module")
def worker_killer(tmp_path_factory):
    """A folder to put first on a worker's PYTHONPATH: its sitecustomize kills the worker on crashme.ply."""
    d = tmp_path_factory.mktemp("worker_killer")
    (d / "sitecustomize.py").write_text(KILLER)
    r = subprocess.run(
        [sys.executable, "-c", "import sitecustomize; print(sitecustomize.__file__)"],
        env=_env(str(d)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.stdout.strip() == str(d / "sitecustomize.py"), r.stderr  # ours is the one Python loads
    return str(d)


def _cli(*args, env=None, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *args],
        env=env or _env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _report(outdir):
    with open(os.path.join(outdir, "report.json")) as fh:
        data = json.load(fh)
    return data, {os.path.basename(r["output"]): r for r in data["scans"]}


def _truncated_ply(src, dst):
    data = open(src, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    with open(dst, "wb") as fh:
        fh.write(data[: end + (len(data) - end) // 3])  # valid header, a third of the body
    return dst


@pytest.fixture(scope="module")
def scans(make_samples, tmp_path_factory):
    """good/: rangemap.ply, sheet.ply, sheet.ptx, dem.asc and sub/sheet.ply (three scans called 'sheet');
    bad/: corrupt.ply (truncated body); crash/: crashme.ply (a good scan whose worker will die)."""
    root = tmp_path_factory.mktemp("batch_scans")
    gen = str(root / "gen")
    os.makedirs(gen)
    make_samples.make_rangemap(gen)
    make_samples.make_sheet(gen)
    make_samples.make_dem(gen)
    good = root / "good"
    (good / "sub").mkdir(parents=True)
    for f in ("rangemap.ply", "sheet.ply", "sheet.ptx", "dem.asc"):
        shutil.copy(os.path.join(gen, f), good / f)
    make_samples.make_sheet(str(good / "sub"), seed=7)
    for f in os.listdir(good / "sub"):
        if f != "sheet.ply":
            os.unlink(good / "sub" / f)
    (root / "bad").mkdir()
    _truncated_ply(os.path.join(gen, "rangemap.ply"), str(root / "bad" / "corrupt.ply"))
    (root / "crash").mkdir()
    shutil.copy(os.path.join(gen, "sheet.ply"), root / "crash" / "crashme.ply")
    return {
        "good": str(good),
        "sub": str(good / "sub"),
        "bad": str(root / "bad"),
        "crash": str(root / "crash"),
        "corrupt": str(root / "bad" / "corrupt.ply"),
        "crashme": str(root / "crash" / "crashme.ply"),
    }


def _inputs(scans, *extra):
    return [scans["good"], os.path.join(scans["sub"], "*.ply"), *extra]


# ----------------------------------------------------------------------------- names and inputs


def test_output_names_avoid_collisions():
    names = batch.output_names(["a/scan.ply", "b/scan.ply", "c/x/sheet.ply", "c/x/sheet.ptx", "d/one.ptx"])
    assert names == ["a__scan", "b__scan", "sheet_ply", "sheet_ptx", "one"]
    assert len(set(batch.output_names(["a/s.ply", "a/s.ply", "s.ply"]))) == 3


def test_usage_errors_exit_2(scans, tmp_path):
    assert cli.main(["-q", "batch", str(tmp_path / "nothing-here"), "-o", str(tmp_path / "o")]) == 2
    assert cli.main(["-q", "batch", scans["good"], "-o", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert cli.main(["-q", "batch", scans["good"], "-o", str(tmp_path / "o"), "--tolerance", "-1"]) == 2
    assert cli.main(["-q", "batch", scans["good"], "-o", scans["good"]]) == 2  # outputs into the inputs
    with pytest.raises(FairsplineError, match="spline"):
        batch.run([scans["good"]], str(tmp_path / "o"), filter="curve", spline=True)
    assert not os.path.exists(tmp_path / "o" / "report.json")


# ----------------------------------------------------------------------------- local pool


@pytest.fixture(scope="module")
def local_run(scans, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("local") / "out")
    r = _cli("batch", *_inputs(scans, scans["corrupt"]), "-o", out, "--workers", "2", *FAST)
    return out, r


def test_local_batch_reports_the_corrupt_scan_and_writes_the_rest(local_run):
    out, r = local_run
    assert r.returncode == 1, r.stderr
    data, recs = _report(out)
    assert data["summary"] == {"scans": 6, "ok": 5, "failed": 1, "skipped": 0}
    bad = recs["corrupt.ply"]
    assert bad["status"] == "failed" and "corrupt.ply" in bad["error"] and "\n" not in bad["error"]
    assert not os.path.exists(bad["output"])
    for name in GOOD:
        rec = recs[name]
        assert rec["status"] == "ok" and rec["error"] == ""
        assert rec["rms_error"] <= 0.5 and len(rec["segments"]) == 2
        assert rec["inserted"] == 0 and rec["filled"] > 0 and rec["seconds"] > 0
        assert rec["worker"].startswith("local:")
        assert len(read_scan(rec["output"])["vertices"]) > 100
    assert all(r["worker"].split(":")[1].isdigit() for r in recs.values())  # local:<pid>
    with open(os.path.join(out, "report.csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == batch.REPORT_FIELDS and len(rows) == 6
    assert {row["status"] for row in rows} == {"ok", "failed"}
    assert not [f for f in os.listdir(out) if f.startswith(".")]  # no temporary files left
    assert "failed=1" in r.stderr  # the tqdm bar's live failure count
    assert "5 ok, 1 failed, 0 skipped" in r.stdout  # the result on stdout, as every sub-command's
    assert "fairspline: failed: " in r.stderr and "corrupt.ply" in r.stderr  # the error on stderr


def test_resume_skips_done_scans_and_redoes_a_deleted_one(scans, tmp_path):
    out = str(tmp_path / "out")
    first = batch.run(_inputs(scans), out, params={"tolerance": 0.5}, workers=2, progress=False)
    assert [r["status"] for r in first] == ["ok"] * 5
    mtimes = {r["output"]: os.stat(r["output"]).st_mtime_ns for r in first}
    second = batch.run(_inputs(scans), out, params={"tolerance": 0.5}, workers=2, progress=False)
    assert [r["status"] for r in second] == ["skipped"] * 5
    assert {r["output"]: os.stat(r["output"]).st_mtime_ns for r in second} == mtimes  # no work done
    assert [r["rms_error"] for r in second] == [r["rms_error"] for r in first]  # figures kept from the report
    gone = first[1]["output"]
    os.unlink(gone)
    third = batch.run(_inputs(scans), out, params={"tolerance": 0.5}, workers=2, progress=False)
    assert [r["output"] for r in third if r["status"] == "ok"] == [gone]
    assert sum(r["status"] == "skipped" for r in third) == 4
    fourth = batch.run(_inputs(scans), out, params={"tolerance": 0.5}, workers=1, resume=False, progress=False)
    assert [r["status"] for r in fourth] == ["ok"] * 5


def test_local_worker_death_fails_only_that_scan(scans, tmp_path, worker_killer):
    out = str(tmp_path / "out")
    r = _cli("batch", *_inputs(scans, scans["crashme"]), "-o", out, "--workers", "2", *FAST, env=_env(worker_killer))
    assert r.returncode == 1, r.stderr
    data, recs = _report(out)
    assert recs["crashme.ply"]["status"] == "failed"
    assert "worker process died" in recs["crashme.ply"]["error"]
    assert [recs[n]["status"] for n in GOOD] == ["ok"] * 5  # the scans beside it were rerun and finished


def test_spline_and_format_options(scans, tmp_path):
    out = str(tmp_path / "out")
    recs = batch.run(
        [os.path.join(scans["good"], "rangemap.ply")],
        out,
        params={"tolerance": 0.5},
        workers=1,
        fmt=".obj",
        spline=True,
        progress=False,
    )
    assert recs[0]["status"] == "ok"
    assert os.path.isfile(os.path.join(out, "rangemap.obj")) and os.path.isfile(os.path.join(out, "rangemap.npz"))
    from fairspline.io import load_spline

    assert load_spline(os.path.join(out, "rangemap.npz")).coefficients.ndim == 3


def test_curve_filter(make_samples, tmp_path):
    make_samples.make_profile(str(tmp_path))
    recs = batch.run(
        [str(tmp_path / "profile.ply"), str(tmp_path / "table2.ply")],
        str(tmp_path / "out"),
        filter="curve",
        workers=1,
        progress=False,
    )
    assert [r["status"] for r in recs] == ["ok", "ok"]
    assert all(r["inserted"] >= 0 and r["segments"] > 0 for r in recs)


def test_scheduler_without_the_dask_extra(scans, tmp_path):
    out = str(tmp_path / "out")
    code = (
        "import sys; sys.modules['distributed'] = None\n"
        "from fairspline.doors.cli import main\n"
        f"sys.exit(main(['batch', {scans['good']!r}, '-o', {out!r}, '--scheduler', 'tcp://127.0.0.1:9']))"
    )
    r = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "pip install fairspline[dask]" in r.stderr and "Traceback" not in r.stderr
    assert not os.path.exists(out)


# ----------------------------------------------------------------------------- a real Dask cluster


@pytest.fixture(scope="module")
def killing_cluster(worker_killer, make_local_cluster):
    """A cluster of this module's own (tests/conftest.py's, not the session's: its workers die): the
    workers die when they open crashme.ply (worker_killer); a scan whose worker dies is tried on a second
    worker, then reported."""
    pytest.importorskip("distributed")  # before dask.config.set below, so that its defaults are loaded
    import dask

    saved = {"PYTHONPATH": os.environ.get("PYTHONPATH")}
    # kept for the cluster's whole life: the nannies live in this process and give the environment to
    # the workers they restart, so a restarted worker dies on crashme.ply too, as a real one would
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in [worker_killer, os.environ.get("PYTHONPATH", "")] if p)
    try:
        with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
            cluster = make_local_cluster()
        try:
            yield cluster
        finally:
            cluster.close()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_dask_batch_matches_local_and_names_workers(killing_cluster, scans, local_run, tmp_path):
    out = str(tmp_path / "out")
    r = _cli(
        "batch", *_inputs(scans, scans["corrupt"]), "-o", out, "--scheduler", killing_cluster.scheduler_address, *FAST
    )
    assert r.returncode == 1, r.stderr
    data, recs = _report(out)
    assert data["summary"] == {"scans": 6, "ok": 5, "failed": 1, "skipped": 0}
    assert data["executor"] == killing_cluster.scheduler_address
    assert recs["corrupt.ply"]["status"] == "failed" and "corrupt.ply" in recs["corrupt.ply"]["error"]
    workers = set(killing_cluster.scheduler_info["workers"])
    for rec in recs.values():
        assert rec["worker"].startswith("tcp://127.0.0.1:"), rec
    assert {rec["worker"] for rec in recs.values()} <= workers
    local_out, _ = local_run
    _, local = _report(local_out)
    for name in GOOD:  # the same meshes as the local pool, bit for bit
        with open(recs[name]["output"], "rb") as fa, open(local[name]["output"], "rb") as fb:
            assert fa.read() == fb.read(), name
        assert recs[name]["rms_error"] == local[name]["rms_error"]
        assert recs[name]["segments"] == local[name]["segments"]


def test_dask_worker_death_is_retried_then_reported(killing_cluster, scans, tmp_path):
    out = str(tmp_path / "out")
    r = _cli(
        "batch", *_inputs(scans, scans["crashme"]), "-o", out, "--scheduler", killing_cluster.scheduler_address, *FAST
    )
    assert r.returncode == 1, r.stderr
    _, recs = _report(out)
    crash = recs["crashme.ply"]
    assert crash["status"] == "failed" and "KilledWorker after 2 attempts" in crash["error"]
    assert "also when it ran alone" in crash["error"]
    assert crash["worker"].startswith("tcp://")
    assert [recs[n]["status"] for n in GOOD] == ["ok"] * 5
    assert all(recs[n]["worker"].startswith("tcp://") for n in GOOD)
    killing_cluster.wait_for_workers(2, timeout=120)  # the nannies restarted the dead workers


def test_pymeshlab_batch_example_script(scans, tmp_path):
    pytest.importorskip("pymeshlab")
    src = tmp_path / "scans"
    src.mkdir()
    shutil.copy(os.path.join(scans["good"], "rangemap.ply"), src / "rangemap.ply")
    shutil.copy(scans["corrupt"], src / "corrupt.ply")
    r = subprocess.run(
        [
            sys.executable,
            os.path.join(ROOT, "scripts", "pymeshlab_batch_example.py"),
            str(src),
            str(tmp_path / "out"),
            "--tolerance",
            "0.5",
        ],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and "corrupt.ply: failed" in r.stderr, r.stderr
    assert "rangemap.ply: segments" in r.stdout
    assert len(read_scan(str(tmp_path / "out" / "rangemap_fair.ply"))["vertices"]) > 100


HOLDER = """# written by tests/doors/test_batch.py (the held_batch fixture); shadows the system's sitecustomize
import os, re, sys, time

_held = os.environ["HOLD_DIR"]


def _hold(event, args):
    # a worker about to place the staged mesh of scan2.ply or a later one waits there (its staged file
    # written, not yet renamed) until the test's SIGINT interrupts it; the marker says it waits
    if event == "os.chmod":
        m = re.match(r"^\\.scan(\\d+)\\.ply\\.tmp\\.", os.path.basename(str(args[0])))
        if m and int(m.group(1)) >= 2:
            open(os.path.join(_held, "scan" + m.group(1)), "w").close()
            t = time.monotonic()
            while time.monotonic() - t < 240:
                time.sleep(0.05)


sys.addaudithook(_hold)
"""


@pytest.fixture
def held_batch(tmp_path, make_samples):
    """Eight scans and a batch of them on two local workers, started with ``held_batch(start_new_session)``:
    scan0 and scan1 finish; the workers that then take scan2 and scan3 stop just before placing their
    staged meshes, until a SIGINT interrupts them.  The batch process only hands a worker its next scan
    after it has recorded the last, so once both are held the two first scans are recorded done: the
    interrupt lands at that moment whatever the machine's load, with a staged file on disk in each
    worker.  Returns (Popen, outdir) once both workers are held."""
    src, held, site = tmp_path / "scans", tmp_path / "held", tmp_path / "site"
    for d in (src, held, site):
        d.mkdir()
    (site / "sitecustomize.py").write_text(HOLDER)
    for k in range(8):
        (tmp_path / f"gen{k}").mkdir()
        make_samples.make_sheet(str(tmp_path / f"gen{k}"), seed=k, nu=60, nv=40)
        os.replace(tmp_path / f"gen{k}" / "sheet.ply", src / f"scan{k}.ply")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fairspline.doors.cli", "batch", str(src), "-o", str(out), "--workers", "2"]
    procs = []

    def start(**popen):
        p = subprocess.Popen(
            cmd + ["--tolerance", "0.05"],
            env=_env(str(site), HOLD_DIR=str(held)),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            **popen,
        )
        procs.append(p)
        t0 = time.monotonic()
        while len(os.listdir(held)) < 2 and p.poll() is None and time.monotonic() - t0 < 240:
            time.sleep(0.05)
        assert sorted(os.listdir(held)) == ["scan2", "scan3"], p.communicate(timeout=60)[1] if p.poll() else ""
        staged = [f for f in os.listdir(out) if f.startswith(".scan")]
        assert len(staged) == 2, os.listdir(out)  # the staged meshes of scan2 and scan3, not yet placed
        return p, out

    yield start
    for p in procs:  # a failed test leaves no held batch behind
        if p.poll() is None:
            p.kill()
            p.communicate()


def test_ctrl_c_keeps_finished_outputs_and_writes_the_report(held_batch):
    p, out = held_batch(start_new_session=True)
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole foreground group
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    data, recs = _report(str(out))
    assert data["interrupted"] is True and len(recs) == 8
    assert sorted(n for n, r in recs.items() if r["status"] == "ok") == ["scan0.ply", "scan1.ply"]
    for name, r in recs.items():
        if r["status"] == "ok":
            assert len(read_scan(r["output"])["vertices"]) > 1000  # a whole mesh
        else:  # interrupted mid-placing (scan2, scan3) or before it started: nothing of it on disk
            assert r["error"] == batch.INTERRUPTED and not os.path.exists(r["output"]), name
    assert not [f for f in os.listdir(out) if f.startswith(".")]  # the staged meshes are gone


def _descendants(pid):
    """Process ids below ``pid`` (the fork server and the pool's workers), from /proc."""
    parents = {}
    for d in os.listdir("/proc"):
        try:
            with open(f"/proc/{d}/stat") as fh:
                parents[int(d)] = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (ValueError, OSError, IndexError):
            pass
    found, todo = [], [pid]
    while todo:
        top = todo.pop()
        kids = [c for c, pp in parents.items() if pp == top]
        found += kids
        todo += kids
    return found


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to find the workers")
def test_an_interrupted_worker_stops_the_batch_as_ctrl_c_does(held_batch):
    """SIGINT to the workers only (this process never sees it, as when it misses the terminal's): the
    batch still stops, with exit 130 and the report, rather than going on with the other scans."""
    p, out = held_batch()
    for c in _descendants(p.pid):  # the fork server and the resource tracker ignore it; the held fits stop
        try:
            os.kill(c, signal.SIGINT)
        except ProcessLookupError:
            pass
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    data, recs = _report(str(out))
    assert data["interrupted"] is True and len(recs) == 8
    assert sorted(n for n, r in recs.items() if r["status"] == "ok") == ["scan0.ply", "scan1.ply"]
    assert {r["error"] for r in recs.values() if r["status"] != "ok"} == {batch.INTERRUPTED}
    assert not [f for f in os.listdir(out) if f.startswith(".")]

# SPDX-License-Identifier: GPL-3.0-or-later
"""Many scans at once: a local process pool, or a ``dask.distributed`` cluster (one task per scan).

    fairspline batch scans/ more/*.ply -o out/ [--workers N | --scheduler tcp://HOST:PORT]

>>> from fairspline.doors import batch
>>> records = batch.run(["scans/"], "out/", params={"tolerance": 0.5}, workers=2)
>>> [r["status"] for r in records]                       # "ok", "failed" or "skipped"

The unit of work is :func:`fairspline.app.jobs.run_file` (read, fit, write atomically), the job runner
every door uses, so a scan gives the same mesh here, locally or on Dask, as through the CLI or MeshLab.
This module is a door: it finds the scans, names the outputs, hands the scans to workers and writes the
report; it computes nothing itself.

Outputs, all under OUTDIR
    ``<stem><format>`` per scan (and ``<stem>.npz`` with ``spline=True``); scans with the same stem
    from different folders (or with different extensions) get the distinguishing folder names or
    extension in their output name (``a__scan.ply``, ``b__scan.ply``; ``sheet_ply.ply``,
    ``sheet_ptx.ply``).
    ``report.json`` and ``report.csv``: one record per scan with its status (ok / failed / skipped),
    the one-line error, rms_error, segments, inserted and filled counts, seconds, and the worker that
    fitted it (``local:<pid>`` or the Dask worker's address).  Both are written atomically, at the
    end, every ~10 s during the run, and on Ctrl-C for whatever has finished.

Failures
    Each scan is fitted inside ``try``: a corrupt or pathological scan fails alone, with its error
    in the report.  A worker process that dies (killed, out of memory, a crash in native code) does
    not stop the batch: on a local pool the scans that were in flight are rerun one at a time in a
    fresh pool, so only the scan that kills its worker again is reported failed; on Dask the
    scheduler reruns the task on another worker (``retries=1`` for exceptions; worker deaths are
    counted by the scheduler's ``distributed.scheduler.allowed-failures``) and a scan whose
    workers all die is reported failed (``KilledWorker``).

Resume (the default)
    A scan whose output (and spline, if asked for) is newer than its input is skipped; its record
    keeps the figures of the previous report.  Changed parameters are not detected: use
    ``resume=False`` (``--no-resume``) after changing them.

Exit codes of ``fairspline batch``: 0 when every scan is ok or skipped, 1 when some failed, 2 for
usage errors (no scans found, bad options, no ``[dask]`` extra, a malformed or unreachable scheduler
address: checked in a few seconds, before any output is made).
"""

from __future__ import annotations

import collections
import csv
import glob
import io as _io
import json
import os
import signal
import sys
import time
import uuid

from ..app import catalogue as filters
from ..app import cluster
from ..core.errors import FairsplineError
from ..core.errors import one_line as _one_line
from ..io import MESH_FORMATS, SCAN_FORMATS, atomic_path, jsonable

__all__ = ["run", "collect_inputs", "output_names", "main_from_args", "REPORT_FIELDS"]

REPORT_FIELDS = (
    "input",
    "output",
    "status",
    "error",
    "rms_error",
    "segments",
    "inserted",
    "filled",
    "seconds",
    "worker",
)
CHECKPOINT_SECONDS = 10.0


# ----------------------------------------------------------------------------- inputs and names


def collect_inputs(inputs, outdir=None):
    """Scan files named by ``inputs``: files, folders (their scan files, not recursive) and glob
    patterns (``**`` recursive).  Sorted within each input, de-duplicated, in the order given."""
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out, seen = [], set()
    out_real = os.path.realpath(outdir) if outdir else None
    for item in inputs:
        item = os.fspath(item)
        if os.path.isdir(item):
            if out_real and os.path.realpath(item) == out_real:
                raise FairsplineError(f"{item}: is the output folder; write the outputs to another folder")
            found = sorted(
                os.path.join(item, f)
                for f in os.listdir(item)
                if os.path.splitext(f)[1].lower() in SCAN_FORMATS
                and not f.startswith(".")
                and os.path.isfile(os.path.join(item, f))
            )
            if not found:
                raise FairsplineError(f"{item}: folder holds no scan files ({', '.join(SCAN_FORMATS)})")
        elif os.path.isfile(item):
            found = [item]
        elif glob.has_magic(item):
            found = sorted(
                p
                for p in glob.glob(item, recursive=True)
                if os.path.isfile(p) and os.path.splitext(p)[1].lower() in SCAN_FORMATS
            )
            if not found:
                raise FairsplineError(f"{item}: pattern matches no scan files ({', '.join(SCAN_FORMATS)})")
        else:
            raise FairsplineError(f"{item}: no such file or folder; check the path")
        for p in found:
            if out_real and os.path.dirname(os.path.realpath(p)) == out_real and item != p:
                continue  # our own outputs, found by a folder or pattern that covers OUTDIR
            key = os.path.realpath(p)
            if key not in seen:
                seen.add(key)
                out.append(p)
    if not out:
        raise FairsplineError("no scan files found in the inputs; give files, folders or glob patterns")
    return out


def output_names(paths):
    """One output base name (no extension) per input path, unique even for equal stems."""
    stems = [os.path.splitext(os.path.basename(p))[0] for p in paths]
    groups = collections.defaultdict(list)
    for i, s in enumerate(stems):
        groups[s].append(i)
    names = list(stems)
    for s, idx in groups.items():
        if len(idx) == 1:
            continue
        dirs = [os.path.dirname(os.path.abspath(paths[i])) for i in idx]
        common = os.path.commonpath(dirs)
        for i, d in zip(idx, dirs):
            rel = os.path.relpath(d, common)
            parts = [] if rel == "." else rel.split(os.sep)
            names[i] = "__".join(parts + [s])
        # same folder, different extensions (sheet.ply, sheet.ptx)
        sub = collections.Counter(names[i] for i in idx)
        for i in idx:
            if sub[names[i]] > 1:
                names[i] += "_" + os.path.splitext(paths[i])[1].lstrip(".").lower()
    final, used = [], collections.Counter()
    for n in names:  # last resort: a counter
        used[n] += 1
        final.append(n if used[n] == 1 else f"{n}_{used[n]}")
    return final


def _fresh(output, input_path, spline):
    try:
        t_in = os.path.getmtime(input_path)
        ok = os.path.getmtime(output) > t_in
        if ok and spline:
            ok = os.path.getmtime(spline) > t_in
        return ok
    except OSError:
        return False


# ----------------------------------------------------------------------------- the unit of work


def _where():
    if "distributed" in sys.modules:
        try:
            from distributed import get_worker

            return get_worker().address
        except Exception:  # not inside a Dask worker
            pass
    return f"local:{os.getpid()}"


INTERRUPTED = "interrupted (Ctrl-C) before this scan finished; run again to resume"


def _record(task, status, error="", measures=None, seconds=0.0, worker=""):
    m = measures or {}
    if "inserted_rows" in m:
        inserted = int(m.get("inserted_rows", 0)) + int(m.get("inserted_cols", 0))
    else:
        inserted = m.get("inserted")
    return {
        "input": task["input"],
        "output": task["output"],
        "spline": task.get("spline"),
        "status": status,
        "error": error,
        "rms_error": m.get("rms_error"),
        "segments": m.get("segments"),
        "inserted": inserted,
        "filled": m.get("filled_samples"),
        "inserted_rows": m.get("inserted_rows"),
        "inserted_cols": m.get("inserted_cols"),
        "seconds": round(float(seconds), 4),
        "worker": worker,
        "measures": {k: v for k, v in m.items() if k not in ("params", "input", "output")} or None,
    }


def _fit_one(task):
    """Fit one scan; never raises for a bad scan.  Runs in the worker (local process or Dask)."""
    from ..app.jobs import run_file

    worker = _where()
    t0 = time.perf_counter()
    old = None
    if task.get("local"):  # Ctrl-C interrupts a running fit (temp files are cleaned), idle workers ignore it
        try:
            old = signal.signal(signal.SIGINT, signal.default_int_handler)
        except ValueError:
            old = None
    try:
        rep = run_file(
            task["filter"],
            task["input"],
            task["output"],
            params=task["params"],
            spline=task.get("spline"),
            overwrite=True,
        )
        return _record(task, "ok", measures=rep["measures"], seconds=time.perf_counter() - t0, worker=worker)
    except KeyboardInterrupt:
        return _record(
            task,
            "failed",
            INTERRUPTED,
            seconds=time.perf_counter() - t0,
            worker=worker,
        )
    except Exception as e:  # FairsplineError and anything else: this scan fails alone
        return _record(task, "failed", _one_line(e), seconds=time.perf_counter() - t0, worker=worker)
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_init():
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        pass


# ----------------------------------------------------------------------------- executors


def _pool_context():
    import multiprocessing

    try:
        ctx = multiprocessing.get_context("forkserver")
        # Third-party modules only: the fork server imports its preload with the default sys.path (Python
        # ignores the parent's), so preloading fairspline could give the workers another copy of it than
        # the caller's (a checkout on sys.path vs an installed one).  The children get the caller's
        # sys.path and import fairspline themselves.
        ctx.set_forkserver_preload(["numpy", "scipy.sparse", "scipy.sparse.linalg"])
        return ctx
    except ValueError:
        return multiprocessing.get_context("spawn")


def _died(task):
    return _record(
        task,
        "failed",
        "the worker process died while fitting this scan (killed, out of memory, "
        "or a crash in native code); the other scans went on",
        worker="local",
    )


def _run_local(tasks, workers, done):
    """Local process pool with at most ``workers`` scans in flight.  When a worker dies the pool breaks:
    the scans that were in flight are rerun one at a time in a fresh pool, and a scan that breaks the
    pool on its own is reported failed."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = _pool_context()
    queue, suspects = collections.deque(tasks), collections.deque()
    inflight, pool = {}, None
    try:
        while queue or suspects or inflight:
            if pool is None:
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
            if suspects:
                if not inflight:
                    t = suspects.popleft()
                    inflight[pool.submit(_fit_one, t)] = t
            else:
                while queue and len(inflight) < workers:
                    t = queue.popleft()
                    inflight[pool.submit(_fit_one, t)] = t
            finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            broken = []
            for f in finished:
                t = inflight.pop(f)
                try:
                    rec = f.result()
                except BrokenProcessPool:
                    broken.append(t)
                    continue
                done(rec)
                if rec["error"] == INTERRUPTED:
                    # a worker only sees SIGINT from a Ctrl-C to the whole foreground group; should this
                    # process have missed its own (it can, while a worker is being started), stop as it would
                    raise KeyboardInterrupt
            if not broken:
                continue
            for f in list(inflight):  # the rest of the broken pool's scans fail at once too
                t = inflight.pop(f)
                try:
                    done(f.result())
                except BrokenProcessPool:
                    broken.append(t)
            pool.shutdown(wait=True)
            pool = None
            if len(broken) == 1:
                done(_died(broken[0]))
            else:
                suspects.extend(broken)
    except KeyboardInterrupt:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)  # running fits stop at their Ctrl-C; idle ones exit
            pool = None
        for f in inflight:  # scans that finished while the interrupt arrived are reported as they ended
            if f.done() and not f.cancelled() and f.exception() is None:
                done(f.result())
        raise
    finally:
        if pool is not None:
            pool.shutdown(wait=True)


# the scheduler connection is the app's (shared with the tiled fit of one big grid)
_check_scheduler = cluster.check_scheduler
_dask_client = cluster.dask_client


def _run_dask(tasks, scheduler, done):
    distributed, client = _dask_client(scheduler)
    tag = uuid.uuid4().hex[:8]
    futures, reported = {}, set()
    try:
        for t in tasks:
            key = f"fairspline-fit-{os.path.basename(t['output'])}-{tag}"
            futures[client.submit(_fit_one, t, key=key, retries=1, pure=False)] = t
        suspects = []
        for f in distributed.as_completed(list(futures), loop=client.loop):
            t = futures[f]
            try:
                rec = f.result()
            except distributed.KilledWorker:
                # a scan that shared a worker with one that killed it dies too: try each alone below
                suspects.append(t)
                f.release()
                continue
            except Exception as e:
                rec = _record(t, "failed", _one_line(e), worker="")
            reported.add(t["index"])
            done(rec)
            f.release()
        for t in suspects:  # one at a time, so only a scan that kills its worker by itself fails
            key = f"fairspline-fit-{os.path.basename(t['output'])}-{tag}-alone"
            f = client.submit(_fit_one, t, key=key, retries=1, pure=False)
            futures[f] = t
            try:
                rec = f.result()
            except distributed.KilledWorker as e:
                last = getattr(getattr(e, "last_worker", None), "address", "")
                rec = _record(
                    t,
                    "failed",
                    f"every Dask worker that ran this scan died, also when it ran alone "
                    f"(KilledWorker after {e.allowed_failures + 1} attempts, last on {last}); see the "
                    f"worker logs",
                    worker=str(last or ""),
                )
            except Exception as e:
                rec = _record(t, "failed", _one_line(e), worker="")
            reported.add(t["index"])
            done(rec)
            f.release()
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    except Exception as e:  # the cluster itself failed (lost scheduler, a scheduler without fairspline)
        why = (
            f"the Dask cluster failed ({_one_line(e)}); fairspline must be importable on the scheduler "
            "and every worker, and the scans reachable under the same paths"
        )
        for t in tasks:
            if t["index"] not in reported:
                done(_record(t, "failed", why, worker=""))
    finally:
        client.close()


# ----------------------------------------------------------------------------- reports


def _previous(outdir):
    try:
        with open(os.path.join(outdir, "report.json")) as fh:
            return {os.path.realpath(r["input"]): r for r in json.load(fh).get("scans", [])}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _csv_value(k, v):
    if v is None:
        return ""
    if k == "segments" and isinstance(v, (list, tuple)):
        return "x".join(str(x) for x in v)
    if isinstance(v, float):
        return repr(v)
    return v


def write_report(outdir, records, meta):
    """report.json (meta, summary, scans) and report.csv (REPORT_FIELDS), both atomically."""
    counts = collections.Counter(r["status"] for r in records)
    data = dict(
        meta,
        summary={
            "scans": len(records),
            "ok": counts.get("ok", 0),
            "failed": counts.get("failed", 0),
            "skipped": counts.get("skipped", 0),
        },
        scans=records,
    )
    with atomic_path(os.path.join(outdir, "report.json")) as tmp, open(tmp, "w") as fh:
        json.dump(jsonable(data), fh, indent=1, default=str)
    buf = _io.StringIO()
    w = csv.writer(buf)
    w.writerow(REPORT_FIELDS)
    for r in records:
        w.writerow([_csv_value(k, r.get(k)) for k in REPORT_FIELDS])
    with atomic_path(os.path.join(outdir, "report.csv")) as tmp, open(tmp, "w", newline="") as fh:
        fh.write(buf.getvalue())


# ----------------------------------------------------------------------------- the API


def _default_workers():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def run(
    inputs,
    outdir,
    *,
    params=None,
    filter="surface",
    workers=None,
    scheduler=None,
    fmt=".ply",
    spline=False,
    resume=True,
    progress=True,
):
    """Fit every scan in ``inputs`` (files, folders, globs); write one mesh per scan and the reports
    under ``outdir``; return the per-scan records (see the module docstring).

    ``workers``: local processes (default: the usable cores); ``scheduler``: a ``dask.distributed``
    address instead (needs the ``[dask]`` extra).  ``params`` are the filter's catalogue parameters.
    Raises FairsplineError for usage errors; a failing scan is a record, not an exception.  On Ctrl-C
    the report is written for what finished and KeyboardInterrupt is re-raised.
    """
    filt = filters.get(filter)
    if not filt.batch:
        runs = ", ".join(f.short for f in filters.FILTERS if f.batch)
        raise FairsplineError(f"batch runs the {runs} filter, not {filt.name}")
    params = dict(params or {})
    checked = filters.check_params(filt, params)  # usage errors before any work
    if checked.get("cad"):
        raise FairsplineError(
            "cad= names one file, and batch fits many scans; write CAD files per scan with "
            "fairspline surface SCAN --cad NAME.step, or fs.write_cad(path, sfit) in Python"
        )
    fmt = fmt if str(fmt).startswith(".") else "." + str(fmt)
    if fmt.lower() not in MESH_FORMATS:
        raise FairsplineError(f"format {fmt!r}: use one of {', '.join(MESH_FORMATS)}")
    if spline and filt.spline != "surface":
        raise FairsplineError(f"--spline saves surface splines; it is not available with the {filt.short} filter")
    if scheduler and workers is not None:
        raise FairsplineError("give --workers (local processes) or --scheduler (a Dask cluster), not both")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise FairsplineError(f"workers must be a positive integer, not {workers!r}")
    if scheduler:
        _check_scheduler(scheduler)  # the extra, the address and a listener, before any work
    outdir = os.fspath(outdir)
    if os.path.exists(outdir) and not os.path.isdir(outdir):
        raise FairsplineError(f"{outdir}: exists and is not a folder; give an output folder")
    paths = collect_inputs(inputs, outdir)
    os.makedirs(outdir, exist_ok=True)
    names = output_names(paths)
    prev = _previous(outdir) if resume else {}
    records = [None] * len(paths)
    todo = []
    for i, (p, n) in enumerate(zip(paths, names)):
        task = {
            "index": i,
            "input": p,
            "output": os.path.join(outdir, n + fmt.lower()),
            "spline": os.path.join(outdir, n + ".npz") if spline else None,
            "filter": filt.name,
            "params": params,
            # a local worker takes Ctrl-C as this process does: not if it was started with SIGINT
            # ignored (a shell's background job, nohup)
            "local": not scheduler and signal.getsignal(signal.SIGINT) != signal.SIG_IGN,
        }
        if resume and _fresh(task["output"], p, task["spline"]):
            old = prev.get(os.path.realpath(p)) or {}
            rec = _record(task, "skipped", "", old.get("measures"), 0.0, old.get("worker", ""))
            rec["error"] = "output is newer than the input; not refitted (--no-resume to redo)"
            records[i] = rec
        else:
            todo.append(task)
    meta = {
        "fairspline_batch": 1,
        "filter": filt.name,
        "params": jsonable(checked),
        "executor": scheduler or f"local:{workers or min(_default_workers(), max(1, len(todo)))} processes",
        "outdir": os.path.abspath(outdir),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }

    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(paths), unit="scan", file=sys.stderr, desc="fairspline batch", dynamic_ncols=True)
        except ImportError:
            bar = None
    state = {"failed": 0, "skipped": len(paths) - len(todo), "last": time.monotonic()}

    def finished():
        return [r for r in records if r is not None]

    def show():
        if bar is not None:
            bar.set_postfix(failed=state["failed"], skipped=state["skipped"], refresh=False)

    where = {t["output"]: t["index"] for t in todo}

    def done(rec):
        records[where[rec["output"]]] = rec
        if rec["status"] == "failed":
            state["failed"] += 1
        if bar is not None:
            show()
            bar.update(1)
        if time.monotonic() - state["last"] > CHECKPOINT_SECONDS:
            state["last"] = time.monotonic()
            write_report(outdir, finished(), dict(meta, finished=None))

    if bar is not None:
        show()
        bar.update(state["skipped"])
    interrupted = False
    try:
        if todo:
            if scheduler:
                _run_dask(todo, scheduler, done)
            else:
                _run_local(todo, workers or min(_default_workers(), len(todo)), done)
    except KeyboardInterrupt:
        interrupted = True
        for t in todo:
            if records[t["index"]] is None:
                records[t["index"]] = _record(t, "failed", INTERRUPTED)
        raise
    finally:
        if bar is not None:
            bar.close()
        meta["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        meta["interrupted"] = interrupted
        for t in todo:  # only if an executor stopped early (e.g. a lost scheduler)
            if records[t["index"]] is None:
                records[t["index"]] = _record(t, "failed", "not run: the batch stopped before this scan")
        write_report(outdir, records, meta)
    return records


def main_from_args(args, params, progress_quiet=False):
    """``fairspline batch``: run() from the parsed arguments; returns the exit code (0, or 1 on failures).

    As every sub-command: the summary line on stdout (not with ``-q``), each failed scan as one line on
    stderr (always: it is an error).

    Parameters
    ----------
    args : argparse.Namespace
        The batch sub-command's arguments (inputs, output, workers, scheduler, format, spline, resume).
    params : dict
        The filter's parameters given on the command line (the CLI reads them from ``args``).
    progress_quiet : bool
        No progress bar and no summary line.

    Returns
    -------
    int
        The exit code.
    """
    records = run(
        args.inputs,
        args.output,
        params=params,
        filter=args.batch_filter,
        workers=args.workers,
        scheduler=args.scheduler,
        fmt=args.format,
        spline=args.spline,
        resume=args.resume,
        progress=not progress_quiet,
    )
    counts = collections.Counter(r["status"] for r in records)
    for r in records:
        if r["status"] == "failed":
            err = r["error"] if r["error"].startswith(r["input"]) else f"{r['input']}: {r['error']}"
            print(f"fairspline: failed: {err}", file=sys.stderr)
    if not progress_quiet:
        print(
            f"fairspline batch: {counts.get('ok', 0)} ok, {counts.get('failed', 0)} failed, "
            f"{counts.get('skipped', 0)} skipped; report in {os.path.join(args.output, 'report.json')}"
        )
    return 1 if counts.get("failed", 0) else 0

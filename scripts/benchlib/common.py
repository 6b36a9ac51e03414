# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: measuring; machine and libraries."""

from __future__ import annotations

import datetime
import gc
import os
import platform
import statistics
import subprocess
import time
import warnings

import numpy as np

import fairspline as fs
from fairspline.core.errors import require

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # scripts/
ROOT = os.path.dirname(HERE)
require("matplotlib", "render", "scripts/bench").use("Agg")
import matplotlib.pyplot as plt  # noqa: E402, F401  (after choosing the backend; the workloads import it from here)

SLOW = 8.0  # seconds: a call slower than this is run once


# ------------------------------------------------------------------------------------------------
# measuring
# ------------------------------------------------------------------------------------------------
def _status(key):
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _reset_peak():
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _trim_heap():
    """Return the C heap's free pages to the system (glibc malloc_trim), so that the resident set before
    a call is what is in use: freed arrays below glibc's (growing) mmap threshold otherwise stay resident,
    and the next call reuses them without raising the peak ("peak 0.0 MB" for a call that allocates)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class Measure:
    def __init__(self, reps):
        self.reps = reps

    def __call__(self, fn, reps=None):
        """(median seconds, n, peak MB above the resident set before, result of the first call)."""
        reps = self.reps if reps is None else reps
        gc.collect()
        _trim_heap()
        ok = _reset_peak()
        base = _status("VmRSS")
        t0 = time.perf_counter()
        res = fn()
        times = [time.perf_counter() - t0]
        _trim_heap()  # shrinking the heap unmaps pages, which is where the kernel updates the peak (VmHWM)
        peak = _status("VmHWM")
        mb = (peak - base) / 2**20 if ok and peak and base else float("nan")
        if times[0] < SLOW:
            for _ in range(reps - 1):
                t0 = time.perf_counter()
                fn()
                times.append(time.perf_counter() - t0)
        return statistics.median(times), len(times), mb, res


def in_child(fn, timeout):
    """Run ``fn()`` (returning a picklable summary) in a forked process; None if it overruns ``timeout`` s."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    q = ctx.Queue()

    def target():
        try:
            q.put(("ok", fn()))
        except Exception as e:  # noqa: BLE001
            q.put(("error", repr(e)))

    p = ctx.Process(target=target)
    p.start()
    try:
        kind, val = q.get(timeout=timeout)
    except Exception:  # noqa: BLE001 -- queue.Empty: overran
        p.kill()
        p.join()
        return None
    p.join()
    if kind == "error":
        raise RuntimeError(val)
    return val


def fmt_t(s):
    if s is None or not np.isfinite(s):
        return "—"
    if s < 1e-3:
        return f"{s * 1e6:.0f} µs"
    if s < 1:
        return f"{s * 1e3:.1f} ms"
    return f"{s:.2f} s"


def fmt_mb(x):
    return "—" if x is None or not np.isfinite(x) else f"{x:.0f} MB" if x >= 10 else f"{x:.1f} MB"


def g(x, d=3):
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{d}g}"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


def quiet(fn):
    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return fn()

    return run


# ------------------------------------------------------------------------------------------------
# machine and libraries
# ------------------------------------------------------------------------------------------------
def machine():
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    mem = int(line.split()[1]) / 2**20
    except OSError:
        pass
    versions = {"python": platform.python_version(), "fairspline": fs.__version__}
    for mod in ("numpy", "scipy", "csaps", "pymeshlab", "pyvista", "matplotlib", "threadpoolctl", "cgal", "meshlib"):
        try:
            from importlib.metadata import version

            versions[mod] = version(mod)
        except Exception:
            versions[mod] = "not installed"
    try:
        import threadpoolctl

        pools = [
            {k: p.get(k) for k in ("internal_api", "num_threads", "version", "architecture", "threading_layer")}
            for p in threadpoolctl.threadpool_info()
        ]
    except Exception:
        pools = "threadpoolctl not available"
    try:
        head = subprocess.run(
            ["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", ROOT, "status", "--porcelain", "--", "plugin/fairspline"], capture_output=True, text=True
        ).stdout.split("\n")
        dirty = [ln[3:] for ln in dirty if ln.strip()]
        commit = head + (f" + uncommitted changes in {', '.join(dirty)}" if dirty else " (engine clean)")
    except OSError:
        commit = "unknown"
    try:
        load = " / ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:
        load = "unknown"
    return {
        "commit": commit,
        "load": load,
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gb": mem,
        "platform": platform.platform(),
        "versions": versions,
        "threadpools": pools,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "(unset)"),
        "date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
    }


def roughness(Z, hx, hy):
    """Discrete integral of |lap z|^2 over the interior of a regular (x, y) grid: the same figure for all."""
    lap = (Z[2:, 1:-1] - 2 * Z[1:-1, 1:-1] + Z[:-2, 1:-1]) / hx**2 + (
        Z[1:-1, 2:] - 2 * Z[1:-1, 1:-1] + Z[1:-1, :-2]
    ) / hy**2
    return float(np.sum(lap**2) * hx * hy)


def rms(a):
    a = np.asarray(a, float)
    return float(np.sqrt(np.mean(a * a)))

# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench: whole processes and doors: start-up, the face scan's whole CLI against MeshLab's
clean-up, pymeshlab.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from .common import fmt_t, table
from .face import _CLEANUP, _MESHLAB_SCRIPT

# ------------------------------------------------------------------------------------------------
# whole processes and doors: start-up, the face scan's whole CLI against MeshLab's clean-up, pymeshlab
# ------------------------------------------------------------------------------------------------
_HEAVY = ("scipy.sparse", "scipy.ndimage", "scipy.spatial", "numpy.f2py", "pymeshlab", "pyvista")

_DOOR_SCRIPT = """
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np, pymeshlab
import fairspline.meshlab as fm
door = sys.argv[1]
fm.install("python" if door == "python" else "native")
if door != "python":
    os.environ["FAIRSPLINE_ENGINE"] = door
ms = pymeshlab.MeshSet()
ms.load_new_mesh(sys.argv[2])
t1 = time.perf_counter()
ms.apply_filter("generate_fair_bspline_surface", tolerance=float(sys.argv[3]))
t2 = time.perf_counter()
m = ms.current_mesh()
np.savez(sys.argv[4], v=m.vertex_matrix(), f=m.face_matrix(), c=m.vertex_color_matrix(), q=m.vertex_scalar_array())
print(json.dumps({"filter": t2 - t1, "total": time.perf_counter() - t0}))
"""


def _wall_and_cpu(cmd, reps, env=None):
    """(best wall s, median wall s, best user+sys CPU s of the child) over ``reps`` runs of ``cmd``."""
    walls, cpus = [], []
    for _ in range(reps):
        before = os.times()
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        walls.append(time.perf_counter() - t0)
        after = os.times()
        cpus.append((after.children_user - before.children_user) + (after.children_system - before.children_system))
        if r.returncode != 0:
            raise RuntimeError(f"{cmd[:4]} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    return min(walls), statistics.median(walls), min(cpus), r.stdout


def bench_doors(ctx):
    from fairspline.io.sample_data import face000_path

    path = face000_path()
    tmp = tempfile.mkdtemp(prefix="fsdoors")
    py = sys.executable
    reps = 2 if ctx.quick else max(ctx.reps, 5)
    probe = (
        "import json, sys\n{body}\n"
        f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'numpy', 'pymeshlab', "
        f"'pyvista') and (m in {_HEAVY!r} or m.startswith(tuple(h + '.' for h in {_HEAVY!r}))))))"
    )
    help_body = (
        "import contextlib, io\nfrom fairspline.doors import cli\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n    try:\n        cli.main(['--help'])\n"
        "    except SystemExit:\n        pass"
    )
    rows = []
    start = {}
    for label, cmd, body in (
        ("`python -c pass` (the interpreter alone)", [py, "-c", "pass"], None),
        ('`python -c "import fairspline"`', [py, "-c", "import fairspline"], "import fairspline"),
        ("`fairspline --help`", [py, "-m", "fairspline.doors.cli", "--help"], help_body),
        ("`fairspline surface --help`", [py, "-m", "fairspline.doors.cli", "surface", "--help"], None),
        ('`python -c "import pymeshlab"` (for scale)', [py, "-c", "import pymeshlab"], None),
    ):
        best, med, cpu, _ = _wall_and_cpu(cmd, reps)
        heavy = ""
        if body:
            r = subprocess.run([py, "-c", probe.format(body=body)], capture_output=True, text=True)
            heavy = ", ".join(json.loads(r.stdout.strip().splitlines()[-1])) or "none"
        start[label] = best
        rows.append((label, fmt_t(best), fmt_t(med), fmt_t(cpu), heavy))
    t_imp = start['`python -c "import fairspline"`']
    t_help = start["`fairspline --help`"]
    ctx.target(
        'start-up: `python -c "import fairspline"` and `fairspline --help` <= 0.25 s (best of 5, whole process)',
        t_imp <= 0.25 and t_help <= 0.25,
        f"import {fmt_t(t_imp)}, --help {fmt_t(t_help)} (the interpreter alone "
        f"{fmt_t(start['`python -c pass` (the interpreter alone)'])})",
    )
    start_table = table(["command", "best wall", "median wall", "best CPU (user+sys)", "heavy modules loaded"], rows)

    # face000 at tolerance 0.1: the whole CLI against MeshLab's clean-up as a whole process, alternating
    out = os.path.join(tmp, "fair.ply")
    cli = [py, "-m", "fairspline.doors.cli", "-q", "surface", path, "-o", out, "--overwrite", "--tolerance", "0.1"]
    ml = [py, "-c", _MESHLAB_SCRIPT.format(filters=_CLEANUP), path, os.path.join(tmp, "ml.ply")]
    # an installed package has its bytecode (pymeshlab's Python parts have theirs, in site-packages); this
    # checkout's is compiled anew in every run under PYTHONDONTWRITEBYTECODE: cached in tmp as for the fill
    # workload, one untimed run of each command first; the compiled-each-run CLI is timed beside it
    cached = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    cached["PYTHONPYCACHEPREFIX"] = os.path.join(tmp, "pycache")
    for cmd in (cli, ml):
        subprocess.run(cmd, capture_output=True, env=cached)
    t_cli, t_ml, c_cli, c_ml, t_raw, c_raw = [], [], [], [], [], []
    for _ in range(ctx.reps):
        for cmd, wall, cpu, env in ((cli, t_cli, c_cli, cached), (ml, t_ml, c_ml, cached), (cli, t_raw, c_raw, None)):
            w, _, c, _ = _wall_and_cpu(cmd, 1, env=env)
            wall.append(w)
            cpu.append(c)
    ratio = min(t_cli) / min(t_ml)
    ctx.target(
        "face000 at tolerance 0.1, whole CLI <= 1.5x MeshLab close holes + Taubin + curvature (whole process)",
        ratio <= 1.5,
        f"bytecode cached, best of {ctx.reps}: {fmt_t(min(t_cli))} vs {fmt_t(min(t_ml))}: {ratio:.2f}x "
        f"(medians {fmt_t(statistics.median(t_cli))} vs {fmt_t(statistics.median(t_ml))}; CPU time "
        f"{fmt_t(min(c_cli))} vs {fmt_t(min(c_ml))}: {min(c_cli) / min(c_ml):.2f}x)",
    )
    face_table = table(
        ["whole process", "best wall", "median wall", "best CPU (user+sys)", "runs"],
        [
            (
                "fairspline CLI, `surface face000.ply --tolerance 0.1` (bytecode cached, as installed)",
                fmt_t(min(t_cli)),
                fmt_t(statistics.median(t_cli)),
                fmt_t(min(c_cli)),
                len(t_cli),
            ),
            (
                "the same, this checkout compiled in every run (`PYTHONDONTWRITEBYTECODE`)",
                fmt_t(min(t_raw)),
                fmt_t(statistics.median(t_raw)),
                fmt_t(min(c_raw)),
                len(t_raw),
            ),
            (
                "MeshLab (pymeshlab): close holes + Taubin + mean curvature",
                fmt_t(min(t_ml)),
                fmt_t(statistics.median(t_ml)),
                fmt_t(min(c_ml)),
                len(t_ml),
            ),
        ],
    )

    # pymeshlab apply_filter on face000: the native plugin (in-process engine, and its subprocess) and the
    # Python door, each in a fresh process; the meshes compared bit for bit
    doors = (
        ("in-process", "native plugin, engine in-process"),
        ("subprocess", "native plugin, engine as a subprocess"),
        ("python", "Python door"),
    )
    door_rows, per = [], {}
    from fairspline.doors.pymeshlab import plugin_path

    if plugin_path() is None:  # the Python door alone has no peer here
        doors = doors[2:]
    elif ctx.quick:  # the smoke test: the default native door and the Python door
        doors = doors[::2]

    tolerances = (0.5,) if ctx.quick else (0.5, 0.1)
    for tol in tolerances:
        got = {}
        for k in range(ctx.reps):
            for door, _ in doors:
                npz = os.path.join(tmp, f"{door}.npz")
                _, _, _, so = _wall_and_cpu([py, "-c", _DOOR_SCRIPT, door, path, str(tol), npz], 1)
                t = json.loads(so.strip().splitlines()[-1])
                got.setdefault(door, []).append(t)
                if k == 0:
                    with np.load(npz) as z:
                        got[door + "_mesh"] = {n: z[n] for n in z.files}
        names = [d for d, _ in doors]
        same = all(np.array_equal(got[names[0] + "_mesh"][n], got[d + "_mesh"][n]) for d in names for n in "vf")
        same_all = "subprocess" not in names or all(
            np.array_equal(got["in-process_mesh"][n], got["subprocess_mesh"][n]) for n in "vfcq"
        )
        best = {d: min(x["filter"] for x in got[d]) for d, _ in doors}
        whole = {d: min(x["total"] for x in got[d]) for d, _ in doors}
        per[tol] = (best, whole, same, same_all)
        for d, label in doors:
            door_rows.append(
                (
                    f"{tol}",
                    label,
                    fmt_t(best[d]),
                    f"{best[d] / best['python']:.2f}x",
                    fmt_t(whole[d]),
                    f"{whole[d] / whole['python']:.2f}x",
                )
            )
    b, w, same, same_all = per[0.5]
    if "in-process" not in b:
        shutil.rmtree(tmp, ignore_errors=True)
        ctx.section(
            "8. Against the tools users pick instead: whole processes and doors",
            [
                "The native plugin is not installed for this pymeshlab "
                "(`scripts/install-meshlab-plugin --pymeshlab`): no door comparison.",
                start_table,
                face_table,
            ],
        )
        return
    sub = f" (the subprocess engine {b['subprocess'] / b['python']:.2f}x)" if "subprocess" in b else ""
    ctx.target(
        "pymeshlab `apply_filter` on face000 with the native plugin <= 1.2x the Python door, the same mesh bit for bit",
        b["in-process"] / b["python"] <= 1.2 and same,
        f"tolerance 0.5, best of {ctx.reps}: {fmt_t(b['in-process'])} vs {fmt_t(b['python'])}: "
        f"{b['in-process'] / b['python']:.2f}x{sub}; "
        f"vertices and faces identical: {'yes' if same else 'NO'}; colours and quality identical to the subprocess's: "
        f"{'yes' if same_all else 'NO'}",
    )
    door_table = table(
        ["tolerance", "door", "`apply_filter` (best)", "vs Python door", "whole process (best)", "vs Python door"],
        door_rows,
    )
    shutil.rmtree(tmp, ignore_errors=True)
    ctx.section(
        "8. Against the tools users pick instead: whole processes and doors",
        [
            f"Load average at the start of this workload: {' / '.join(f'{x:.2f}' for x in os.getloadavg())} "
            "(`uptime`; other sessions share the machine). Every figure is a whole process started by "
            "`subprocess.run` unless it says otherwise, the peer measured in the same loop.",
            "Start-up (best and median of "
            f"{reps} runs; CPU is the child's user + system time, which the machine's load inflates less "
            "than wall time; 'heavy modules' are the ones of scipy.sparse, scipy.ndimage, scipy.spatial, "
            "numpy.f2py, pymeshlab and pyvista in `sys.modules` afterwards):",
            start_table,
            "face000 (pymeshlab's range scan) at tolerance 0.1 through the whole CLI (start-up, reading, grid, "
            "fit, tessellation, curvature colours, writing the PLY), beside MeshLab's clean-up as a whole "
            "process (`pymeshlab`: load, remove unreferenced vertices, close holes <= 100 edges, Taubin, mean "
            "curvature, colour, save), run alternately, both with bytecode cached (`PYTHONPYCACHEPREFIX` in the "
            "run's temporary folder, one untimed run of each first), as an installed package has it; the CLI "
            "compiling this checkout's modules in every run, as under this machine's `PYTHONDONTWRITEBYTECODE`, "
            "beside them:",
            face_table,
            "pymeshlab `ms.apply_filter('generate_fair_bspline_surface', tolerance=...)` on face000, each door "
            "in a fresh process (`import pymeshlab, fairspline.meshlab`, load, filter): the native plugin with "
            "its engine in pymeshlab's own interpreter (the default: the plugin calls "
            "`fairspline.doors.bridge.run_in_memory` through the Python C API, the layer in memory), the same "
            "plugin with `FAIRSPLINE_ENGINE=subprocess` (a PLY round trip through `python -m "
            "fairspline.doors.bridge`, which is what MeshLab's GUI does) and the Python door. The filter time "
            "includes the engine's first imports in every door. "
            f"Same mesh: vertices and faces of the three doors identical at tolerance 0.5: {'yes' if same else 'NO'}, "
            + "".join(f"at {t}: {'yes' if per[t][2] else 'NO'}; " for t in tolerances[1:])
            + "colours and quality of the in-process and subprocess engines identical: "
            + f"{'yes' if all(per[t][3] for t in tolerances) else 'NO'}.",
            door_table,
        ],
    )

# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 12's CLI defects, each as a user met it: the real command in a subprocess, real files.

Types (--degree 3.7), runaway work (--resolution 16 on face000), messages on the right stream and in
the door's own spelling, -q and --debug anywhere, demo's folder, the scheduler address, batch's curve
options, and a progress bar on a (pseudo-)terminal.
"""

import json
import os
import re
import socket
import subprocess
import sys

import numpy as np
import pytest

from fairspline import io
from fairspline.app import catalogue as filters


def cli(*args, cwd=None, timeout=600):
    env = dict(os.environ)
    return subprocess.run(
        [sys.executable, "-m", "fairspline.doors.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=timeout,
    )


def one_error_line(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("fairspline: error: "), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def clean_stderr(text):
    """No raw Python warning (file:line: XWarning + its source line), no VTK log, no ANSI colour:
    every line is one of ours."""
    assert "\x1b[" not in text and "bad X server" not in text and "vtk" not in text.lower(), text
    assert not re.search(r"\w+Warning:", text) and "warnings.warn" not in text, text
    for line in text.splitlines():
        assert line.startswith("fairspline"), line


@pytest.fixture(scope="module")
def sheet(make_samples, tmp_path_factory):
    return make_samples.make_sheet(str(tmp_path_factory.mktemp("cli_defects")), nu=24, nv=16)["ply"]


@pytest.fixture(scope="module")
def profile(make_samples, tmp_path_factory):
    return make_samples.make_profile(str(tmp_path_factory.mktemp("cli_profile")))["ply"]


# ----------------------------------------------------------------------------- types


def test_integer_options_are_not_truncated(sheet, tmp_path):
    line = one_error_line(cli("surface", sheet, "-o", tmp_path / "o.ply", "--degree", "3.7"), "--degree", "'3.7'")
    assert "integer" in line
    line = one_error_line(cli("surface", sheet, "-o", tmp_path / "o.ply", "--degree", "1.5"), "--degree", "'1.5'")
    assert "is 1" not in line
    # an integral value is still an integer, and the range is the catalogue's
    assert cli("-q", "surface", sheet, "-o", tmp_path / "o.ply", "--degree", "4.0").returncode == 0
    one_error_line(cli("surface", sheet, "-o", tmp_path / "p.ply", "--degree", "9"), "'degree'", "at most 5")
    assert not (tmp_path / "p.ply").exists()


def test_help_gives_ranges_that_exist():
    for sub in ("surface", "curve", "grid", "batch"):
        r = cli(sub, "--help")
        assert r.returncode == 0
        text = " ".join(r.stdout.split())
        assert "to inf" not in text and "-inf" not in text
    text = " ".join(cli("surface", "--help").stdout.split())
    assert "(default: 0.0, at least 0.0)" in text  # tolerance: no upper bound, and inf is refused
    assert "(default: 3, 2 to 5)" in text  # degree
    r = cli("surface", "x.ply", "-o", "y.ply", "--tolerance", "inf")
    one_error_line(r, "'tolerance'", "finite")


# ----------------------------------------------------------------------------- runaway work


def test_resolution_16_on_face000_is_refused_before_the_fit(face000_path, tmp_path):
    out = tmp_path / "o.ply"
    line = one_error_line(
        cli("surface", face000_path, "-o", out, "--resolution", "16", "--max-memory", "4000"),
        "resolution 16",
        "MB",
        "max_memory",
        "give resolution",
    )
    # the figure is the estimate's, at least the 4 GB the run had reached when it was stopped by hand
    need = float(re.search(r"needs about ([\d,]+) MB", line).group(1).replace(",", ""))
    assert need > 4000
    fits = float(re.search(r"give resolution ([\d.]+) or less", line).group(1))
    assert 1 <= fits < 16
    assert not out.exists()
    # the resolution it names does fit the same limit
    from fairspline.app.memory import estimate_tessellation

    assert estimate_tessellation((308, 425), fits) <= 4000 * 2**20 < estimate_tessellation((308, 425), 16)


def test_max_memory_error_advises_what_the_mode_can_change(sheet, tmp_path):
    approx = one_error_line(
        cli(
            "surface",
            sheet,
            "-o",
            tmp_path / "o.ply",
            "--segments-u",
            "8",
            "--segments-v",
            "6",
            "--grid",
            "plane",
            "--max-memory",
            "0.0001",
        ),
        "MB",
        "max_memory",
    )
    assert "fewer segments" in approx and "mode=approximate" not in approx
    interp = one_error_line(
        cli(
            "surface",
            sheet,
            "-o",
            tmp_path / "o.ply",
            "--mode",
            "interpolate",
            "--grid",
            "plane",
            "--max-memory",
            "0.0001",
        ),
        "MB",
        "max_memory",
    )
    assert "mode=approximate rather than interpolate" in interp and "segments" not in interp


# ----------------------------------------------------------------------------- streams and wording


def test_success_goes_to_stdout_for_every_subcommand(sheet, profile, tmp_path):
    runs = {
        "surface": cli("surface", sheet, "-o", tmp_path / "s.ply", "--report", tmp_path / "s.json"),
        "curve": cli("curve", profile, "-o", tmp_path / "c.ply", "--report", tmp_path / "c.json"),
        "grid": cli("grid", sheet, "-o", tmp_path / "g.ply", "--grid", "plane", "--report", tmp_path / "g.json"),
        "batch": cli("batch", sheet, "-o", tmp_path / "b", "--workers", "1"),
    }
    for name, r in runs.items():
        assert r.returncode == 0, (name, r.stderr)
        lines = r.stdout.strip().splitlines()
        assert len(lines) == 1, (name, r.stdout)
        assert "nan" not in lines[0] and "None" not in lines[0] and "?" not in lines[0], lines[0]
        if name != "batch":  # not a terminal: no bar, nothing on stderr
            assert r.stderr == "", (name, r.stderr)
    # the success lines give the report's figures, worded per filter
    for name, pattern in (
        (
            "surface",
            r"wrote .*s\.ply: ([\d,]+) vertices, ([\d,]+) faces, (\d+) x (\d+) segments, "
            r"rms [\d.e-]+ in [\d.]+ s$",
        ),
        (
            "curve",
            r"wrote .*c\.ply: a curve of (\d+) segments through (\d+) points \((\w+), (\d+) "
            r"inserted\), ([\d,]+) vertices, rms [\d.e+-]+ in [\d.]+ s$",
        ),
        (
            "grid",
            r"wrote .*g\.ply: the (\d+) x (\d+) parameter grid \(plane\): ([\d,]+) measured "
            r"and ([\d,]+) filled cells, ([\d,]+) vertices in [\d.]+ s$",
        ),
    ):
        m = re.fullmatch(pattern, runs[name].stdout.strip())
        assert m, runs[name].stdout
        rep = json.loads((tmp_path / f"{name[0]}.json").read_text())
        figures = [int(x.replace(",", "")) for x in m.groups() if x.replace(",", "").isdigit()]
        meas = rep["measures"]
        mesh = io.read_scan(tmp_path / f"{name[0]}.ply")
        if name == "surface":
            assert figures == [len(mesh["vertices"]), len(mesh["faces"]), *meas["segments"]]
        elif name == "curve":
            assert figures == [meas["segments"], meas["points"], meas["inserted"], len(mesh["vertices"])]
        else:
            assert figures == [
                *meas["grid_shape"],
                meas["measured_cells"],
                meas["filled_samples"],
                len(mesh["vertices"]),
            ]
    assert re.fullmatch(r"fairspline batch: 1 ok, 0 failed, 0 skipped; report in .*", runs["batch"].stdout.strip())


def test_quiet_and_debug_after_the_subcommand(sheet, tmp_path):
    r = cli("surface", sheet, "-o", tmp_path / "o.ply", "-q")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)
    r = cli("batch", sheet, "-o", tmp_path / "b", "--workers", "1", "-q")
    assert r.returncode == 0 and r.stdout == "", r.stdout
    for where in ("before", "after"):
        args = ["surface", sheet, "-o", tmp_path / "x.ply", "--tolerance", "-1"]
        r = cli("--debug", *args) if where == "before" else cli(*args, "--debug")
        assert r.returncode == 2, r.stderr  # bad input stays exit 2 with --debug
        assert "Traceback" in r.stderr and "FairsplineError" in r.stderr
        assert r.stderr.strip().splitlines()[-1].startswith("fairspline: error: ")


def test_notices_are_one_line_and_quiet_silences_them(tmp_path):
    t = np.linspace(0, 3, 30)
    v = np.c_[t, np.sin(t), 0 * t]
    v = np.insert(v, 10, v[10], axis=0)  # a repeated point: the curve fit drops it with a FairsplineWarning
    src = io.write_mesh(tmp_path / "dup.ply", v, None, edges=np.c_[np.arange(len(v) - 1), np.arange(1, len(v))])
    r = cli("curve", src, "-o", tmp_path / "c.ply", "--report", tmp_path / "c.json")
    assert r.returncode == 0, r.stderr
    clean_stderr(r.stderr)
    assert r.stderr.splitlines() == ["fairspline: notice: dropped 1 repeated consecutive point(s) (first at index 11)"]
    assert json.loads((tmp_path / "c.json").read_text())["notices"] == [r.stderr.split("notice: ")[1].strip()]
    r = cli("-q", "curve", src, "-o", tmp_path / "d.ply")
    assert r.returncode == 0 and r.stderr == "" and r.stdout == ""


def test_png_runs_and_the_curve_on_a_real_scan_keep_stderr_clean(face000_path, sheet, tmp_path):
    r = cli("surface", sheet, "-o", tmp_path / "s.ply", "--png", tmp_path / "s.png")
    assert r.returncode == 0, r.stderr
    clean_stderr(r.stderr)
    assert r.stderr == ""
    # face000's boundary made numpy warn about the torsion (0/0) and Python print the source line
    r = cli(
        "curve", face000_path, "-o", tmp_path / "c.ply", "--png", tmp_path / "c.png", "--report", tmp_path / "c.json"
    )
    assert r.returncode == 0, r.stderr
    clean_stderr(r.stderr)
    rep = json.loads((tmp_path / "c.json").read_text())
    for w in rep["warnings"]:  # what numpy said is kept, one line each, with where it came from
        assert "\n" not in w and re.search(r"\(.+\.py:\d+\)$", w), w


def test_existing_output_message_uses_the_doors_own_spelling(sheet, tmp_path):
    out = tmp_path / "o.ply"
    out.write_bytes(b"keep")
    line = one_error_line(cli("surface", sheet, "-o", out), "already exists", "--overwrite")
    assert "overwrite=True" not in line
    with pytest.raises(io.OutputExistsError) as e:  # the Python API's own spelling
        io.write_mesh(out, np.eye(3), np.array([[0, 1, 2]]))
    assert "overwrite=True" in str(e.value) and "--overwrite" not in str(e.value) and e.value.path == str(out)
    assert out.read_bytes() == b"keep"


def test_a_folder_as_input_is_called_a_folder(tmp_path):
    line = one_error_line(cli("surface", tmp_path, "-o", tmp_path / "o.ply"), "is a folder")
    assert "format" not in line


def test_cylinder_error_advises_no_option_that_does_not_exist(bunny_path, tmp_path):
    line = one_error_line(cli("surface", bunny_path, "-o", tmp_path / "o.ply", "--grid", "cylinder"), "grid=")
    assert "pass the axis" not in line
    flags = set(re.findall(r"--[a-z-]+", cli("surface", "--help").stdout))
    for name in re.findall(r"\b([a-z_]+)=", line):  # every option it names exists
        assert "--" + name.replace("_", "-") in flags, name


# ----------------------------------------------------------------------------- demo


def test_demo_into_an_existing_file_is_bad_input(tmp_path):
    f = tmp_path / "existing"
    f.write_bytes(b"keep")
    one_error_line(cli("demo", "-o", f), "not a folder")
    assert f.read_bytes() == b"keep"


@pytest.mark.parametrize("tolerance, words", [("-1", ["'tolerance'", "at least"]), ("abc", ["--tolerance"])])
def test_demo_with_a_bad_tolerance_leaves_no_folder(tmp_path, tolerance, words):
    d = tmp_path / "demo-out"
    one_error_line(cli("demo", "-o", d, "--tolerance", tolerance), *words)
    assert not d.exists()


def test_demo_writes_its_four_files_quietly(face000_path, tmp_path):
    d = tmp_path / "demo"
    r = cli("demo", "-o", d)
    assert r.returncode == 0, r.stderr
    clean_stderr(r.stderr)
    assert r.stderr == "" and r.stdout.startswith(f"wrote {d}/fair.ply (")
    assert sorted(os.listdir(d)) == ["curvature.png", "fair.ply", "render.png", "report.json"]
    rep = json.loads((d / "report.json").read_text())
    assert rep["input"] == face000_path and rep["layers"][0]["file"] == "fair.ply"
    assert rep["layers"][0]["vertices"] == len(io.read_scan(d / "fair.ply")["vertices"])
    # a newcomer's first picture is the default fit: tolerance auto, the scan's estimated noise
    assert rep["params"]["tolerance"] == 0.0 and rep["measures"]["noise"] > 0


# ----------------------------------------------------------------------------- batch


def test_scheduler_garbage_fails_at_once_and_cleanly(sheet, tmp_path):
    out = tmp_path / "out"
    line = one_error_line(
        cli("batch", sheet, "-o", out, "--scheduler", "garbage", timeout=30),
        "garbage",
        "not a Dask scheduler address",
        "tcp://",
    )
    assert "__del__" not in line
    with socket.socket() as s:  # a port on which nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = cli("batch", sheet, "-o", out, "--scheduler", f"tcp://127.0.0.1:{port}", timeout=30)
    one_error_line(r, "cannot reach the Dask scheduler", str(port))
    assert not out.exists()  # refused before any output


def test_batch_curve_takes_the_curve_options(profile, sheet, tmp_path):
    out = tmp_path / "out"
    r = cli(
        "batch",
        profile,
        "-o",
        out,
        "--filter",
        "curve",
        "--samples",
        "4",
        "--mode",
        "approximate",
        "--tolerance",
        "0.3",
        "--source",
        "edges",
        "--workers",
        "1",
    )
    assert r.returncode == 0, r.stderr
    rec = json.loads((out / "report.json").read_text())
    assert rec["params"]["samples"] == 4 and rec["params"]["mode"] == "approximate"
    scan = rec["scans"][0]
    assert scan["status"] == "ok" and scan["rms_error"] <= 0.3
    assert len(io.read_scan(out / "profile.ply")["vertices"]) == 4 * scan["segments"] + 1
    # a curve option with the surface filter is refused, naming the option
    one_error_line(cli("batch", sheet, "-o", tmp_path / "o2", "--samples", "4"), "--samples", "--filter")
    assert not (tmp_path / "o2").exists()
    assert f"--{filters.CURVE.params[0].name}" in cli("batch", "--help").stdout


# ----------------------------------------------------------------------------- progress on a terminal


def test_progress_bar_on_a_terminal_only(sheet, tmp_path):
    import fcntl
    import pty
    import select
    import struct
    import termios

    env = dict(os.environ)
    argv = [
        sys.executable,
        "-m",
        "fairspline.doors.cli",
        "surface",
        str(sheet),
        "-o",
        str(tmp_path / "t.ply"),
        "--tolerance",
        "0.05",
    ]
    pid, fd = pty.fork()
    if pid == 0:  # the child: the CLI on the pseudo-terminal, as a user types it
        os.execvpe(argv[0], argv, env)
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    out = b""
    while True:
        ready, _, _ = select.select([fd], [], [], 120)
        if not ready:
            break
        try:
            data = os.read(fd, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        out += data
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, out
    text = out.decode("utf-8", "replace")
    frames = [f for f in text.split("\r") if "%|" in f]
    assert any("fitting a fair surface" in f for f in frames), text
    assert any(re.search(r"100%\|", f) for f in frames), text
    percents = [int(re.search(r"(\d+)%\|", f).group(1)) for f in frames]
    assert percents == sorted(percents) and len(set(percents)) >= 4  # it moves forward through the stages
    assert "wrote " in text
    r = cli("surface", sheet, "-o", tmp_path / "u.ply", "--tolerance", "0.05")  # piped: no bar
    assert r.returncode == 0 and "%|" not in r.stderr and r.stderr == ""

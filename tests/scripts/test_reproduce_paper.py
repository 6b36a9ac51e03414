"""scripts/reproduce_paper: --help is help (it made a folder called '--help'), the figures are written,
and a missing matplotlib is one line naming the extra."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "reproduce_paper")


def _run(*args, cwd, block=None):
    if block:  # the module made unimportable, as on a machine without the extra
        code = (
            f"import runpy, sys; sys.modules[{block!r}] = None; sys.argv = {[SCRIPT, *args]!r}; "
            f"runpy.run_path({SCRIPT!r}, run_name='__main__')"
        )
        cmd = [sys.executable, "-c", code]
    else:
        cmd = [sys.executable, SCRIPT, *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120)


def test_help_is_help_and_creates_nothing(tmp_path):
    for flag in ("--help", "-h"):
        r = _run(flag, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("usage: scripts/reproduce_paper") and "OUTDIR" in r.stdout.upper()
    assert os.listdir(tmp_path) == []
    r = _run("--no-such-option", cwd=tmp_path)
    assert r.returncode == 2 and "unrecognized arguments" in r.stderr and os.listdir(tmp_path) == []


def test_figures_are_written(tmp_path):
    r = _run(str(tmp_path / "figs"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("fig4_table1.png", "fig5_table2.png", "fig6_face_profile.png", "fig7_surface.png"):
        assert (tmp_path / "figs" / name).stat().st_size > 10000
    assert (tmp_path / "figs" / "fig8_face_surface.png").stat().st_size > 10000
    assert r.stdout.count("inflections:") == 8  # Figs. 4 and 5: three curves each; Fig. 6: two
    # Fig. 4 per data interval: the paper's finding for ACP -- y falls in interval 1 (data 0 to 0.5) and
    # inflections in intervals 6 and 7 -- and ADP's curve without the one in interval 6
    lines = [ln for ln in r.stdout.splitlines() if "inflections per interval:" in ln]
    assert len(lines) == 4  # the three curves and ACP on ADP's parameters
    acp = next(ln for ln in lines if "with ACP" in ln)
    adp = next(ln for ln in lines if "with ADP" in ln)
    per = lambda ln: [int(c) for c in ln.split("inflections per interval:")[1].split("in interval 1")[0].split()]
    assert len(per(acp)) == 8 and per(acp)[5] >= 1 and per(acp)[6] >= 1 and "y falls: yes" in acp
    assert per(adp)[5] == 0
    # ACP's freedom on ADP's parameters loses both defects: the parameter spacing, not the freedom, makes them
    hybrid = next(ln for ln in lines if "ADP's parameters" in ln)
    assert "y falls: no" in hybrid and per(hybrid)[5] == 0
    assert r.stdout.count("|mean curvature|") == 4  # Figs. 7 and 8: two surfaces each


def test_without_matplotlib_names_the_render_extra(tmp_path):
    r = _run(str(tmp_path / "figs"), cwd=tmp_path, block="matplotlib")
    assert r.returncode == 2, r.stderr
    assert "pip install fairspline[render]" in r.stderr and "Traceback" not in r.stderr
    assert not os.path.exists(tmp_path / "figs")

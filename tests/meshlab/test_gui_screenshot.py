"""The real MeshLab GUI under Xvfb: our entries in Filters > Range Map, the dialog, and Apply.

Driven by ``scripts/meshlab-screenshot`` (xdotool); the bridge runs in its test-only echo mode so the
Apply step needs no numeric pipeline.  The pixel checks are for MeshLab 2020.09's layout at 1280x900.
"""
from __future__ import annotations

import shutil
import subprocess

import pytest

from conftest import REPO, bridge_env


def _rgb(img, xy):
    return img.convert("RGB").getpixel(xy)


def _is_highlight(rgb):  # Qt Fusion's selection blue (48, 140, 198)
    r, g, b = rgb
    return b > 150 and r < 120 and b - r > 80


def test_filters_menu_screenshot(meshlab, face000, tmp_path):
    for tool in ("meshlab", "Xvfb", "xdotool", "import"):
        if not shutil.which(tool):
            pytest.skip(f"{tool} is not installed (run scripts/install-meshlab-plugin)")
    Image = pytest.importorskip("PIL.Image")
    p = subprocess.run([str(REPO / "scripts" / "meshlab-screenshot"), str(tmp_path), str(face000)],
                       env=bridge_env(FAIRSPLINE_SCREENSHOT_APPLY=1, FAIRSPLINE_BRIDGE_SELFTEST="echo"),
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr + (tmp_path / "meshlab-screenshot.log").read_text(errors="replace")
    menu = Image.open(tmp_path / "filters-menu.png")
    assert menu.size == (1280, 900)
    # "Range Map" highlighted in Filters, and its submenu open with our first entry highlighted
    assert _is_highlight(_rgb(menu, (300, 361))), _rgb(menu, (300, 361))
    assert _is_highlight(_rgb(menu, (795, 361))), _rgb(menu, (795, 361))
    assert not _is_highlight(_rgb(menu, (795, 386)))           # "Scan Parameter Grid", not highlighted
    dialog = Image.open(tmp_path / "filter-dialog.png")
    assert dialog.convert("L").getextrema()[1] > 200
    after = Image.open(tmp_path / "after-apply.png")
    # the echo layer was added as layer 1 and selected in the layer dialog
    assert _is_highlight(_rgb(after, (1240, 145))), _rgb(after, (1240, 145))

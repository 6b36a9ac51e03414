"""The real MeshLab GUIs under Xvfb (Debian's 2020.09 and 2025.07 built from source), driven by
``scripts/meshlab-screenshot`` (xdotool): our entries in Filters > Range Map, the whole dialog, Apply
with the real engine, and, with a fake engine that never finishes, a GUI that stays alive and a Cancel
that stops the engine and leaves the scan as it was.  The pixel positions are those of each version's
layout at the script's screen size (1280x900 for 2020.09, 1440x1200 for 2025.07)."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import REPO, bridge_env, catalogue, missing, process_gone

Image = pytest.importorskip("PIL.Image")

#: each test starts a MeshLab GUI under Xvfb and waits for it: well over 20 s
pytestmark = pytest.mark.slow

# per version: the 3D view's region left free by the filter dialog (y0, y1, x0, x1), the layer dialog's
# second row (the first added layer, highlighted when current)
LAYOUT = {
    "2020.09": dict(view=(80, 770, 500, 855), new_layer=(930, 145)),
    "2025.07": dict(view=(80, 1070, 10, 550), new_layer=(1244, 145)),
}


@pytest.fixture(params=["2020.09", "2025.07"])
def gui(request):
    """(version, extra arguments of scripts/meshlab-screenshot)."""
    for tool in ("Xvfb", "xdotool", "import"):
        if not shutil.which(tool):
            missing(f"{tool} is not installed (run scripts/install-meshlab-plugin)")
    if request.param == "2020.09":
        request.getfixturevalue("meshlab")  # Debian's MeshLab with the plugin
        return "2020.09", []
    distrib = request.getfixturevalue("meshlab2025")
    return "2025.07", ["--meshlab", str(distrib.parent.parent)]


def screenshots(gui, out, mesh, timeout=300, **env):
    _, args = gui
    p = subprocess.run(
        [str(REPO / "scripts" / "meshlab-screenshot"), *args, str(out), str(mesh)],
        check=False,
        env=bridge_env(**env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    log = (
        (out / "meshlab-screenshot.log").read_text(errors="replace")
        if (out / "meshlab-screenshot.log").exists()
        else ""
    )
    assert p.returncode == 0, p.stderr + log[-3000:]
    return {f.stem: np.asarray(Image.open(f).convert("RGB")).astype(int) for f in out.glob("*.png")}, log


def _is_highlight(rgb):  # Qt Fusion's selection blue (48, 140, 198)
    r, _, b = rgb
    return b > 150 and r < 120 and b - r > 80


def _red_pixels(img):
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 150) & (r - b > 60) & (r - g > 60)).sum())


def _crop(img, box):
    y0, y1, x0, x1 = box
    return img[y0:y1, x0:x1]


def _line_edit_boxes(img, x0=150, x1=480):
    """(top, height) of the white boxes (line edits) in the dialog's value column, top to bottom."""
    white = (img[:, x0:x1] >= 248).all(axis=2)
    longest = np.zeros(white.shape[0], int)
    run = np.zeros(white.shape[0], int)
    for x in range(white.shape[1]):
        run = np.where(white[:, x], run + 1, 0)
        longest = np.maximum(longest, run)
    rows = np.r_[longest >= 60, False]
    out, start = [], None
    for y, v in enumerate(rows):
        if v and start is None:
            start = y
        elif not v and start is not None:
            out.append((start, y - start))
            start = None
    return out


def test_menu_dialog_and_apply(gui, face000, tmp_path):
    version, _ = gui
    # 2020.09 puts the rows in a scroll area when the dialog is taller than the screen (the 1280x800 test
    # below): on 1280x1024 the surface dialog needs none, so every row is on it and can be counted
    screen = {"FAIRSPLINE_SCREEN": "1280x1024"} if version == "2020.09" else {}
    shots, log = screenshots(gui, tmp_path, face000, FAIRSPLINE_SCREENSHOT_APPLY=1, **screen)
    menu = shots["filters-menu"]
    # "Range Map" highlighted in Filters, its submenu open with our first entry highlighted, the next not
    assert _is_highlight(menu[361, 300]) and _is_highlight(menu[361, 795]), (menu[361, 300], menu[361, 795])
    assert not _is_highlight(menu[386, 795])
    dialog = shots["filter-dialog"]
    if version == "2020.09":
        # no scroll area on this screen: every line edit (ints, plain floats, file names) is whole, above the buttons
        boxes = _line_edit_boxes(dialog)
        filt = next(f for f in catalogue() if f["name"] == "generate_fair_bspline_surface")
        edits = [p for p in filt["params"] if p["type"] in ("int", "float", "path") and p["unit"] != "mesh units"]
        whole = [b for b in boxes if 20 <= b[1] <= 24]
        cut = [b for b in boxes if 12 <= b[1] < 20]
        assert len(whole) == len(edits) and not cut, boxes
    # the whole dialog, its buttons included, is on the screen (2020.09: 1280x1024)
    x, y, w, h, sw, sh = map(
        int, re.search(r"filter dialog: x (\d+) y (\d+) width (\d+) height (\d+) on screen (\d+)x(\d+)", log).groups()
    )
    assert x + w <= sw and y + h <= sh, (x, y, w, h, sw, sh)
    after = shots["after-apply"]
    assert "fairspline: added layer 'fair_bspline_surface'" in log
    assert _is_highlight(after[LAYOUT[version]["new_layer"][1], LAYOUT[version]["new_layer"][0]])
    # the coloured fair surface is in the view: curvature red where the raw scan had none
    view = LAYOUT[version]["view"]
    assert _red_pixels(_crop(dialog, view)) < 50
    assert _red_pixels(_crop(after, view)) > 300


def test_the_dialog_fits_a_1280x800_screen(gui, face000, tmp_path):
    """The smallest common laptop screen: the whole surface dialog, title bar and Apply/Close included,
    is on it (2025.07 folds the advanced parameters away; 2020.09 scrolls its rows if it must)."""
    version, _ = gui
    _, log = screenshots(gui, tmp_path, face000, FAIRSPLINE_SCREEN="1280x800")
    x, y, w, h, sw, sh = map(
        int,
        re.search(r"filter dialog: x (-?\d+) y (-?\d+) width (\d+) height (\d+) on screen (\d+)x(\d+)", log).groups(),
    )
    assert (sw, sh) == (1280, 800)
    assert x >= 0 and y >= 0 and x + w <= sw and y + h <= sh, (version, x, y, w, h)
    assert h > 300  # the dialog itself, not a sliver of it


def test_gui_stays_alive_and_cancel_stops_the_engine(gui, face000, tmp_path, fake_python):
    """A fake engine that never finishes: MeshLab keeps painting (the progress dialog's clock moves),
    Cancel stops the engine's process, MeshLab says so, and the scan is rendered exactly as before (no
    colour appeared on it; Debian's 2020.09 used to turn it white after any failed run)."""
    version, _ = gui
    python, pidfile = fake_python("hang")
    shots, log = screenshots(
        gui, tmp_path, face000, FAIRSPLINE_PYTHON=python, FAIRSPLINE_SCREENSHOT_CANCEL=1, FAIRSPLINE_TIMEOUT=600
    )
    assert process_gone(pidfile)
    assert "cancelled; the Python engine was stopped and the document is unchanged" in log
    one, two = shots["progress-1"], shots["progress-2"]
    changed = np.argwhere(np.abs(one - two).sum(axis=2) > 60)
    assert len(changed) > 10, "nothing was repainted while the engine ran"
    assert "failure" in shots  # MeshLab's message box
    view = LAYOUT[version]["view"]
    np.testing.assert_array_equal(_crop(shots["after-apply"], view), _crop(shots["filter-dialog"], view))
    after = shots["after-apply"]
    assert not _is_highlight(after[LAYOUT[version]["new_layer"][1], LAYOUT[version]["new_layer"][0]])


def test_a_failed_run_leaves_the_scan_as_it_was(gui, face000, tmp_path, fake_python):
    version, _ = gui
    python, _ = fake_python("raise")
    shots, log = screenshots(
        gui, tmp_path, face000, FAIRSPLINE_PYTHON=python, FAIRSPLINE_SCREENSHOT_APPLY=1, FAIRSPLINE_SCREENSHOT_WAIT=30
    )
    assert "RuntimeError: a Python error inside the engine" in log
    assert "failure" in shots
    view = LAYOUT[version]["view"]
    np.testing.assert_array_equal(_crop(shots["after-apply"], view), _crop(shots["filter-dialog"], view))


def test_letters_typed_into_the_tolerance_are_refused(gui, face000, tmp_path):
    """Tolerance is a length, shown as MeshLab shows lengths (spin boxes, absolute and %): typed letters
    never reach it, so "abc" cannot silently become 0 (the automatic tolerance), as it did in the plain
    text field; the number typed after them is what runs."""
    shots, log = screenshots(
        gui, tmp_path, face000, FAIRSPLINE_SCREENSHOT_TOLERANCE="abc0.75", FAIRSPLINE_SCREENSHOT_APPLY=1
    )
    assert "fairspline: tolerance = 0.75" in log, log[-3000:]
    assert "typed" in shots

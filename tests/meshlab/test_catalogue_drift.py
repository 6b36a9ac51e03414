"""The plugin's filters and dialogs are the catalogue's (fairspline.app.catalogue): one source of truth."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import pytest
from conftest import EXAMPLES, catalogue, gen_catalogue, run_meshlabserver

# lengths (mesh units) are MeshLab's absolute-or-percentage parameters; the other floats are plain
TYPE_NAMES = {"bool": "Bool", "int": "Int", "float": "Float", "enum": "Enum", "length": "AbsPerc", "path": "FileName"}
RICH = {
    "bool": "RichBool",
    "int": "RichInt",
    "float": "RichFloat",
    "enum": "RichEnum",
    "length": "RichAbsPerc",
    "path": "RichSaveFile",
}


def parse_dump(text):
    """``meshlabserver -d`` (doxygen) -> {filter name: (info, [(type, description, tooltip)])}."""
    out = {}
    for block in re.split(r"\n\\section f\d+ ", "\n" + text)[1:]:
        name, _, rest = block.partition("\n")
        info, _, params = rest.strip("\n").partition("<H2> Parameters </h2>")
        rows = re.findall(
            r"<TR><TD> \\c (\w+)  </TD> <TD> (.*?) </TD> <TD><i> (.*?) -- </i></TD> </TR>", params, flags=re.DOTALL
        )
        out[name.strip()] = (info.strip(), rows)
    return out


@pytest.fixture(scope="module")
def dump(meshlab, tmp_path_factory):
    path = tmp_path_factory.mktemp("dump") / "dump.txt"
    p = run_meshlabserver(["-d", path], timeout=120)
    assert p.returncode == 0, p.stdout
    return parse_dump(path.read_text(encoding="utf-8", errors="replace"))


@pytest.mark.parametrize("filt", catalogue(), ids=lambda f: f["name"])
def test_dump_lists_filter_with_catalogue_parameters(dump, filt):
    assert filt["menu_name"] in dump, f"{filt['menu_name']!r} not in meshlabserver -d (plugin not rebuilt?)"
    info, rows = dump[filt["menu_name"]]
    # 2020.09's dialog cannot scroll: it shows the info's leading whole sentences, in short lines
    assert info == gen_catalogue.dialog_info(filt["info"])
    lines = info.split("<br>")
    assert re.sub(r"\s*\([^()]*\)", "", filt["info"]).startswith(" ".join(lines)) and " ".join(lines).endswith(".")
    assert all(len(line) <= gen_catalogue.DIALOG_LINE_CHARS for line in lines)
    expected = [
        (TYPE_NAMES[gen_catalogue.kind(p)], gen_catalogue.description(p), gen_catalogue.tooltip(p))
        for p in filt["params"]
    ]
    assert rows == expected, (
        "the installed plugin's parameters drifted from fairspline.app.catalogue: rebuild "
        "it with scripts/install-meshlab-plugin"
    )
    # and independently of the generator's wording: every help text, default and choice is there
    for p, (_, desc, tip) in zip(filt["params"], rows):
        assert p["help"].rstrip() in tip
        assert (p["label"] or p["name"]) in desc
        assert "Default:" in tip
        for c in p["choices"]:
            assert c in tip
        if p["minimum"] is not None:
            assert gen_catalogue.fmt_num(p["minimum"]) in tip


def test_dump_has_no_stale_fairspline_filter(dump):
    ours = {f["menu_name"] for f in catalogue()}
    stale = [
        n for n, (info, _) in dump.items() if "Vassilev" in info or "fair B-spline" in info.lower() if n not in ours
    ]
    assert not stale, f"filters in the plugin but not in the catalogue: {stale}"


@pytest.mark.parametrize("mlx", EXAMPLES, ids=lambda p: p.name)
def test_example_filterscripts_give_every_parameter(mlx):
    """Each examples/*.mlx names a catalogue filter and gives every parameter with the right type (meshlabserver
    2020.09 aborts on a missing one)."""
    by_menu = {f["menu_name"]: f for f in catalogue()}
    root = ET.parse(mlx).getroot()
    (node,) = root.findall("filter")
    filt = by_menu[node.get("name")]
    params = node.findall("Param")
    assert [p.get("name") for p in params] == [p["name"] for p in filt["params"]]
    for xml, p in zip(params, filt["params"]):
        assert xml.get("type") == RICH[gen_catalogue.kind(p)], p["name"]
        if gen_catalogue.kind(p) == "length":
            assert float(xml.get("min")) < float(xml.get("max"))
        value = xml.get("value")
        if p["type"] == "enum":
            assert xml.get("enum_cardinality") == str(len(p["choices"]))
            assert [xml.get(f"enum_val{i}") for i in range(len(p["choices"]))] == p["choices"]
            assert 0 <= int(value) < len(p["choices"])
        elif p["type"] == "bool":
            assert value in ("true", "false")
        elif p["type"] == "path":  # no file by default; the save dialog offers the catalogue's extensions
            assert value == "" and all("*" + e in xml.get("ext") for e in p["formats"])
        else:
            v = float(value)
            assert p["minimum"] is None or v >= p["minimum"]
            assert p["maximum"] is None or v <= p["maximum"]


def test_generated_header_is_reproducible(tmp_path):
    """The generator runs from the catalogue alone and is deterministic."""
    a, b = tmp_path / "a.h", tmp_path / "b.h"
    import json

    js = tmp_path / "cat.json"
    js.write_text(json.dumps(catalogue()))
    for out in (a, b):
        assert gen_catalogue.main(["--json", str(js), "--output", str(out)]) == 0
    assert a.read_text() == b.read_text()
    text = a.read_text()
    for f in catalogue():
        assert gen_catalogue.c_str(f["menu_name"]) in text
        for p in f["params"]:
            assert gen_catalogue.c_str(p["name"]) in text

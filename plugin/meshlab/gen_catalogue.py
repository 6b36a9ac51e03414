#!/usr/bin/env python3
"""Generate ``fairspline_catalogue.h`` for the MeshLab bridge plugin from the filter catalogue.

The catalogue (``plugin/fairspline/app/catalogue.py``) is the one source of truth: filter names, menu
entries, MeshLab classes, info texts and parameters (type, default, range, choices, help).  CMake runs

    python3 gen_catalogue.py --python <interpreter> --pythonpath <repo>/plugin --output <header>

at build time, which calls ``<interpreter> -m fairspline.app.catalogue`` (the catalogue as JSON) and writes
C++ tables.  ``--json FILE`` reads a saved dump instead.  Nothing here is edited by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CLASSES = {
    "Generic",
    "Selection",
    "Cleaning",
    "Remeshing",
    "FaceColoring",
    "VertexColoring",
    "MeshColoring",
    "MeshCreation",
    "Smoothing",
    "Quality",
    "Layer",
    "RasterLayer",
    "Normal",
    "Sampling",
    "Texture",
    "RangeMap",
    "PointSet",
    "Measure",
    "Polygonal",
    "Camera",
}
TYPES = ("bool", "int", "float", "enum", "path")
#: A float in this unit is a length: MeshLab shows and takes lengths as RichAbsPerc/RichPercentage (an
#: absolute value with its percentage of the bounding-box diagonal), which is also what makes pymeshlab
#: accept ``PercentageValue`` and ``PureValue`` for it, and what keeps text out of the dialog's field.
LENGTH_UNIT = "mesh units"
#: MeshLab 2020.09's dialog has no scroll area and sizes itself from its content's size hint, in which a
#: word-wrapped label is guessed at another width than the one it gets: a long info text came out taller
#: than planned and pushed the last rows under the buttons.  That flavour shows the info's leading whole
#: sentences without their asides in parentheses (the Help button shows the whole info), at most this
#: many characters, broken into lines of at most DIALOG_LINE_CHARS by hand (<br>), so the label is as
#: tall as its hint.  The surface filter's 23 rows then fit a 900-pixel screen with the buttons.
DIALOG_INFO_CHARS = 200
DIALOG_LINE_CHARS = 60


def kind(p) -> str:
    """The plugin's parameter kind: the catalogue type, with lengths told apart from other floats."""
    return "length" if p["type"] == "float" and p.get("unit") == LENGTH_UNIT else p["type"]


def dialog_info(info, limit=DIALOG_INFO_CHARS, line=DIALOG_LINE_CHARS) -> str:
    """The leading whole sentences of ``info`` without their asides in parentheses, within ``limit``
    characters (at least the first), as lines of at most ``line`` characters joined by ``<br>`` (MeshLab
    shows the info as rich text)."""
    import re
    import textwrap

    info = re.sub(r"\s*\([^()]*\)", "", info.strip())
    sentences = re.split(r"(?<=[.!?])\s+(?=[A-Z])", info)
    out = sentences[0]
    for s in sentences[1:]:
        if len(out) + 1 + len(s) > limit:
            break
        out += " " + s
    return "<br>".join(textwrap.wrap(out, line))


def c_str(s) -> str:
    """A C++ string literal (UTF-8, escaped)."""
    out = []
    for ch in str(s):
        if ch == "\\":
            out.append("\\\\")
        elif ch == '"':
            out.append('\\"')
        elif ch == "\n":
            out.append("\\n")
        elif ch == "?":
            out.append("\\?")  # no trigraphs
        elif 0x20 <= ord(ch) < 0x7F:
            out.append(ch)
        else:
            out.append("".join(f'\\x{b:02x}""' for b in ch.encode("utf-8")))
    return '"' + "".join(out) + '"'


def fmt_num(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) < 1e15):
        return str(int(v))
    return repr(float(v))


def tooltip(p) -> str:
    """The help text plus range, unit and default: what MeshLab shows as the parameter's tooltip."""
    parts = [p["help"].rstrip()]
    unit = f" {p['unit']}" if p.get("unit") else ""
    lo, hi = p.get("minimum"), p.get("maximum")
    if p["type"] in ("int", "float") and (lo is not None or hi is not None):
        if lo is not None and hi is not None:
            parts.append(f"Range: {fmt_num(lo)} to {fmt_num(hi)}{unit}.")
        elif lo is not None:
            parts.append(f"Range: at least {fmt_num(lo)}{unit}.")
        else:
            parts.append(f"Range: at most {fmt_num(hi)}{unit}.")
    elif unit:
        parts.append(f"Unit:{unit}.")
    if kind(p) == "length":
        parts.append("Absolute, or a percentage of the bounding-box diagonal.")
    if p["type"] == "enum":
        parts.append(f"Choices: {', '.join(p['choices'])}.")
    if p["type"] == "path":
        parts.append(f"Extensions: {', '.join(p['formats'])}.")
    default = p["default"]
    if p["type"] == "bool":
        default = "true" if default else "false"
    elif p["type"] in ("int", "float"):
        default = fmt_num(default)
    elif p["type"] == "path":
        default = "none (empty)" if not default else default
    parts.append(f"Default: {default}.")
    return " ".join(parts)


def file_filter(p) -> str:
    """A path parameter's file-dialog filter (Qt's ``Label (*.a *.b)``)."""
    label = p.get("label") or p["name"]
    return f"{label} (" + " ".join("*" + e for e in p["formats"]) + ")" if p.get("formats") else f"{label} (*)"


def description(p) -> str:
    """The dialog label (MeshLab's fieldDescription)."""
    label = p.get("label") or p["name"]
    return f"{label} ({p['unit']})" if p.get("unit") else label


def check(catalogue):
    names = set()
    for f in catalogue:
        for c in f["meshlab_class"]:
            if c not in CLASSES:
                raise SystemExit(f"gen_catalogue: {f['name']}: unknown MeshLab class {c!r}")
        if f["menu_name"] in names:
            raise SystemExit(f"gen_catalogue: duplicate menu name {f['menu_name']!r}")
        names.add(f["menu_name"])
        for p in f["params"]:
            if p["type"] not in TYPES:
                raise SystemExit(f"gen_catalogue: {f['name']}.{p['name']}: unsupported type {p['type']!r}")
            if p["type"] == "enum" and p["default"] not in p["choices"]:
                raise SystemExit(f"gen_catalogue: {f['name']}.{p['name']}: default not among choices")
            if p["type"] == "int" and not (-(2**31) <= int(p["default"]) < 2**31):
                raise SystemExit(f"gen_catalogue: {f['name']}.{p['name']}: default does not fit an int")


def generate(catalogue) -> str:
    check(catalogue)
    L = [
        "// Generated by plugin/meshlab/gen_catalogue.py from fairspline.app.catalogue: do not edit.",
        "#ifndef FAIRSPLINE_CATALOGUE_H",
        "#define FAIRSPLINE_CATALOGUE_H",
        "",
        "namespace fairspline_catalogue {",
        "",
        "// P_LENGTH: a float in mesh units, shown and taken as MeshLab takes lengths (RichAbsPerc)",
        "// P_PATH: an output file the filter writes besides its layers (RichSaveFile; empty: none)",
        "enum ParamType { P_BOOL, P_INT, P_FLOAT, P_ENUM, P_LENGTH, P_PATH };",
        "",
        "struct Param {",
        "  const char *name;        // the catalogue's (and the Python side's) parameter name",
        "  ParamType type;",
        "  const char *description; // dialog label",
        "  const char *tooltip;     // help + range + default",
        "  double defaultNumber;    // bool/int/float default; enum: index of the default choice",
        "  const char *const *choices; // enum: the choices; path: one, the file dialog's filter",
        "  int nChoices;",
        "  bool advanced;           // folded away in the dialog (MeshLab 2025.07's advanced parameters)",
        "};",
        "",
        "struct Filter {",
        "  const char *name;        // pymeshlab verb, first argument of `python -m fairspline.doors.bridge`",
        "  const char *menuName;    // MeshLab filter name (menu entry, FilterScript name)",
        "  const char *info;",
        "  const char *dialogInfo;  // the leading sentences of info (MeshLab 2020.09's dialog cannot scroll)",
        "  const char *const *classes; // MeshLab FilterClass names",
        "  int nClasses;",
        "  const Param *params;",
        "  int nParams;",
        "};",
        "",
    ]
    for i, f in enumerate(catalogue):
        for j, p in enumerate(f["params"]):
            if p["type"] == "enum":
                L.append(
                    f"static const char *const choices_{i}_{j}[] = {{"
                    + ", ".join(c_str(c) for c in p["choices"])
                    + "};"
                )
            elif p["type"] == "path":
                L.append(f"static const char *const choices_{i}_{j}[] = {{{c_str(file_filter(p))}}};")
        L.append(
            f"static const char *const classes_{i}[] = {{" + ", ".join(c_str(c) for c in f["meshlab_class"]) + "};"
        )
        L.append(f"static const Param params_{i}[] = {{")
        for j, p in enumerate(f["params"]):
            t = {
                "bool": "P_BOOL",
                "int": "P_INT",
                "float": "P_FLOAT",
                "enum": "P_ENUM",
                "length": "P_LENGTH",
                "path": "P_PATH",
            }[kind(p)]
            if p["type"] == "enum":
                d, ch, n = str(p["choices"].index(p["default"])), f"choices_{i}_{j}", len(p["choices"])
            elif p["type"] == "path":
                d, ch, n = "0", f"choices_{i}_{j}", 1
            else:
                d, ch, n = fmt_num(p["default"]), "nullptr", 0
            L.append(
                f"  {{{c_str(p['name'])}, {t}, {c_str(description(p))},\n   {c_str(tooltip(p))},\n   {d}, {ch}, {n}, "
                f"{'true' if p.get('advanced') else 'false'}}},"
            )
        L.append("};")
        L.append("")
    L.append("static const Filter filters[] = {")
    for i, f in enumerate(catalogue):
        L.append(
            f"  {{{c_str(f['name'])}, {c_str(f['menu_name'])},\n   {c_str(f['info'])},\n"
            f"   {c_str(dialog_info(f['info']))},\n"
            f"   classes_{i}, {len(f['meshlab_class'])}, params_{i}, {len(f['params'])}}},"
        )
    L += [
        "};",
        f"static const int nFilters = {len(catalogue)};",
        "",
        "}  // namespace fairspline_catalogue",
        "",
        "#endif",
        "",
    ]
    return "\n".join(L)


RICH_TYPES = {
    "bool": "RichBool",
    "int": "RichInt",
    "float": "RichFloat",
    "enum": "RichEnum",
    "length": "RichAbsPerc",
    "path": "RichSaveFile",
}
#: The percentage range written with a length into a FilterScript.  MeshLab records the current mesh's
#: bounding-box diagonal there; the value itself is absolute and is all that a run reads.
SCRIPT_LENGTH_RANGE = (0.0, 100.0)


def xml_attr(s) -> str:
    return (
        str(s)
        .replace("&", "&amp;")
        .replace('"', "&quot;")
        .replace("<", "&lt;")
        .replace(">", "&gt;")
        .replace("\n", "&#10;")
    )


def param_value(p, value):
    """A parameter value as MeshLab's FilterScript writes it (enums by index)."""
    if p["type"] == "bool":
        return "true" if value else "false"
    if p["type"] == "enum":
        return str(p["choices"].index(value))
    if p["type"] == "path":  # MeshLab's save-file parameter holds one file
        value = [value] if isinstance(value, str) else list(value)
        if len(value) > 1:
            raise SystemExit(f"gen_catalogue: {p['name']}: a FilterScript holds one file, not {len(value)}")
        return value[0] if value else ""
    return fmt_num(value) if p["type"] == "int" else repr(float(value))


def filterscript(catalogue, names, overrides=None) -> str:
    """A MeshLab FilterScript (.mlx) applying the named filters with every parameter given.

    ``overrides`` maps ``filter name`` -> ``{param: value}``; the others take the catalogue default.
    """
    overrides = overrides or {}
    out = ["<!DOCTYPE FilterScript>", "<FilterScript>"]
    by_name = {f["name"]: f for f in catalogue}
    for name in names:
        f = by_name[name]
        out.append(f' <filter name="{xml_attr(f["menu_name"])}">')
        for p in f["params"]:
            value = overrides.get(name, {}).get(p["name"], p["default"])
            extra = ""
            if kind(p) == "length":
                extra = f' min="{fmt_num(SCRIPT_LENGTH_RANGE[0])}" max="{fmt_num(SCRIPT_LENGTH_RANGE[1])}"'
            if p["type"] == "enum":
                extra = f' enum_cardinality="{len(p["choices"])}"' + "".join(
                    f' enum_val{i}="{xml_attr(c)}"' for i, c in enumerate(p["choices"])
                )
            if p["type"] == "path":
                extra = f' ext="{xml_attr(file_filter(p))}"'
            out.append(
                f'  <Param name="{xml_attr(p["name"])}" type="{RICH_TYPES[kind(p)]}" '
                f'value="{xml_attr(param_value(p, value))}"{extra} description="{xml_attr(description(p))}" '
                f'tooltip="{xml_attr(tooltip(p))}"/>'
            )
        out.append(" </filter>")
    out.append("</FilterScript>")
    return "\n".join(out) + "\n"


def _load_in_process(pythonpath):
    """The catalogue from ``<pythonpath>/fairspline/app/catalogue.py`` without running the package's
    ``__init__`` (which imports numpy/scipy): the catalogue needs the standard library only."""
    import importlib
    import types

    pkg_dir = os.path.join(pythonpath, "fairspline")
    if not os.path.isfile(os.path.join(pkg_dir, "app", "catalogue.py")):
        raise SystemExit(f"gen_catalogue: no {pkg_dir}/app/catalogue.py")
    saved = {k: v for k, v in sys.modules.items() if k == "fairspline" or k.startswith("fairspline.")}
    for k in saved:
        del sys.modules[k]
    pkg = types.ModuleType("fairspline")
    pkg.__path__ = [pkg_dir]
    sys.modules["fairspline"] = pkg
    try:
        return json.loads(importlib.import_module("fairspline.app.catalogue").catalogue_json())
    finally:
        for k in [k for k in sys.modules if k == "fairspline" or k.startswith("fairspline.")]:
            del sys.modules[k]
        sys.modules.update(saved)


def load(args):
    if args.json:
        with open(args.json, encoding="utf-8") as fh:
            return json.load(fh)
    env = dict(os.environ)
    if args.pythonpath:
        env["PYTHONPATH"] = args.pythonpath + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    r = subprocess.run(
        [args.python, "-m", "fairspline.app.catalogue"], env=env, capture_output=True, text=True, check=False
    )
    if r.returncode == 0:
        return json.loads(r.stdout)
    if args.pythonpath:
        print(
            f"gen_catalogue: `{args.python} -m fairspline.app.catalogue` failed "
            f"({r.stderr.strip().splitlines()[-1:]}); "
            "reading app/catalogue.py directly",
            file=sys.stderr,
        )
        return _load_in_process(args.pythonpath)
    raise SystemExit(f"gen_catalogue: `{args.python} -m fairspline.app.catalogue` failed:\n{r.stderr}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--python", default=sys.executable, help="interpreter that can import fairspline")
    ap.add_argument("--pythonpath", default="", help="prepended to PYTHONPATH (the repo's plugin/ folder)")
    ap.add_argument("--json", help="read the catalogue JSON from this file instead")
    ap.add_argument("--output", required=True)
    ap.add_argument(
        "--mlx",
        metavar="FILTER",
        action="append",
        help="write a FilterScript applying FILTER (repeatable) with every parameter instead of the header",
    )
    ap.add_argument(
        "--set",
        metavar="PARAM=VALUE",
        action="append",
        default=[],
        help="with --mlx: a parameter value other than the default (of the last --mlx filter)",
    )
    args = ap.parse_args(argv)
    catalogue = load(args)
    if args.mlx:
        over = {}
        for item in args.set:
            key, _, value = item.partition("=")
            p = next(p for p in next(f for f in catalogue if f["name"] == args.mlx[-1])["params"] if p["name"] == key)
            over[key] = {
                "bool": lambda v: v.lower() in ("1", "true", "yes"),
                "int": int,
                "float": float,
                "enum": str,
                "path": str,
            }[p["type"]](value)
        text = filterscript(catalogue, args.mlx, {args.mlx[-1]: over})
    else:
        text = generate(catalogue)
    try:
        with open(args.output, encoding="utf-8") as fh:
            if fh.read() == text:
                return 0  # unchanged: keep the timestamp, no rebuild
    except OSError:
        pass
    with open(args.output, "w", encoding="utf-8") as fh:
        fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

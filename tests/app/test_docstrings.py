# SPDX-License-Identifier: GPL-3.0-or-later
"""The house standard for the scan, io and app layers: every public function and method has a numpydoc
Parameters section (when it takes any) and a Returns (or Yields) section (when it returns a value or
yields), and the filters that implement the paper cite it in a References section."""

import ast
import os

import pytest

import fairspline

PACKAGE = os.path.dirname(os.path.abspath(fairspline.__file__))
#: files not yet held to the standard (none)
NOT_YET = set()
CITES_THE_PAPER = {
    ("app/pipeline.py", "run_surface"),
    ("app/pipeline.py", "run_curve"),
    ("io/render.py", "plot_curve"),
    ("scan/__init__.py", "grid_from_points"),
    ("app/holes.py", "run_fill"),
    ("app/holes.py", "fill_scan"),
}


def _public(layer):
    for name in sorted(os.listdir(os.path.join(PACKAGE, layer))):
        rel = os.path.join(layer, name)
        if not name.endswith(".py") or rel in NOT_YET:
            continue
        tree = ast.parse(open(os.path.join(PACKAGE, rel), encoding="utf-8").read())
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
                yield rel, node, False
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                for f in node.body:
                    if isinstance(f, ast.FunctionDef) and not f.name.startswith("_"):
                        yield rel, f, True


def _own_nodes(func):
    """The nodes of ``func``'s body, not of the functions defined inside it."""
    todo = list(func.body)
    while todo:
        node = todo.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            todo.extend(ast.iter_child_nodes(node))


FUNCTIONS = [(rel, f, method) for layer in ("scan", "io", "app") for rel, f, method in _public(layer)]


@pytest.mark.parametrize("rel, func, method", FUNCTIONS, ids=[f"{r}:{f.name}" for r, f, _ in FUNCTIONS])
def test_numpydoc_sections(rel, func, method):
    if any(isinstance(d, ast.Name) and d.id == "property" for d in func.decorator_list):
        return  # a property documents its value in one line
    doc = ast.get_docstring(func) or ""
    args = [a.arg for a in func.args.args + func.args.kwonlyargs][1 if method else 0 :]
    if args or func.args.vararg or func.args.kwarg:
        assert "Parameters\n----------" in doc, rel
    nodes = list(_own_nodes(func))
    if any(isinstance(n, (ast.Yield, ast.YieldFrom)) for n in nodes):
        assert "Yields\n------" in doc, rel
    elif any(isinstance(n, ast.Return) and n.value is not None for n in nodes):
        assert "Returns\n-------" in doc, rel
    if (rel.replace(os.sep, "/"), func.name) in CITES_THE_PAPER:
        assert "References\n----------" in doc and "Vassilev" in doc, rel


def test_the_check_sees_every_layer():
    assert {r.split(os.sep)[0] for r, _, _ in FUNCTIONS} == {"scan", "io", "app"} and len(FUNCTIONS) > 30

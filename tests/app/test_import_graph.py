# SPDX-License-Identifier: GPL-3.0-or-later
"""The package's import graph, read with ast from the sources (imports inside functions included):
dependencies point inward only (doors -> app -> scan, io -> core; scan and io do not import each
other), the core imports only numpy, scipy and the standard library, and no modules import each
other in a cycle."""

import ast
import os
import sys

import pytest

import fairspline

PACKAGE = os.path.dirname(os.path.abspath(fairspline.__file__))
#: layer -> the layers its modules may import.  ``api`` is ``fairspline/__init__.py`` (the public
#: re-exports of the core, and io's file functions on first use), ``meshlab`` is ``fairspline/meshlab.py``
#: (``import fairspline.meshlab`` installs the pymeshlab door).
ALLOWED = {
    "core": {"core"},
    "scan": {"scan", "core"},
    "io": {"io", "core"},
    "app": {"app", "scan", "io", "core"},
    "doors": {"doors", "app", "scan", "io", "core", "api"},
    "api": {"api", "core", "io"},
    "meshlab": {"doors"},
}
#: cycles that exist and are someone's open work; each entry must still be a cycle (else remove it)
KNOWN_CYCLES = {}


def _modules():
    out = {}
    for folder, _, files in os.walk(PACKAGE):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(folder, f)
                parts = ["fairspline"] + os.path.relpath(path, PACKAGE)[:-3].split(os.sep)
                is_pkg = parts[-1] == "__init__"
                out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def _imports(name, path, is_pkg, modules):
    """(fairspline modules, top-level third-party or stdlib names) that ``path`` imports anywhere."""
    ours, others = set(), set()
    for node in ast.walk(ast.parse(open(path, encoding="utf-8").read(), path)):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules]
            # "from . import x" of a submodule depends on x, not on the package that holds it
            targets = subs if subs and len(subs) == len(node.names) else [mod] + subs
        else:
            continue
        for t in targets:
            (ours if t == "fairspline" or t.startswith("fairspline.") else others).add(t)
    return {t for t in ours if t != name}, {t.split(".")[0] for t in others}


def _layer(module):
    parts = module.split(".")
    if len(parts) == 1:
        return "api"
    return parts[1] if parts[1] in ALLOWED else None


@pytest.fixture(scope="module")
def graph():
    modules = _modules()
    return modules, {m: _imports(m, *modules[m], modules) for m in modules}


def test_every_module_has_a_layer(graph):
    modules, _ = graph
    assert {m: _layer(m) for m in modules if _layer(m) is None} == {}
    assert {"core", "scan", "io", "app", "doors"} <= {_layer(m) for m in modules}


def test_dependencies_point_inward(graph):
    _, edges = graph
    bad = sorted(
        f"{m} ({_layer(m)}) imports {t} ({_layer(t)})"
        for m, (ours, _) in edges.items()
        for t in ours
        if _layer(t) not in ALLOWED[_layer(m)]
    )
    assert bad == []


def test_the_core_needs_only_numpy_and_scipy(graph):
    if not hasattr(sys, "stdlib_module_names"):
        pytest.skip("needs Python 3.10's sys.stdlib_module_names")
    _, edges = graph
    bad = {
        m: sorted(o - set(sys.stdlib_module_names) - {"numpy", "scipy", "__future__"})
        for m, (_, o) in edges.items()
        if _layer(m) == "core"
    }
    assert {m: b for m, b in bad.items() if b} == {}


def _cycles(edges):
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root][0])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in edges:
                    continue
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w][0]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(frozenset(comp))
    return set(out)


def test_no_import_cycles(graph):
    _, edges = graph
    cycles = _cycles(edges)
    assert {tuple(sorted(c)) for c in cycles - set(KNOWN_CYCLES)} == set()
    assert {tuple(sorted(c)) for c in set(KNOWN_CYCLES) - cycles} == set(), "fixed: remove it from KNOWN_CYCLES"


def test_the_checks_see_a_violation_and_a_cycle():
    """The checks themselves: an upward import and a two-module cycle in a made-up graph are found."""
    edges = {"fairspline.core.a": ({"fairspline.app.b"}, set()), "fairspline.app.b": ({"fairspline.core.a"}, set())}
    assert _cycles(edges) == {frozenset(edges)}
    assert _layer("fairspline.app.b") not in ALLOWED[_layer("fairspline.core.a")]

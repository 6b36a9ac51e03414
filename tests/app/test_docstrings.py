# SPDX-License-Identifier: GPL-3.0-or-later
"""The house standard for every layer (core, scan, io, app, doors): every public function and method has
a numpydoc Parameters section (when it takes any) and a Returns (or Yields) section (when it returns a
value or yields), the filters and fits that implement the paper cite it in a References section, and the
public fits show their use in an Examples section (run as doctests here).  The functions not yet held to
the standard are listed by name (:data:`NOT_YET`); the list may only shrink."""

import ast
import inspect
import os

import pytest

import fairspline

PACKAGE = os.path.dirname(os.path.abspath(fairspline.__file__))
#: public functions not yet held to the standard (the core's helpers and the doors' entry points, found
#: when the check reached those layers); a name leaves the list when its docstring is completed
NOT_YET = {
    "core/banded.py:SymBand.from_sparse",
    "core/banded.py:SymBand.left",
    "core/banded.py:SymBand.right",
    "core/banded.py:band_energy_apply",
    "core/banded.py:band_terms",
    "core/bspline.py:UniformBSpline.curvature",
    "core/bspline.py:UniformBSpline.derivative",
    "core/bspline.py:UniformBSpline.to_scipy",
    "core/bspline.py:UniformBSplineSurface.curvature",
    "core/bspline.py:UniformBSplineSurface.derivative",
    "core/bspline.py:UniformBSplineSurface.ev",
    "core/bspline.py:UniformBSplineSurface.normal",
    "core/bspline.py:UniformBSplineSurface.tessellate",
    "core/bspline.py:UniformBSplineSurface.to_pyvista",
    "core/bspline.py:UniformBSplineSurface.to_scipy",
    "core/bspline.py:UniformBSplineSurface.to_trimesh",
    "core/bspline.py:basis_polynomials",
    "core/bspline.py:check_degree",
    "core/bspline.py:collocation",
    "core/bspline.py:local_stiffness",
    "core/bspline.py:stiffness",
    "core/bspline.py:stiffness_bands",
    "core/colour.py:colorize",
    "core/colour.py:robust_range",
    "core/colour.py:saturated_fraction",
    "core/curvature.py:curve_curvature",
    "core/curvature.py:surface_curvature",
    "core/curves.py:CurveFit.to_scipy",
    "core/curves.py:check_adp",
    "core/curves.py:check_smoothing",
    "core/energies.py:check_energy",
    "core/energies.py:check_weights",
    "core/energies.py:energy_matrix",
    "core/energies.py:grid_energy",
    "core/energies.py:grid_energy_terms",
    "core/energies.py:lattice_difference",
    "core/energies.py:lattice_terms",
    "core/lattice_fill.py:LatticeSolve.rhs",
    "core/lattice_fill.py:LatticeSolve.solve",
    "core/lattice_fill.py:fill_missing",
    "core/lattice_fill.py:lattice_energy",
    "core/parameterize.py:check_method",
    "core/parameterize.py:check_rule",
    "core/parameterize.py:expand",
    "core/parameterize.py:interval_lengths",
    "core/parameterize.py:parameterize",
    "core/search.py:least_segments",
    "core/search.py:tolerance_test",
    "core/smoothing.py:PenalizedCurve.energy",
    "core/smoothing.py:PenalizedCurve.fit",
    "core/smoothing.py:PenalizedGrid.fit",
    "core/smoothing.py:PenalizedGrid.guess_lambda",
    "core/smoothing.py:PenalizedGrid.masked_median",
    "core/smoothing.py:PenalizedGrid.masked_rss",
    "core/smoothing.py:PenalizedGrid.surface_values",
    "core/smoothing.py:periodic_wrap",
    "core/smoothing.py:solve_for_tolerance",
    "core/solvers.py:AxisSolver.energy",
    "core/solvers.py:AxisSolver.solve",
    "core/solvers.py:InterpolationOperator.left",
    "core/solvers.py:InterpolationOperator.left_t",
    "core/solvers.py:InterpolationOperator.right",
    "core/solvers.py:InterpolationOperator.right_t",
    "core/solvers.py:solve_masked_grid",
    "core/surfaces.py:SurfaceFit.to_pyvista",
    "core/surfaces.py:SurfaceFit.to_scipy",
    "core/surfaces.py:SurfaceFit.to_trimesh",
    "core/tessellate.py:grid_faces",
    "core/tessellate.py:lattice",
    "core/tessellate.py:tessellate",
    "doors/batch.py:collect_inputs",
    "doors/batch.py:output_names",
    "doors/batch.py:run",
    "doors/batch.py:write_report",
    "doors/bridge.py:main",
    "doors/bridge.py:progress",
    "doors/bridge.py:run",
    "doors/bridge.py:write_ply",
    "doors/cli.py:build_parser",
    "doors/cli.py:main",
}
CITES_THE_PAPER = {
    ("app/pipeline.py", "run_surface"),
    ("app/pipeline.py", "run_curve"),
    ("io/render.py", "plot_curve"),
    ("scan/dispatch.py", "grid_from_points"),
    ("app/holes.py", "run_fill"),
    ("app/holes.py", "fill_scan"),
}


def _public(layer):
    for name in sorted(os.listdir(os.path.join(PACKAGE, layer))):
        rel = os.path.join(layer, name)
        if not name.endswith(".py"):
            continue
        tree = ast.parse(open(os.path.join(PACKAGE, rel), encoding="utf-8").read())
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
                yield rel, node, False, node.name
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                for f in node.body:
                    if isinstance(f, ast.FunctionDef) and not f.name.startswith("_"):
                        yield rel, f, True, f"{node.name}.{f.name}"


def _own_nodes(func):
    """The nodes of ``func``'s body, not of the functions defined inside it."""
    todo = list(func.body)
    while todo:
        node = todo.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            todo.extend(ast.iter_child_nodes(node))


LAYERS = ("core", "scan", "io", "app", "doors")
FUNCTIONS = [(rel.replace(os.sep, "/"), f, method, qual) for layer in LAYERS for rel, f, method, qual in _public(layer)]


def _sections_missing(rel, func, method):
    """What the docstring of ``func`` lacks (empty: it meets the standard)."""
    if any(isinstance(d, ast.Name) and d.id == "property" for d in func.decorator_list):
        return []  # a property documents its value in one line
    doc = ast.get_docstring(func) or ""
    missing = []
    args = [a.arg for a in func.args.args + func.args.kwonlyargs][1 if method else 0 :]
    if (args or func.args.vararg or func.args.kwarg) and "Parameters\n----------" not in doc:
        missing.append("Parameters")
    nodes = list(_own_nodes(func))
    if any(isinstance(n, (ast.Yield, ast.YieldFrom)) for n in nodes):
        if "Yields\n------" not in doc:
            missing.append("Yields")
    elif any(isinstance(n, ast.Return) and n.value is not None for n in nodes) and "Returns\n-------" not in doc:
        missing.append("Returns")
    return missing


@pytest.mark.parametrize("rel, func, method, qual", FUNCTIONS, ids=[f"{r}:{q}" for r, _, _, q in FUNCTIONS])
def test_numpydoc_sections(rel, func, method, qual):
    if f"{rel}:{qual}" in NOT_YET:
        assert _sections_missing(rel, func, method), f"{rel}:{qual} meets the standard now: remove it from NOT_YET"
        return
    assert not _sections_missing(rel, func, method), (rel, qual, _sections_missing(rel, func, method))
    doc = ast.get_docstring(func) or ""
    if (rel, func.name) in CITES_THE_PAPER:
        assert "References\n----------" in doc and "Vassilev" in doc, rel


def test_the_check_sees_every_layer():
    assert {r.split("/")[0] for r, _, _, _ in FUNCTIONS} == set(LAYERS) and len(FUNCTIONS) > 150
    known = {f"{r}:{q}" for r, _, _, q in FUNCTIONS}
    assert NOT_YET <= known, NOT_YET - known  # every entry names a function that exists


@pytest.mark.parametrize(
    "name", ["interpolate_curve", "approximate_curve", "interpolate_surface", "approximate_surface"]
)
def test_the_public_fits_have_examples_that_run(name):
    import doctest

    func = getattr(fairspline, name)
    doc = inspect.cleandoc(func.__doc__)
    assert "Examples\n--------" in doc and "References\n----------" in doc
    tests = doctest.DocTestFinder().find(func, name, globs={})
    assert tests and tests[0].examples
    result = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS).run(tests[0])
    assert result.failed == 0 and result.attempted >= 3

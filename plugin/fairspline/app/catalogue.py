"""The filter catalogue: every filter's name, MeshLab class, info text and parameters, declared once.

Every door reads this module: the pymeshlab keywords (``fairspline.meshlab``), the CLI options
(``fairspline.doors.cli``), the MeshLab dialog (the C++ bridge generates its parameter list from
:func:`catalogue_json` at build time) and the batch runner.  A new parameter is one line here.

Each :class:`Filter` names the function that runs it on plain arrays (``run``, a ``module:function``
path resolved when the filter runs, since the pipeline imports this module).

Choice lists are written here as plain names, so that the doors' option parsers and help import no
numeric code (``fairspline --help`` loads no numpy); each is the registry that implements it, which
``tests/app/test_catalogue_sources.py`` checks name for name, so a registry entry added without its
choice here fails that test:

* ``grid``: :data:`fairspline.scan.STRATEGIES` (``auto`` and the gridders of :data:`fairspline.scan.GRIDDERS`);
* ``parameterization``: :data:`fairspline.core.parameterize.METHODS`;
* ``smoothing``: :data:`fairspline.core.curves.SMOOTHING`;
* ``dof``: :data:`fairspline.core.acp.DOFS`;
* ``energy``: :data:`fairspline.core.energies.ENERGIES`;
* ``curvature``: :data:`fairspline.app.fields.CURVATURE_FIELDS` and ``none``;
* the scan and mesh file formats (:data:`SCAN_FORMATS`, :data:`MESH_FORMATS`, for the doors' help and
  options): :data:`fairspline.io.READERS` and :data:`fairspline.io.WRITERS`.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import string
from dataclasses import dataclass, field

from ..core.errors import FairsplineError

# The registries' names, in their order (tests/app/test_catalogue_sources.py checks each against its
# registry); not imported from them, as the registries import numpy and the doors' help needs none.
#: fairspline.scan.STRATEGIES
STRATEGIES = ("auto", "camera", "order", "plane", "cylinder")
#: fairspline.core.parameterize.METHODS
PARAMETERIZATIONS = ("chord", "centripetal", "uniform")
#: fairspline.core.curves.SMOOTHING
SMOOTHING = ("auto", "paper")
#: fairspline.core.acp.DOFS
DOFS = ("adp", "acp")
#: the keys of fairspline.core.energies.ENERGIES
ENERGIES = ("thin-plate", "paper")
#: the keys of fairspline.app.fields.CURVATURE_FIELDS
CURVATURE_FIELDS = ("mean", "gaussian", "k1", "k2", "rms", "abs")
#: fairspline.io.SCAN_FORMATS (the keys of fairspline.io.READERS)
SCAN_FORMATS = (".ply", ".obj", ".stl", ".off", ".ptx", ".npy", ".npz", ".asc")
#: fairspline.io.MESH_FORMATS (the keys of fairspline.io.WRITERS)
MESH_FORMATS = (".ply", ".obj", ".stl")

__all__ = [
    "Param",
    "Filter",
    "FILTERS",
    "get",
    "catalogue_json",
    "check_params",
    "check_cli_params",
    "SCAN_FORMATS",
    "MESH_FORMATS",
]


def _default_first(names, default):
    """The registry's names as enum choices, the default first (MeshLab stores an enum by its index)."""
    names = tuple(names)
    return (default,) + tuple(n for n in names if n != default)


@dataclass(frozen=True)
class Param:
    """One filter parameter.

    ``type`` is one of ``bool``, ``int``, ``float``, ``enum``, ``path`` (and, for a filter's
    :attr:`Filter.cli_params` only, ``text``: a string such as a scheduler address).  ``minimum``/``maximum`` bound
    numeric values (inclusive); ``choices`` lists enum values, the first being the default unless given.
    A ``path`` is an output file the filter writes besides its layers (default ``""``: none);
    ``formats`` lists the extensions it takes, and with ``multiple`` it takes several (a repeatable
    option; checked to a tuple, ``()`` for none).  ``words`` names values in words, as
    ``(("auto", 0.0),)``: every door takes the word (``--tolerance auto``, ``tolerance="auto"``) for the
    value.
    """

    name: str
    type: str
    default: object
    help: str
    label: str = ""
    unit: str = ""
    choices: tuple = ()
    minimum: float | None = None
    maximum: float | None = None
    formats: tuple = ()
    multiple: bool = False
    words: tuple = ()

    def word(self, value):
        """The value a word such as ``"auto"`` stands for.

        Parameters
        ----------
        value : object
            What a door was given.

        Returns
        -------
        object or None
            The value ``value`` names, or None if it is not one of ``words`` (case and spaces ignored).
        """
        if isinstance(value, str):
            for w, v in self.words:
                if value.strip().lower() == w:
                    return v
        return None

    def check(self, value, filter_name=""):
        """``value`` converted to this parameter's type, or a FairsplineError saying what is allowed.

        Strings are accepted for every type (the CLI and MeshLab's dialog pass text); a bool or a
        fractional number is not an int, and NaN and infinity are not numbers here.

        Parameters
        ----------
        value : object
        filter_name : str
            For the message.

        Returns
        -------
        bool, int, float or str
        """
        where = f"{filter_name}: parameter {self.name!r}"
        if self.type == "text":
            if value is None:
                return ""
            if not isinstance(value, str):
                raise FairsplineError(f"{where} must be text, not {value!r}")
            return value.strip()
        if self.type == "path":
            return self._check_path(value, where)
        if self.type == "bool":
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise FairsplineError(f"{where} must be true or false, not {value!r}")
            if isinstance(value, (bool, int)) and value in (0, 1):
                return bool(value)
            raise FairsplineError(f"{where} must be true or false, not {value!r}")
        if self.type == "enum":
            v = str(value).strip().lower()
            if v not in self.choices:
                raise FairsplineError(f"{where} is {value!r}; choose one of {', '.join(self.choices)}")
            return v
        kind = int if self.type == "int" else float
        named = self.word(value)
        if named is not None:
            return named
        try:
            if isinstance(value, bool):
                raise TypeError
            if kind is int and isinstance(value, float) and not value.is_integer():
                raise TypeError
            v = kind(float(value)) if kind is int else kind(value)
        except (TypeError, ValueError, OverflowError):
            raise FairsplineError(
                f"{where} must be {'an integer' if kind is int else 'a number'}, not {value!r}"
            ) from None
        if kind is float and not (v == v and abs(v) != float("inf")):
            raise FairsplineError(f"{where} must be a finite number, not {value!r}")
        unit = " " + self.unit if self.unit else ""
        if self.minimum is not None and v < self.minimum:
            raise FairsplineError(f"{where} is {v}; it must be at least {self.minimum}{unit}")
        if self.maximum is not None and v > self.maximum:
            raise FairsplineError(f"{where} is {v}; it must be at most {self.maximum}{unit}")
        return v

    def _check_path(self, value, where):
        items = list(value) if isinstance(value, (list, tuple)) else [value]
        out = []
        for v in items:
            if v is None or v == "":
                continue
            if not isinstance(v, (str, os.PathLike)):
                raise FairsplineError(f"{where} must be a file name, not {v!r}")
            v = os.fspath(v)
            ext = os.path.splitext(v)[1].lower()
            if self.formats and ext not in self.formats:
                raise FairsplineError(
                    f"{where}: {v}: cannot write {ext or '(no extension)'!r} files; give a name "
                    f"ending in one of {', '.join(self.formats)}"
                )
            out.append(v)
        if self.multiple:
            return tuple(out)
        if len(out) > 1:
            raise FairsplineError(f"{where} takes one file name, not {len(out)}")
        return out[0] if out else ""


class _Summary(string.Formatter):
    """str.format for success lines: a missing or None value reads n/a, whatever its format."""

    def get_value(self, key, args, kwargs):
        return kwargs.get(key) if isinstance(key, str) else super().get_value(key, args, kwargs)

    def format_field(self, value, spec):
        return "n/a" if value is None else super().format_field(value, spec)


@dataclass(frozen=True)
class Filter:
    """One filter: pymeshlab verb ``name``, MeshLab menu entry and classes, info text, parameters."""

    name: str
    menu_name: str
    meshlab_class: tuple
    info: str
    params: tuple
    run: str  # "module:function" taking (mesh dict, **params) and returning a result dict
    outputs: tuple = field(default=("mesh",))
    command: str = ""  # the CLI sub-command (default: the name's last word)
    #: what the fit is, for the files beyond the layers: "surface" (a spline file, a CAD surface),
    #: "curve" (a CAD curve) or "" (none)
    spline: str = ""
    #: the main layer is edges (a curve): no STL, whose files hold triangles only
    edges: bool = False
    #: the PNG a door draws: "mesh" (a render of the main layer), "curve" (the paper's curve plot), "fill"
    #: (the mesh with its patches coloured and the open holes marked), "" none
    render: str = "mesh"
    #: the CLI's success line after "wrote OUTPUT: " (:meth:`describe`); a measure ``summary`` overrides it
    summary: str = "{vertices:,} vertices, {faces:,} faces"
    #: the main layer's face quality marks the faces each hole's patch added (hole number + 1)
    face_marks: bool = False
    #: ``fairspline batch`` runs it
    batch: bool = True
    #: the parameters a dialog shows up front; the others are advanced (MeshLab 2025.07 folds them
    #: away under its "show advanced parameters" button), so a parameter added later starts there
    #: and the dialog keeps fitting a small screen.  Empty: every parameter is up front.
    basic: tuple = ()
    #: parameters of the command line (and the Python API) only: a grid bigger than one machine, fitted
    #: tile by tile on a cluster (``tile``, ``scheduler``).  A MeshSet's layer is in memory already, so
    #: they are not parameters of the filter a MeshSet runs: MeshLab's dialog, pymeshlab and the batch
    #: door do not show them (:func:`catalogue_json` and :attr:`params` leave them out);
    #: :func:`check_cli_params` checks them.
    cli_params: tuple = ()

    def describe(self, measures, layer):
        """The success line's account of a result, from :attr:`summary` (or the measure ``summary``).

        Parameters
        ----------
        measures : dict
            The job's measures.
        layer : dict
            The main layer's entry of the report (``vertices``, ``faces``).

        Returns
        -------
        str
        """
        if measures.get("summary"):  # the fill filter and mode=fill: holes closed, not segments
            return measures["summary"]
        fields = dict(measures, vertices=layer.get("vertices", 0), faces=layer.get("faces", 0))
        for k in ("segments", "grid_shape"):  # "? x ?" where a result has no such numbers
            if fields.get(k) is None:
                fields[k] = ["?", "?"]
        return _Summary().vformat(self.summary, (), fields)

    def is_advanced(self, p):
        """Whether the parameter ``p`` (a :class:`Param` or its name) is folded away in a dialog.

        Parameters
        ----------
        p : Param or str

        Returns
        -------
        bool
        """
        name = p if isinstance(p, str) else p.name
        self.param(name)  # a KeyError for a parameter the filter does not have
        return bool(self.basic) and name not in self.basic

    @property
    def short(self):
        """The CLI sub-command (``fairspline <short>``) and the short name :func:`get` accepts."""
        return self.command or self.name.split("_")[-1]

    def param(self, name):
        """The parameter called ``name``.

        Parameters
        ----------
        name : str

        Returns
        -------
        Param
        """
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)

    def defaults(self):
        """Every parameter's default.

        Returns
        -------
        dict of str to object
        """
        return {p.name: p.default for p in self.params}

    def runner(self):
        """The function that runs the filter on plain arrays (imported on first use).

        Returns
        -------
        callable
            ``(scan dict, progress=None, **params) -> {"layers": [...], "measures": {...}}``.
        """
        module, func = self.run.split(":")
        return getattr(importlib.import_module(module, __package__), func)


def _grid_params():
    return (
        Param(
            "grid",
            "enum",
            "auto",
            "How scan vertices become a rectangular parameter grid: auto picks "
            "camera for range maps with a camera lattice, order for PTX/organised clouds, else plane.",
            label="Grid strategy",
            choices=_default_first(STRATEGIES, "auto"),
        ),
        Param(
            "width",
            "int",
            0,
            "Columns of an organised scan for grid=order (0: from the file header or guessed from the vertex order).",
            label="Grid width",
            unit="cells",
            minimum=0,
            maximum=10**6,
        ),
        Param(
            "cell_size",
            "float",
            0.0,
            "Bin size for grid=plane/cylinder (0: the median spacing of neighbouring vertices).",
            label="Cell size",
            unit="mesh units",
            minimum=0.0,
        ),
        Param(
            "min_island",
            "int",
            200,
            "Connected pieces of measured cells smaller than this are floating islands: dropped and counted.",
            label="Minimum island",
            unit="cells",
            minimum=0,
        ),
        Param(
            "steps",
            "enum",
            "trim",
            "Occlusion steps, where measured lattice neighbours jump in depth far beyond the spacing "
            "(over 6 local spacings, 2 more per missing cell between them, plus 6 noise widths): trim "
            "cuts the surface there, as the scanner's own triangulation does; bridge keeps one sheet "
            "across them (closes the shadows). Height fields (DEMs) have no occlusion and are never cut.",
            label="Occlusion steps",
            choices=("trim", "bridge"),
        ),
    )


#: the extensions of fairspline.io.cad.CAD_FORMATS (kept here so the catalogue imports no numeric code;
#: tests/io/test_cad_errors.py checks they agree)
CAD_EXTENSIONS = (".step", ".stp", ".iges", ".igs", ".3dm")
CAD_UNITS = ("mm", "cm", "m", "um", "in", "ft")


def _cad_params(what):
    return (
        Param(
            "cad",
            "path",
            "",
            f"Also write {what} for CAD, by the extension: STEP (.step, .stp), IGES (.iges, "
            ".igs) or Rhino (.3dm); repeatable on the command line. Needs pip install fairspline[cad].",
            label="CAD file",
            formats=CAD_EXTENSIONS,
            multiple=True,
        ),
        Param(
            "cad_units",
            "enum",
            "mm",
            "Length unit of the scan, written into the CAD file (coordinates are written as they are, not scaled).",
            label="CAD units",
            choices=CAD_UNITS,
        ),
    )


def _fit_params(
    tolerance_help,
    adp_default=True,
    alpha_default=1.0,
    adp_help="Insert additional data points where data is lacking (off: the plain fit, for comparison).",
):
    return (
        Param(
            "tolerance",
            "float",
            0.0,
            tolerance_help,
            label="Tolerance",
            unit="mesh units",
            minimum=0.0,
            words=(("auto", 0.0),),
        ),
        Param(
            "alpha",
            "float",
            alpha_default,
            "Stretching weight of the energy (paper eq. 1; the paper uses 1)."
            + (
                " 0 by default for curves: in a smoothing fit stretching shortens the curve and adds inflections."
                if alpha_default == 0.0
                else " Small by default for surfaces: stretching makes filled holes sag (BENCHMARKS.md, Holes)."
                if alpha_default != 1.0
                else ""
            ),
            label="Alpha",
            minimum=0.0,
        ),
        Param("beta", "float", 1.0, "Bending weight of the energy (paper eq. 1).", label="Beta", minimum=0.0),
        Param(
            "parameterization",
            "enum",
            "chord",
            "How gaps are measured to place the additional data points (paper Fig. 2).",
            label="Parameterization",
            choices=_default_first(PARAMETERIZATIONS, "chord"),
        ),
        Param("adp", "bool", adp_default, adp_help, label="Additional data points"),
        Param("degree", "int", 3, "Degree of the B-spline.", label="Degree", minimum=2, maximum=5),
        Param(
            "smoothing",
            "enum",
            "auto",
            "How an approximation meets the tolerance: auto fairs the measured "
            "data too (penalised least squares: enough segments to resolve the data, then the energy's weight "
            "lambda that brings the RMS to the tolerance); paper is the paper's least number of segments, "
            "where only the inserted points are faired.",
            label="Smoothing",
            choices=_default_first(SMOOTHING, "auto"),
        ),
        Param(
            "robust",
            "bool",
            True,
            "Reject samples the fit cannot explain within the noise (spikes, mixed pixels, outlier points): "
            "they become unknowns filled by the energy, are counted in the report, and the input is never "
            "changed. Applies to smoothed approximations; interpolation and smoothing=paper fit every sample.",
            label="Robust (reject outliers)",
        ),
    )


SURFACE = Filter(
    name="generate_fair_bspline_surface",
    menu_name="Fair B-spline Surface from Scan Grid",
    meshlab_class=("RangeMap", "Remeshing", "VertexColoring"),
    info=(
        "Fits a fair B-spline surface to a digitized scan grid (Vassilev, Fair B-spline interpolation and "
        "approximation by insertion of additional data points). The scan is resampled into a rectangular "
        "parameter grid; missing cells and sparse gaps become unknown data points chosen to minimise a "
        "stretching-and-bending energy. The surface is tessellated over the scan's footprint (holes and "
        "cracks filled, small floating islands dropped) and coloured by its exact curvature, which is "
        "also stored in vertex quality and per-vertex attributes."
    ),
    params=_grid_params()
    + (
        Param(
            "mode",
            "enum",
            "approximate",
            "approximate: least segments meeting the tolerance; "
            "interpolate: pass through every measured sample; fill: keep every measured vertex and its "
            "faces and patch only the holes and cracks (the surface interpolates the measured cells).",
            label="Mode",
            choices=("approximate", "interpolate", "fill"),
        ),
    )
    + _fit_params(
        "Bound on the RMS distance from measured samples to the surface (auto, or 0: the scan's "
        "noise estimated from lattice differences, reported as noise). Ignored when segments are given.",
        adp_default=False,
        alpha_default=0.01,
        adp_help="Also insert whole rows and columns of data points where the grid has genuinely sparse "
        "rows or columns (the robust rule: not from depth jumps or noise; paper section 3; missing cells "
        "are always unknowns). Off by default for camera scans, whose rows are evenly spaced in the "
        "image (face000: 17 rows and 42 columns at grazing bands).",
    )
    + (
        Param(
            "segments_u",
            "int",
            0,
            "Segments along the grid rows (0: least number meeting the tolerance).",
            label="Segments u",
            minimum=0,
            maximum=100000,
        ),
        Param(
            "segments_v",
            "int",
            0,
            "Segments along the grid columns (0: least number meeting the tolerance).",
            label="Segments v",
            minimum=0,
            maximum=100000,
        ),
        Param(
            "energy",
            "enum",
            "thin-plate",
            "Energy that decides the surface where data is missing: "
            "thin-plate (Celniker-Gossard; fills noisy and real scans best in BENCHMARKS.md) or paper "
            "(the product functional, eq. 16; best on smooth noise-free sheets).",
            label="Energy",
            choices=_default_first(ENERGIES, "thin-plate"),
        ),
        Param(
            "anisotropy",
            "float",
            1.0,
            "Against scanner stripes (noise correlated along one grid direction): the ratio of the bending "
            "weight along the grid columns to that along the rows, in smoothed approximations (1: the isotropic "
            "energy); 0 (auto) takes the ratio of the noise variances that lattice differences along the columns "
            "and along the rows see, so the direction across the stripes bends more.",
            label="Anisotropy (stripes)",
            minimum=0.0,
            words=(("auto", 0.0),),
        ),
        Param(
            "resolution",
            "float",
            1.0,
            "Tessellation density relative to the parameter grid (1: one vertex per grid cell).",
            label="Resolution",
            unit="x grid",
            minimum=0.05,
            maximum=16.0,
        ),
        Param(
            "curvature",
            "enum",
            "mean",
            "Curvature field shown in vertex colour and quality.",
            label="Curvature",
            choices=(*_default_first(CURVATURE_FIELDS, "mean"), "none"),
        ),
        Param(
            "percentile",
            "float",
            2.0,
            "Robust colour range: clip the curvature at this percentile and its complement.",
            label="Colour percentile",
            unit="%",
            minimum=0.0,
            maximum=49.0,
        ),
        Param(
            "inserted_layer",
            "bool",
            False,
            "Also add a point layer with the inserted data points.",
            label="Add inserted points layer",
        ),
        Param(
            "rejected_layer",
            "bool",
            False,
            "Also add a point layer with the samples the robust fit rejected (at their measured positions).",
            label="Add rejected samples layer",
        ),
        Param(
            "control_net_layer", "bool", False, "Also add a layer with the control net.", label="Add control net layer"
        ),
        Param(
            "max_memory",
            "float",
            0.0,
            "Refuse solves estimated to need more memory than this; a "
            "tolerance search stays within it (0: the memory available).",
            label="Memory limit",
            unit="MB",
            minimum=0.0,
        ),
    )
    + _cad_params("the fair surface as a B-spline face trimmed to the scan's footprint"),
    run=".pipeline:run_surface",
    outputs=("mesh", "inserted", "control_net"),
    spline="surface",
    summary="{vertices:,} vertices, {faces:,} faces, {segments[0]} x {segments[1]} segments, rms {rms_error:.3g}",
    basic=("grid", "mode", "tolerance", "resolution", "curvature", "cad"),
    cli_params=(
        Param(
            "tile",
            "int",
            0,
            "Fit a height field bigger than memory (.npy, .zarr, GeoTIFF) tile by tile, each tile this many "
            "cells a side plus an overlap chosen from the decay of the fit's influence; the tiles' control "
            "points make one seamless control net (0: the whole grid at once).",
            label="Tile",
            unit="cells",
            minimum=0,
            maximum=10**6,
        ),
        Param(
            "scheduler",
            "text",
            "",
            "With --tile: run the tiles on this dask.distributed scheduler, e.g. tcp://127.0.0.1:8786 "
            "(default: one after another in this process, in bounded memory).",
            label="Scheduler",
        ),
        Param(
            "penalty",
            "float",
            0.0,
            "With --tile and --mode approximate: the energy's weight lambda of the penalised least-squares "
            "fit, per cell (0: plain least squares on the given segments).",
            label="Penalty",
            minimum=0.0,
        ),
    ),
)

CURVE = Filter(
    name="generate_fair_bspline_curve",
    menu_name="Fair B-spline Curve from Polyline",
    meshlab_class=("MeshCreation", "VertexColoring"),
    info=(
        "Fits a fair B-spline curve to an ordered polyline: the edges of an edge layer, the vertex order of "
        "a point layer, or the longest boundary loop of a mesh. Additional data points are inserted where "
        "the points are sparse and chosen to minimise a stretching-and-bending energy (Vassilev). Adds an "
        "edge layer with the curve, its curvature in vertex quality and colour."
    ),
    params=(
        Param(
            "source",
            "enum",
            "auto",
            "Which polyline: auto (the edges, else the longest boundary loop, else "
            "the vertex order of points that are in polyline order; a closed mesh or a point cloud is an "
            "error), or that source alone (vertex_order: the points in file order).",
            label="Source",
            choices=("auto", "edges", "vertex_order", "boundary"),
        ),
        Param(
            "mode",
            "enum",
            "interpolate",
            "interpolate: through every point; approximate: least segments meeting the tolerance.",
            label="Mode",
            choices=("interpolate", "approximate"),
        ),
        Param(
            "dof",
            "enum",
            "adp",
            "Degrees of freedom of the energy, for mode=interpolate: adp (additional data points inserted "
            "where the points are sparse, Vassilev's scheme) or acp (additional control points: three "
            "segments per interval, every control point free; the paper's baseline).",
            label="Degrees of freedom",
            choices=_default_first(DOFS, "adp"),
        ),
    )
    + _fit_params(
        "Bound on the RMS distance from the points to the curve, for mode=approximate (auto, or 0: "
        "the points' noise estimated from their differences).",
        alpha_default=0.0,
    )
    + (
        Param(
            "segments",
            "int",
            0,
            "Segments of the approximating curve (0: least meeting the tolerance).",
            label="Segments",
            minimum=0,
            maximum=10**7,
        ),
        Param(
            "samples", "int", 16, "Output vertices per segment.", label="Samples per segment", minimum=1, maximum=1000
        ),
        Param(
            "percentile",
            "float",
            2.0,
            "Robust colour range percentile.",
            label="Colour percentile",
            unit="%",
            minimum=0.0,
            maximum=49.0,
        ),
    )
    + _cad_params("the fair curve as a B-spline curve"),
    run=".pipeline:run_curve",
    outputs=("curve",),
    spline="curve",
    edges=True,
    render="curve",
    summary="a curve of {segments} segments through {points} points ({source}, {inserted} inserted), "
    "{vertices:,} vertices, rms {rms_error:.3g}",
    basic=("source", "mode", "tolerance", "samples", "cad"),
)

GRID = Filter(
    name="generate_scan_parameter_grid",
    menu_name="Scan Parameter Grid",
    meshlab_class=("RangeMap",),
    info=(
        "Resamples a scan into the rectangular parameter grid the fair B-spline filters use, and adds it as "
        "a mesh layer: one vertex per grid cell, measured cells with quality 1, missing cells (filled by "
        "the surface filter) with quality 0. Shows how the camera lattice, vertex order or planar and "
        "cylindrical binning read the scan."
    ),
    params=_grid_params(),
    run=".pipeline:run_grid",
    outputs=("grid",),
    render="",
    batch=False,
    summary="the {grid_shape[0]} x {grid_shape[1]} parameter grid ({grid_strategy}): {measured_cells:,} measured "
    "and {filled_samples:,} filled cells, {vertices:,} vertices",
)

FILL = Filter(
    name="meshing_close_holes_fair_bspline",
    menu_name="Close Holes with Fair B-spline Patches",
    meshlab_class=("Remeshing",),
    info=(
        "Closes the holes of a triangle mesh with fair B-spline patches and keeps every vertex and face of "
        "the mesh as it is. For each hole, the rim and a few rings of faces around it are resampled as a "
        "height field over a local plane; the cells inside the hole are unknown data points chosen to "
        "minimise a stretching-and-bending energy (Vassilev's fair interpolation), so the patch continues "
        "the surrounding surface smoothly. The patch is tessellated at the rim's edge length and stitched "
        "to the rim vertices exactly. A flat hole is closed in its plane; where the surroundings are no "
        "height field over any plane (a tube, a fold), a refined triangulation of the hole is faired "
        "instead (Liepa's scheme). Rims that touch at a vertex are split and closed hole by hole. A hole "
        "larger than the limits, or an open surface's outer border, is left open, with the reason in "
        "the results."
    ),
    params=(
        Param(
            "max_hole_edges",
            "int",
            0,
            "Largest hole to close, in boundary edges (0: no limit).",
            label="Max hole edges",
            unit="edges",
            minimum=0,
        ),
        Param(
            "max_hole_size",
            "float",
            25.0,
            "Largest hole to close: the rim's diameter as a share of the "
            "mesh's bounding-box diagonal (0: no limit). An open surface's outer border is larger and "
            "stays open.",
            label="Max hole size",
            unit="% of diagonal",
            minimum=0.0,
            maximum=1000.0,
        ),
        Param(
            "rings",
            "int",
            2,
            "Rings of faces around each hole that the patch interpolates; it meets "
            "them with continuous tangent and curvature.",
            label="Rings",
            unit="rings",
            minimum=1,
            maximum=50,
        ),
        # as the surface filter's, with the defaults pinned: the patches were measured with these (BENCHMARKS.md)
        dataclasses.replace(SURFACE.param("energy"), default="thin-plate"),
        dataclasses.replace(
            SURFACE.param("alpha"),
            default=0.01,
            help="Stretching weight of the energy (paper "
            "eq. 1), per cell of the hole's local grid (0.75 x the rings' edge length). Small: "
            "stretching flattens the patch (alpha = 0.1 doubles the error on pymeshlab's bunny; "
            "0 is the pure thin plate).",
        ),
        dataclasses.replace(SURFACE.param("beta"), default=1.0),
        dataclasses.replace(SURFACE.param("degree"), default=3),
        Param(
            "resolution",
            "float",
            1.0,
            "Patch vertex spacing relative to the rim's mean edge length "
            "(1: the rim's own edge length; 2: twice as dense).",
            label="Resolution",
            unit="x rim",
            minimum=0.1,
            maximum=10.0,
        ),
        Param(
            "select_patch",
            "bool",
            True,
            "Select the patch faces in the new layer (as MeshLab's Close "
            "Holes does); they also have face quality = hole number.",
            label="Select patch faces",
        ),
        dataclasses.replace(
            SURFACE.param("curvature"),
            default="none",
            help="Colour the patch vertices by this curvature of their B-spline (vertex "
            "quality too; the mesh's own vertices stay grey), or none.",
        ),
        SURFACE.param("percentile"),
    ),
    run=".holes:run_fill",
    command="fill",
    face_marks=True,
    basic=("max_hole_edges", "max_hole_size", "rings", "resolution", "select_patch", "curvature"),
    render="fill",
)

FILTERS = (SURFACE, CURVE, GRID, FILL)


def get(name):
    """The filter called ``name``.

    Parameters
    ----------
    name : str
        The pymeshlab verb (``generate_fair_bspline_surface``) or the CLI sub-command (``surface``).

    Returns
    -------
    Filter
    """
    for f in FILTERS:
        if name in (f.name, f.short):
            return f
    raise FairsplineError(f"unknown filter {name!r}; choose one of {', '.join(f.name for f in FILTERS)}")


#: the checked parameters that the engine's fits take as they are (interpolate_* and approximate_*)
FIT_OPTIONS = ("alpha", "beta", "parameterization", "adp", "energy", "degree")


def fit_options(p):
    """The engine's keyword arguments from a filter's checked parameters.

    Parameters
    ----------
    p : dict
        The parameters as :func:`check_params` returns them.

    Returns
    -------
    dict
        Those of :data:`FIT_OPTIONS` the filter has (the curve filter has no energy, the hole filler no
        parameterization or adp), by name.
    """
    return {k: p[k] for k in FIT_OPTIONS if k in p}


def check_params(filt, params):
    """Fill defaults and validate ``params`` for ``filt``, as every door does before any work.

    Parameters
    ----------
    filt : Filter
    params : dict
        Parameter values by name; unknown names are an error, so a typo is not silently ignored.

    Returns
    -------
    dict
        Every parameter of ``filt``, converted (:meth:`Param.check`) or defaulted.
    """
    known = {p.name: p for p in filt.params}
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise FairsplineError(f"{filt.name}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(known)}")
    out = filt.defaults()
    for k, v in params.items():
        out[k] = known[k].check(v, filt.name)
    return out


def check_cli_params(filt, params):
    """Fill defaults and validate the command-line-only parameters (:attr:`Filter.cli_params`).

    Parameters
    ----------
    filt : Filter
    params : dict
        Values by name; a name that is not one of them is an error.

    Returns
    -------
    dict
        Every one of ``filt.cli_params``, converted or defaulted.
    """
    known = {p.name: p for p in filt.cli_params}
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise FairsplineError(f"{filt.name}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(known)}")
    out = {p.name: p.default for p in filt.cli_params}
    for k, v in params.items():
        out[k] = known[k].check(v, filt.name)
    return out


def catalogue_json():
    """The catalogue as JSON, for the C++ bridge's code generator and for drift tests.

    Returns
    -------
    str
        A list of filters with their parameters (type, default, help, label, unit, choices, range).
    """
    return json.dumps(
        [
            {
                "name": f.name,
                "menu_name": f.menu_name,
                "meshlab_class": list(f.meshlab_class),
                "info": f.info,
                "outputs": list(f.outputs),
                "params": [
                    {
                        "name": p.name,
                        "type": p.type,
                        "default": p.default,
                        "help": p.help,
                        "label": p.label or p.name,
                        "unit": p.unit,
                        "choices": list(p.choices),
                        "minimum": p.minimum,
                        "maximum": p.maximum,
                        "formats": list(p.formats),
                        "multiple": p.multiple,
                        "advanced": f.is_advanced(p),
                    }
                    for p in f.params
                ],
            }
            for f in FILTERS
        ],
        indent=1,
    )


if __name__ == "__main__":
    print(catalogue_json())

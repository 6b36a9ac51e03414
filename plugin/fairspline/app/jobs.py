# SPDX-License-Identifier: GPL-3.0-or-later
"""The one job runner: every door runs a catalogue filter through it, so every door gives the same result.

Two units of work:

* :func:`run_scan` runs a filter on a scan dict in memory and returns its layers and measures (the
  pymeshlab door adds the layers to a MeshSet; the door-equality test compares them);
* :func:`run_file` does the whole file job, read -> run -> write: the parameters and every output are
  checked before any work, the layers are written under one naming rule (:func:`layer_paths`), and the
  mesh, its extra layers, the spline, the PNG and the report (:func:`report`) appear together or not at
  all (:func:`fairspline.io.staged_outputs`).  The CLI, the batch runner (local and Dask) and the MeshLab
  bridge call it.

The surface and curve filters' ``cad`` parameter names files the job writes besides the layers (STEP,
IGES, 3dm: :mod:`fairspline.io.cad`); both units of work check them before the fit and write them after
it, :func:`run_file` together with its other outputs.

Warnings raised while a job runs never reach stderr as Python prints them (file, line, source line).
They are collected as one-line ``notices`` (:class:`~fairspline.core.errors.FairsplineWarning`: the input
was repaired, a result is doubtful) and ``warnings`` (anything else, e.g. numpy's RuntimeWarning) and go
into the result and the report; each door shows the notices its own way.
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings

from ..core.errors import FairsplineError, FairsplineWarning
from . import catalogue as filters

__all__ = ["run_scan", "run_file", "run_tiled_file", "layer_paths", "report", "demo"]


# ----------------------------------------------------------------------------- warnings -> notices


@contextlib.contextmanager
def _collect_warnings(notices, others):
    """Record every warning raised inside the block as one line: FairsplineWarnings in ``notices``,
    the rest (with where they came from) in ``others``; a repeated one once, with its count, and not
    again if the lists already hold it (a render recomputing what the fit warned about)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            counts = {}
            for w in caught:
                text = " ".join(str(w.message).split())
                if issubclass(w.category, FairsplineWarning):
                    key = (True, text)
                else:
                    where = os.path.join(*os.path.normpath(w.filename).split(os.sep)[-2:]) if w.filename else "?"
                    key = (False, f"{w.category.__name__}: {text} ({where}:{w.lineno})")
                counts[key] = counts.get(key, 0) + 1
            for (ours, text), n in counts.items():
                target = notices if ours else others
                if not any(t == text or t.startswith(text + " (") for t in target):  # once per job
                    target.append(text if n == 1 else f"{text} ({n} times)")


def _one_blas_thread():
    """BLAS on one thread while a filter runs: a matrix product's last bits depend on how many threads
    shared it, so two doors (processes with different thread pools: a CLI, a Dask worker, a pymeshlab
    session) gave meshes differing in the last bits; and the fits' products are of a size where a
    second thread costs more than it gains on a busy machine (face000 at tolerance 0.1: fit 1.4 s on one
    thread, 4.1 s on two, BENCHMARKS.md)."""
    from threadpoolctl import threadpool_limits

    # threadpoolctl limits the BLAS libraries loaded when it is entered, and the numeric core imports
    # scipy only when a fit first needs it: load scipy's BLAS first, unless the environment tells every
    # BLAS that loads later to use one thread (the command line does), so that a fill that needs no
    # solve (flat holes, holes too small for new vertices) never pays scipy's start-up (some 200 ms)
    if not all(os.environ.get(v) == "1" for v in ONE_THREAD_ENV):
        import scipy.linalg  # noqa: F401 - scipy's own BLAS, which the fits use, loaded before the limit
    return threadpool_limits(limits=1, user_api="blas")


#: the variables that make OpenBLAS, MKL and BLIS start with one thread when they load
ONE_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def _filter(filt):
    return filt if isinstance(filt, filters.Filter) else filters.get(filt)


def _cad_paths(filt, checked, inputs, overwrite):
    """The ``cad`` files asked for, refused before any work (extension, existing file, input, missing
    library)."""
    paths = list(checked.get("cad") or ())
    if paths:
        _one_spline(checked, "to write for CAD", "drop cad")
        from ..io.cad import check_cad_output

        for path in paths:
            check_cad_output(path, overwrite=overwrite, input_paths=inputs)
    return paths


def _one_spline(checked, what, remedy):
    """Refuse a request for the one spline the fit makes when ``mode=fill`` makes none."""
    if checked.get("mode") == "fill":
        raise FairsplineError(
            f"mode=fill makes no one spline surface {what} (it solves one window per gap); {remedy} or use "
            "mode=interpolate or approximate"
        )


def _write_cad(filt, result, paths, inputs, overwrite, into=None):
    """Write the fit of ``result`` to the ``cad`` files ``paths`` (into the staged files ``into`` if
    given); the measures record them."""
    from ..io import cad

    m, fit = result["measures"], result["fit"]
    kw = dict(
        units=result["params"]["cad_units"],
        tolerance=m.get("tolerance"),
        rms_error=m.get("rms_error"),
        overwrite=overwrite,
        input_paths=inputs,
        into=into,
    )
    if filt.spline == "surface":
        cad.write_surface_cad(paths, fit.surface, footprint=result.get("footprint"), parameters=fit.parameters, **kw)
    else:
        cad.write_curve_cad(paths, fit.curve, **kw)
    m["cad"] = [os.fspath(p) for p in paths]


# ----------------------------------------------------------------------------- in memory


@contextlib.contextmanager
def _degenerate_is_bad_input():
    """A singular or non-convergent linear system that a stage did not foresee comes from the data (points
    that coincide or line up, a vertex far from the rest, a grid one cell wide): one line saying so."""
    from numpy.linalg import LinAlgError

    try:
        yield
    except LinAlgError as e:
        raise FairsplineError(
            f"the data is degenerate: a linear system of the fit is singular ({e}); check for coincident or "
            "collinear points, a stray vertex far from the rest, or a grid only one cell wide"
        ) from None


def run_scan(filt, scan, params=None, *, progress=None, overwrite=False, input_paths=(), write_cad=True):
    """Run a catalogue filter on a scan dict: the in-memory unit of work of every door.

    Parameters
    ----------
    filt : Filter or str
        A filter of :mod:`fairspline.app.catalogue`, or its name (``generate_fair_bspline_surface``) or
        short name (``surface``).
    scan : dict
        The scan, as :func:`fairspline.io.read_scan` returns it (``vertices``, optional ``faces``,
        ``edges``, ``camera``, ``shape``, ``heightfield``).
    params : dict, optional
        The filter's parameters by catalogue name; missing ones take their defaults.
    progress : callable, optional
        ``progress(fraction, text)`` with ``fraction`` in [0, 1].
    overwrite, input_paths
        The output policy (:func:`fairspline.io.check_output`) of the ``cad`` files the parameters name.
    write_cad : bool
        Write the ``cad`` files (after checking them before the fit); :func:`run_file` writes them itself,
        with its other outputs.

    Returns
    -------
    dict
        ``filter`` (name), ``params`` (checked, defaults filled), ``layers`` (the pipeline's layer
        dicts: ``name``, ``vertices``, ``faces``/``edges``, ``vertex_colors``, ``vertex_quality``,
        ``attributes``...; the first is the main result), ``measures`` (plain JSON-able data),
        ``notices`` and ``warnings`` (one line each), ``seconds``, and the raw ``fit`` (and ``points``
        for curves) for renders.

    Raises
    ------
    FairsplineError
        Bad parameters, or a scan the filter cannot use; nothing was changed.
    """
    from ..io import jsonable

    filt = _filter(filt)
    checked = filters.check_params(filt, dict(params or {}))
    cad_paths = _cad_paths(filt, checked, list(input_paths), overwrite)
    notices, others = [], []
    t0 = time.perf_counter()
    with _collect_warnings(notices, others), _one_blas_thread(), _degenerate_is_bad_input():
        result = filt.runner()(scan, progress=progress, **checked)
    if not isinstance(result, dict) or not isinstance(result.get("layers"), (list, tuple)) or not result["layers"]:
        raise RuntimeError(f"{filt.run} returned {type(result).__name__}, not a dict with a non-empty 'layers' list")
    out = dict(result)
    out.update(
        filter=filt.name,
        params=jsonable(checked),
        layers=list(result["layers"]),
        measures=jsonable(result.get("measures") or {}),
        notices=notices,
        warnings=others,
    )
    if cad_paths and write_cad:
        with _collect_warnings(notices, others):
            _write_cad(filt, out, cad_paths, list(input_paths), overwrite)
    out["seconds"] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------- files


def layer_paths(output, layers):
    """The file of each layer: the first is ``output``; the next ones go beside it as
    ``<stem>_<layer name><ext>`` (``.ply`` for layers without faces: points and edges).

    Parameters
    ----------
    output : str
        The main output file.
    layers : list of dict
        The layers, each with a ``name``.

    Returns
    -------
    list of str
        One path per layer, all different.
    """
    output = os.fspath(output)
    stem, ext = os.path.splitext(output)
    paths = [output]
    for k, layer in enumerate(layers[1:], 1):
        name = "".join(c if c.isalnum() or c in "-_" else "_" for c in str(layer.get("name") or k))
        path = f"{stem}_{name}{ext if layer.get('faces') is not None else '.ply'}"
        while path in paths:
            path = f"{os.path.splitext(path)[0]}_{k}{os.path.splitext(path)[1]}"
        paths.append(path)
    return paths


def _layer_counts(layer):
    import numpy as np

    def rows(a, width):
        return 0 if a is None else int(np.size(a)) // width

    return {
        "vertices": rows(layer.get("vertices"), 3),
        "faces": rows(layer.get("faces"), 3),
        "edges": rows(layer.get("edges"), 2),
    }


def _write_layer(path, layer, inputs):
    from ..io import write_mesh

    try:
        write_mesh(
            path,
            layer["vertices"],
            layer.get("faces"),
            vertex_colors=layer.get("vertex_colors"),
            vertex_quality=layer.get("vertex_quality"),
            attributes=layer.get("attributes"),
            edges=layer.get("edges"),
            overwrite=True,
            input_paths=inputs,
        )
    except KeyError:
        raise FairsplineError(f"layer {layer.get('name')!r} has no vertices") from None


def report(result, input_path, output, paths, seconds):
    """The job's report, as :func:`run_file` writes it (``--report``; the MeshLab bridge's protocol).

    Parameters
    ----------
    result : dict
        What :func:`run_scan` returned.
    input_path, output : str
        The scan read and the main output written.
    paths : list of str
        The file of each layer (:func:`layer_paths`).
    seconds : float
        Wall-clock time of the job.

    Returns
    -------
    dict
        ``filter``, ``input``, ``output``, ``params``, ``layers`` (per layer: ``name``, ``file`` (its
        name, in the output's folder), ``vertices``, ``faces``, ``edges``), ``measures``, ``notices``,
        ``warnings`` and ``seconds``; plain JSON data.
    """
    layers = [
        dict(name=str(layer.get("name") or f"layer {k}"), file=os.path.basename(p), **_layer_counts(layer))
        for k, (layer, p) in enumerate(zip(result["layers"], paths))
    ]
    return {
        "filter": result["filter"],
        "input": os.fspath(input_path),
        "output": os.fspath(output),
        "params": result["params"],
        "layers": layers,
        "measures": result["measures"],
        "notices": list(result["notices"]),
        "warnings": list(result["warnings"]),
        "seconds": round(float(seconds), 4),
    }


def _render(filt, path, result):
    from ..io import render

    if filt.render == "curve":
        render.plot_curve(path, result["points"], result["fit"], percentile=result["params"]["percentile"])
    elif filt.render == "fill":
        from .holes import fill_picture

        picture = fill_picture(result)
        render.render_meshes(path, [picture], view=picture.pop("view"))
    else:
        render.render_meshes(path, [dict(result["layers"][0], title=f"fair B-spline, {_title(result)}")])


def run_file(
    filt,
    input_path,
    output,
    *,
    params=None,
    report_path=None,
    png=None,
    spline=None,
    overwrite=False,
    cad_overwrite=None,
    progress=None,
    renders=(),
    grid_params=None,
):
    """Read a scan, run a filter on it and write its layers and report: the whole file job.

    Parameters
    ----------
    filt : Filter or str
        The catalogue filter (or its name).
    input_path : str
        The scan (any format of :data:`fairspline.io.SCAN_FORMATS`).
    output : str
        The main layer's mesh file (.ply, .obj, .stl); the other layers go beside it
        (:func:`layer_paths`).
    params : dict, optional
        The filter's parameters by catalogue name.
    report_path, png, spline : str, optional
        Also write the report (.json, :func:`report`), a rendered PNG, and (surface filter) the spline
        (.npz).
    overwrite : bool
        Replace existing outputs; without it an existing output is an error
        (:class:`fairspline.io.OutputExistsError`) raised before any work.
    cad_overwrite : bool, optional
        The same for the ``cad`` files the parameters name (default: ``overwrite``); the MeshLab bridge,
        whose other outputs are its own temporary files, keeps the user's existing CAD files.
    progress : callable, optional
        ``progress(fraction, text)``, ``fraction`` in [0, 1], at each stage.
    renders : sequence of (path, callable), optional
        More PNGs written with the others: ``callable(tmp_path, result, scan)`` draws into ``tmp_path``.
    grid_params : dict, optional
        The filter's command-line-only parameters (:attr:`~fairspline.app.catalogue.Filter.cli_params`):
        with ``tile``, the input is a height field bigger than memory, fitted tile by tile (on the
        ``scheduler``'s workers if given) by :func:`run_tiled_file`.

    Returns
    -------
    dict
        The report (also written to ``report_path`` if given).

    Raises
    ------
    FairsplineError
        Bad parameters, a bad or unreadable scan, or an output that may not be written; checked before
        the fit where possible.  No output is left half-written or without the others.
    """
    from ..io import check_holds, check_output, read_scan, save_spline, staged_outputs, write_json

    filt = _filter(filt)
    t0 = time.perf_counter()
    say = progress or (lambda fraction, text: None)
    checked = filters.check_params(filt, dict(params or {}))
    grid = filters.check_cli_params(filt, dict(grid_params or {}))
    if grid.get("tile"):
        return run_tiled_file(
            filt,
            input_path,
            output,
            checked,
            grid,
            report_path=report_path,
            png=png,
            spline=spline,
            overwrite=overwrite,
            progress=say,
            given=dict(params or {}),
        )
    if grid.get("scheduler"):
        raise FairsplineError("--scheduler runs the tiles of --tile on a cluster; give --tile too (or use batch)")
    if os.path.splitext(os.fspath(input_path))[1].lower() in (".zarr", ".tif", ".tiff"):
        raise FairsplineError(
            f"{input_path}: a .zarr or GeoTIFF height field is fitted tile by tile; give --tile (e.g. --tile 2048)"
        )
    if spline and filt.spline != "surface":
        raise FairsplineError(f"{filt.name} makes no spline surface to save; a spline file is for the surface filter")
    if spline:
        _one_spline(checked, "to save", "drop the spline file")
    inputs = [input_path]
    wanted = [(output, {})] + [
        (p, {"formats": f}) for p, f in ((report_path, (".json",)), (png, (".png",)), (spline, (".npz",))) if p
    ]
    wanted += [(p, {"formats": (".png",)}) for p, _ in renders]
    for path, kw in wanted:  # refuse bad outputs before any work
        check_output(path, overwrite=overwrite, input_paths=inputs, **kw)
    cad_overwrite = overwrite if cad_overwrite is None else cad_overwrite
    cad_paths = _cad_paths(filt, checked, inputs, cad_overwrite)
    wanted += [(p, {}) for p in cad_paths]
    if png or renders:  # and a missing render extra
        from ..io.render import require_backend

        require_backend(curve=filt.render == "curve" and not renders)
    if filt.edges and os.path.splitext(os.fspath(output))[1].lower() == ".stl":
        raise FairsplineError(f"{output}: STL cannot hold a curve (edges); write .ply or .obj")

    say(0.0, f"reading {os.path.basename(os.fspath(input_path))}")
    notices, others = [], []
    with _collect_warnings(notices, others):
        scan = read_scan(input_path)

    def inner(fraction, text):  # the filter's own progress, inside this job's; its "done" is not ours yet
        if fraction < 1.0:
            say(0.05 + 0.8 * fraction, text)

    result = run_scan(filt, scan, checked, progress=inner, write_cad=False)
    result["notices"][:0], result["warnings"][:0] = notices, others
    paths = layer_paths(output, result["layers"])
    for path in paths[1:]:  # the extra layers' files too, before the first write
        check_output(path, overwrite=overwrite, input_paths=inputs)
    for path, layer in zip(paths, result["layers"]):  # and what each format can hold (STL: triangles only)
        check_holds(path, layer.get("faces"), layer.get("edges"))
    taken = {os.path.abspath(os.fspath(p)) for p, _ in wanted}
    for path in paths[1:]:
        if os.path.abspath(path) in taken:
            raise FairsplineError(
                f"{path}: the {filt.name} layer file would replace another output; choose other output names"
            )

    say(0.85, "writing the result")
    writes = [
        (p, lambda tmp, layer=layer: _write_layer(tmp, layer, inputs)) for p, layer in zip(paths, result["layers"])
    ]
    if spline:
        writes.append((spline, lambda tmp: save_spline(tmp, result["fit"].surface, overwrite=True, input_paths=inputs)))
    if png:
        writes.append((png, lambda tmp: _render(filt, tmp, result)))
    for path, draw in renders:
        writes.append((path, lambda tmp, draw=draw: draw(tmp, result, scan)))
    rep = None
    staged = [p for p, _ in writes] + cad_paths + ([report_path] if report_path else [])
    again = [overwrite] * len(writes) + [cad_overwrite] * len(cad_paths) + [overwrite] * bool(report_path)
    # without overwrite, a file another run wrote since the checks above is refused, not replaced
    with staged_outputs(staged, overwrite=again) as tmps:
        for (_, write), tmp in zip(writes, tmps):
            with _collect_warnings(result["notices"], result["warnings"]):
                write(tmp)
        if cad_paths:  # all CAD files from one trimmed face
            with _collect_warnings(result["notices"], result["warnings"]):
                _write_cad(filt, result, cad_paths, inputs, True, into=tmps[len(writes) : len(writes) + len(cad_paths)])
        if report_path:  # last: it says how long the rest took and what they warned
            rep = report(result, input_path, output, paths, time.perf_counter() - t0)
            write_json(tmps[-1], rep, overwrite=True, input_paths=inputs)
    rep = rep or report(result, input_path, output, paths, time.perf_counter() - t0)
    say(1.0, "done")
    return rep


def run_tiled_file(
    filt,
    input_path,
    output,
    checked,
    grid,
    *,
    report_path=None,
    png=None,
    spline=None,
    overwrite=False,
    progress=None,
    given=(),
):
    """Fit a height field file tile by tile and write the fitted height field (or mesh), spline and report.

    Parameters
    ----------
    filt : Filter
        The surface filter.
    input_path : str
        ``.npy``, ``.zarr``, ``.tif``/``.tiff`` (:data:`fairspline.io.grids.GRID_FORMATS`).
    output : str
        A height field of :data:`~fairspline.io.grids.GRID_FORMATS` or a mesh of
        :data:`fairspline.io.MESH_FORMATS`.
    checked : dict
        The filter's checked parameters; only :data:`fairspline.app.tiled.HONOURED` may differ from their defaults.
    grid : dict
        The checked command-line-only parameters: ``tile`` (> 0), ``scheduler``, ``penalty``.
    report_path, spline : str, optional
        A ``.json`` report and an ``.npz`` control net.
    png : str, optional
        Refused: a tiled fit draws no picture.
    overwrite : bool
        Replace existing outputs (never the input).
    progress : callable, optional
        ``progress(fraction, text)``: once per finished tile, then per block written.
    given : dict
        The parameters as the user gave them (to refuse the ones a tiled fit would ignore).

    Returns
    -------
    dict
        The report (:func:`fairspline.app.jobs.report`'s keys; ``measures["tiling"]`` holds the tiling).
    """
    import numpy as np

    from ..io import MESH_FORMATS, check_output, save_spline, staged_outputs, write_json, write_mesh
    from ..io.grids import GRID_FORMATS, GridFile, check_grid_output, grid_output
    from . import tiled

    t0 = time.perf_counter()
    say = progress or (lambda fraction, text: None)
    if filt.spline != "surface":
        raise FairsplineError(
            f"--tile fits one height field tile by tile; it is an option of the surface filter, not {filt.short}"
        )
    tiled._refuse_unhonoured(filt, given, png, checked)
    inputs = [input_path]
    ext = os.path.splitext(os.fspath(output))[1].lower()
    if ext in GRID_FORMATS:
        check_grid_output(output, overwrite=overwrite, input_paths=inputs)
    elif ext in MESH_FORMATS:
        check_output(output, overwrite=overwrite, input_paths=inputs)
    else:
        raise FairsplineError(
            f"{output}: a tiled fit writes the height field ({', '.join(GRID_FORMATS)}) or a mesh "
            f"({', '.join(MESH_FORMATS)}), not {ext or '(no extension)'!r}"
        )
    for path, kw in ((spline, {"formats": (".npz",)}), (report_path, {"formats": (".json",)})):
        if path:
            check_output(path, overwrite=overwrite, input_paths=inputs, **kw)
    hf = GridFile(input_path)
    ny, nx = hf.shape
    if ext in MESH_FORMATS and hf.size > tiled.MESH_CELLS:
        raise FairsplineError(
            f"{output}: a mesh of this {ny} x {nx} grid ({hf.size:,} cells) would need about "
            f"{hf.size * 60 / 2**30:.0f} GB; write the fitted height field instead (-o NAME.npy, .zarr or .tif) "
            f"and mesh windows of it, or fit a grid of at most {tiled.MESH_CELLS:,} cells"
        )
    tile = int(grid["tile"])
    scheduler = grid["scheduler"] or None
    mode = checked["mode"]
    segments = tiled._segments(checked, (nx, ny)) if mode == "approximate" else None
    client = None
    if scheduler:
        from .cluster import dask_client

        _, client = dask_client(scheduler)
    notices, others = [], []
    try:
        g = tiled._engine_grid(hf, scheduler, tile)
        plan = dict(
            tiled._key(input_path),
            shape=hf.shape,
            tile=tile,
            mode=mode,
            segments=segments,
            penalty=grid["penalty"],
            **{k: checked[k] for k in ("alpha", "beta", "degree", "energy")},
        )
        store = tiled.TileStore(tiled._store_folder(output), plan)
        say(0.0, f"fitting a {ny} x {nx} height field in tiles of {tile}")
        state = {"done": 0}

        def per_tile(done, total):
            state["done"] = done
            say(0.9 * done / max(total, 1), f"tile {done}/{total}")

        from ..core.surfaces import approximate_surface, interpolate_surface

        kw = dict(
            alpha=checked["alpha"],
            beta=checked["beta"],
            degree=checked["degree"],
            energy=checked["energy"],
            parameterization="uniform",
            adp=False,
            tile=tile,
            client=client,
            tile_progress=per_tile,
            store=store,  # finished tiles kept, and taken from an interrupted run
        )
        fit_fn = interpolate_surface if mode == "interpolate" else approximate_surface
        if mode == "approximate" and segments is None:  # segments and lambda chosen from a sample of tiles
            kw.update(tolerance=checked["tolerance"] or "auto", smoothing="auto", robust=False)
        elif mode == "approximate":
            kw.update(segments=segments, smoothing=grid["penalty"], robust=False)
        lu, lv = segments or (nx - 1, ny - 1)  # a fit to a tolerance has at most as many segments as cells
        net = (lu + checked["degree"]) * (lv + checked["degree"])
        if 8 * net > tiled.NET_IN_MEMORY:  # a big control net is assembled on disk, in the store's folder
            kw["out"] = tiled.net_on_disk(store.folder)
        t1 = time.perf_counter()
        with _collect_warnings(notices, others), _one_blas_thread():
            fit = fit_fn(g, **kw)
        t_fit = time.perf_counter() - t1
    finally:
        if client is not None:
            client.close()
    tiling = dict(getattr(fit, "tiling", None) or {})
    say(0.9, "writing the result")
    rows = max(1, (1 << 22) // max(ny, 1))  # blocks of about 32 MB of float64
    staged = [p for p in (spline, report_path) if p]
    out_dtype = np.float32 if hf.dtype.itemsize <= 4 else np.float64
    written = {}
    with staged_outputs(staged, overwrite=overwrite) as tmps:
        tmp_of = dict(zip(staged, tmps))
        if spline:
            save_spline(tmp_of[spline], fit.surface, overwrite=True, input_paths=inputs)
        if ext in GRID_FORMATS:
            with grid_output(
                output,
                hf.shape,
                out_dtype,
                like=hf,
                chunks=(min(ny, 1024), min(nx, 1024)),
                overwrite=overwrite,
                input_paths=inputs,
            ) as out:
                for sl, vals in tiled._evaluate_blocks(fit, rows):
                    out[:, sl] = vals.T.astype(out_dtype, copy=False)
                    say(0.9 + 0.09 * sl.stop / nx, "writing the height field")
            written = {"name": "height_field", "vertices": hf.size, "faces": 0, "edges": 0}
        else:
            v, f = tiled._mesh(fit, hf, rows)
            write_mesh(output, v, f, overwrite=overwrite, input_paths=inputs)
            written = {"name": "fair_bspline_surface", "vertices": len(v), "faces": len(f), "edges": 0}
        measures = {
            "rms_error": fit.rms_error,
            "segments": list(fit.segments),
            "mode": mode,
            "energy_name": fit.energy_name,
            "energy": fit.energy,
            "grid_shape": [ny, nx],
            "measured_cells": int(hf.size - fit.filled),
            "filled_samples": int(fit.filled),
            "tiling": tiling,
            "resumed_tiles": int(tiling.get("resumed", 0)) if isinstance(tiling, dict) else 0,
            "timings": {"fit": t_fit, "total": time.perf_counter() - t0},
        }
        tiles = tiling.get("tiles")
        measures["summary"] = (
            f"a {ny} x {nx} height field fitted in "
            + (f"{tiles[0] * tiles[1]} tiles" if tiles else "tiles")
            + f" of {tile} cells ({fit.segments[0]} x {fit.segments[1]} segments, overlap "
            f"{tiling.get('overlap', '?')} spans), rms {fit.rms_error:.3g}"
        )
        result = {
            "filter": filt.name,
            "params": dict(checked, **grid),
            "layers": [written],
            "measures": measures,
            "notices": notices,
            "warnings": others,
        }
        rep = report(result, input_path, output, [output], time.perf_counter() - t0)
        rep["layers"] = [dict(written, file=os.path.basename(os.fspath(output)))]
        if report_path:
            write_json(tmp_of[report_path], rep, overwrite=True, input_paths=inputs)
    store.remove()
    say(1.0, "done")
    return rep


def _title(result):
    """One line for a render's title: the curvature shown and its colour range, segments and rms."""
    m = result["measures"]
    if m.get("summary"):  # the fill filter: holes closed, not segments
        return m["summary"]
    seg, rng = m.get("segments"), m.get("curvature_range")
    seg = " x ".join(map(str, seg)) if isinstance(seg, (list, tuple)) else seg
    colours = f" (blue {rng[0]:.3g} .. red {rng[1]:.3g})" if rng else ""
    rms = m.get("rms_error")
    line = f"segments {seg}, rms {rms if rms is None else f'{rms:.3g}'}"
    if m.get("tolerance") is not None:  # an approximation: the tolerance it met, and whether it was auto
        asked = result.get("params", {}).get("tolerance")
        line += f", tolerance {_tolerance(asked, m)}"
    return f"{m.get('curvature', '')} curvature{colours}\n{line}"


def _tolerance(asked, m):
    """The tolerance as a title says it: the number asked, or ``auto`` (the default, chosen from the
    scan's estimated noise) with that noise."""
    if asked:
        return f"{asked:.3g}"
    return f"auto (noise {m['noise']:.3g})" if m.get("noise") is not None else "auto"


# ----------------------------------------------------------------------------- the demo


def demo(outdir, tolerance, overwrite, progress=None):
    """The README's first command: the real face scan to a fair mesh, renders and a report.

    Parameters
    ----------
    outdir : str
        The folder for ``fair.ply``, ``render.png`` (raw scan beside the fair surface), ``curvature.png``
        and ``report.json``; made if missing (and removed again if the demo fails before writing).
    tolerance : float or str
        The surface filter's RMS tolerance (``"auto"`` or 0: the scan's estimated noise, its default).
    overwrite : bool
        Replace the files of an earlier demo.
    progress : callable, optional
        ``progress(fraction, text)``.

    Returns
    -------
    dict
        The job's report (:func:`report`).
    """
    from ..io import render
    from ..io.sample_data import face000_path

    params = {"tolerance": tolerance, "curvature": "mean"}
    checked = filters.check_params(filters.SURFACE, params)  # before the folder is made
    outdir = os.fspath(outdir)
    if os.path.exists(outdir) and not os.path.isdir(outdir):
        raise FairsplineError(f"{outdir}: exists and is not a folder; give a folder for the demo's outputs")
    src = face000_path()
    made = not os.path.exists(outdir)
    try:
        os.makedirs(outdir, exist_ok=True)
    except OSError as e:
        raise FairsplineError(f"{outdir}: cannot make the folder ({e.strerror}); choose another one") from None

    def side_by_side(tmp, result, scan):
        m, fair = result["measures"], result["layers"][0]
        told = _tolerance(checked["tolerance"], m)
        render.render_meshes(
            tmp,
            [
                dict(vertices=scan["vertices"], faces=scan["faces"], title=f"raw scan: {os.path.basename(src)}"),
                dict(
                    vertices=fair["vertices"],
                    faces=fair["faces"],
                    title=f"fair B-spline surface, tolerance {told} ({m['segments'][0]} x "
                    f"{m['segments'][1]} segments, rms {m['rms_error']:.3g})",
                ),
            ],
        )

    try:
        return run_file(
            filters.SURFACE,
            src,
            os.path.join(outdir, "fair.ply"),
            params=params,
            report_path=os.path.join(outdir, "report.json"),
            png=os.path.join(outdir, "curvature.png"),
            overwrite=overwrite,
            progress=progress,
            renders=[(os.path.join(outdir, "render.png"), side_by_side)],
        )
    except BaseException:
        if made:
            with contextlib.suppress(OSError):
                os.rmdir(outdir)  # only if still empty
        raise

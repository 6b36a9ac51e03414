"""The one job runner: read -> run -> write, with the outputs checked before any work and written
atomically.  The CLI, the batch runner and the demo use it.

:func:`run_surface` and :func:`run_curve` are the catalogue's runners of the surface and curve
filters: the pipeline's (plain arrays in and out) followed by the files the filter's own parameters
name (``cad``), so that every door, the pymeshlab one and the MeshLab bridge included, writes them
under the same output policy."""
from __future__ import annotations

import os
import time

from . import catalogue as filters

__all__ = ["run_filter", "demo", "run_surface", "run_curve"]


def _check_cad(checked, input_paths, overwrite):
    from ..io.cad import check_cad_output
    for path in checked.get("cad") or ():
        check_cad_output(path, overwrite=overwrite, input_paths=input_paths)


def _with_cad(filt, scan, progress, overwrite, params):
    """Run ``filt``'s pipeline function, then write its ``cad`` files (checked before the run)."""
    from . import pipeline
    checked = filters.check_params(filt, params)
    paths = checked["cad"]
    inputs = [scan["path"]] if scan.get("path") else []
    _check_cad(checked, inputs, overwrite)
    run = pipeline.run_surface if filt is filters.SURFACE else pipeline.run_curve
    result = run(scan, progress=progress, **params)
    if paths:
        from ..io import cad
        m = result["measures"]
        kw = dict(units=checked["cad_units"], tolerance=m.get("tolerance"), rms_error=m.get("rms_error"),
                  overwrite=overwrite, input_paths=inputs)
        fit = result["fit"]
        if filt is filters.SURFACE:
            cad.write_surface_cad(paths, fit.surface, footprint=result["footprint"], parameters=fit.parameters, **kw)
        else:
            cad.write_curve_cad(paths, fit.curve, **kw)
        m["cad"] = list(paths)
    return result


def run_surface(scan, progress=None, *, overwrite=False, **params):
    """The surface filter (:func:`fairspline.app.pipeline.run_surface`), and its ``cad`` files written.

    ``overwrite`` replaces existing CAD files; an input scan is never overwritten.
    """
    return _with_cad(filters.SURFACE, scan, progress, overwrite, params)


def run_curve(scan, progress=None, *, overwrite=False, **params):
    """The curve filter (:func:`fairspline.app.pipeline.run_curve`), and its ``cad`` files written."""
    return _with_cad(filters.CURVE, scan, progress, overwrite, params)


def _layer_out(layer, path, inputs, overwrite):
    from ..io import write_mesh
    write_mesh(path, layer["vertices"], layer.get("faces"), vertex_colors=layer.get("vertex_colors"),
               vertex_quality=layer.get("vertex_quality"), attributes=layer.get("attributes"),
               edges=layer.get("edges"), overwrite=overwrite, input_paths=inputs)


def run_filter(filt, input_path, output, *, params, report=None, png=None, spline=None, overwrite=False,
               progress=None):
    """Read, run, write: the CLI's and the batch's unit of work.  Returns the measures dict."""
    from ..io import check_output, jsonable, read_scan, save_spline, write_json
    checked = filters.check_params(filt, params)
    inputs = [input_path]
    outs = [(output, None)] + [(x, f) for x, f in ((report, (".json",)), (png, (".png",)), (spline, (".npz",))) if x]
    for path, formats in outs:  # refuse bad outputs before any work
        check_output(path, overwrite=overwrite, input_paths=inputs, **({"formats": formats} if formats else {}))
    _check_cad(checked, inputs, overwrite)
    t0 = time.perf_counter()
    scan = read_scan(input_path)
    runner = filt.runner()
    extra_kw = {"overwrite": overwrite} if runner in (run_surface, run_curve) else {}
    result = runner(scan, progress=progress, **checked, **extra_kw)
    layers = result["layers"]
    stem, ext = os.path.splitext(output)
    extra = [f"{stem}_{layer['name']}{ext if layer.get('faces') is not None else '.ply'}" for layer in layers[1:]]
    for path in extra:  # the extra layers' files too, before the first write
        check_output(path, overwrite=overwrite, input_paths=inputs)
    _layer_out(layers[0], output, inputs, overwrite)
    for layer, path in zip(layers[1:], extra):
        _layer_out(layer, path, inputs, overwrite)
    if spline:
        save_spline(spline, result["fit"].surface, overwrite=overwrite, input_paths=inputs)
    if png:
        from ..io import render
        if filt is filters.CURVE:
            render.plot_curve(png, result["points"], result["fit"])
        else:
            render.render_meshes(png, [dict(layers[0], title=f"fair B-spline, {filt_title(result)}")])
    measures = jsonable(result["measures"])
    measures.update(input=os.fspath(input_path), output=os.fspath(output), extra_layers=extra,
                    seconds=time.perf_counter() - t0, params=checked)
    if report:
        write_json(report, measures, overwrite=overwrite, input_paths=inputs)
    return measures


def filt_title(result):
    m = result["measures"]
    seg, rng = m.get("segments"), m.get("curvature_range")
    colours = f" (blue {rng[0]:.3g} .. red {rng[1]:.3g})" if rng else ""
    return f"{m.get('curvature', '')} curvature{colours}\nsegments {seg}, rms {m.get('rms_error', 0):.3g}"


def demo(outdir, tolerance, overwrite, progress=None):
    """The README's first command: the real face scan to a fair mesh, renders and a report."""
    from ..io import read_scan, render
    from ..io.sample_data import face000_path
    src = face000_path()
    os.makedirs(outdir, exist_ok=True)
    out = os.path.join(outdir, "fair.ply")
    m = run_filter(filters.SURFACE, src, out, params={"tolerance": tolerance, "curvature": "mean"},
                   report=os.path.join(outdir, "report.json"), png=os.path.join(outdir, "curvature.png"),
                   overwrite=overwrite, progress=progress)
    raw = read_scan(src)
    fair = read_scan(out)
    render.render_meshes(os.path.join(outdir, "render.png"),
                         [dict(vertices=raw["vertices"], faces=raw["faces"], title=f"raw scan: {os.path.basename(src)}"),
                          dict(vertices=fair["vertices"], faces=fair["faces"], title=f"fair B-spline surface "
                               f"({m['segments'][0]} x {m['segments'][1]} segments, rms {m['rms_error']:.3g})")])
    return m

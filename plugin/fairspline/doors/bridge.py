"""The Python side of the MeshLab bridge plugin (``plugin/meshlab/filter_fairspline``).

The C++ plugin writes the current MeshLab layer to a PLY and runs::

    python -m fairspline.doors.bridge <filter> --input in.ply --output out.ply --params params.json \
        [--report report.json]

This module hands the job to the job runner every door uses (:func:`fairspline.app.jobs.run_file`: the
parameters checked against the catalogue, the mesh read, the filter run, the outputs written together), so
MeshLab gets the same mesh, byte for byte, as the CLI and the batch runner.  It writes

* each output layer as a binary PLY (vertices, faces, edges, RGBA colour and quality where the filter
  made them, curvature attributes): the first to ``--output``, the next ones beside it as
  ``<stem>_<layer name>.ply`` (:func:`fairspline.app.jobs.layer_paths`);
* a JSON report (``--report``, default ``<stem>.json``; :func:`fairspline.app.jobs.report`)::

      {"filter": ..., "params": {...}, "seconds": ...,
       "layers": [{"name": ..., "file": "out.ply", "vertices": n, "faces": m, "edges": k}, ...],
       "measures": {...}, "notices": [...], "warnings": [...], "input": ..., "output": ...}

Protocol with the plugin: ``PROGRESS <percent> <text>`` lines on stdout, and one ``notice: <text>`` line
per notice (the plugin logs them); on failure one line ``ERROR <message>`` on stderr and a non-zero exit
(2: bad input or parameters, 1: anything else).
Set ``FAIRSPLINE_DEBUG=1`` to also get the traceback on stderr.

Inside a process that already runs Python (pymeshlab), the plugin calls :func:`run_in_memory` in that
interpreter instead, through the Python C API: the layer comes in as arrays and the result layers go back
as arrays, the very values the PLY route writes and reads, so that the mesh is the same bit for bit.

Like every door, it translates and computes nothing: the numbers come from the filter's runner.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from ..app import catalogue as filters
from ..core.errors import FairsplineError

__all__ = ["main", "write_ply", "run", "run_in_memory", "layer_buffers"]


def progress(percent, text=""):
    """One progress line for the plugin (relayed to MeshLab's progress bar)."""
    print(f"PROGRESS {max(0.0, min(100.0, float(percent))):.0f} {text}".rstrip(), flush=True)


# --- writing --------------------------------------------------------------------------------------


def _layer_arrays(layer):
    """A layer's arrays with the plugin's defaults (white, quality 0), checked as a PLY's would be."""
    from ..io import mesh_arrays

    try:
        v = np.asarray(layer["vertices"], dtype=np.float64).reshape(-1, 3)
    except (KeyError, ValueError, TypeError):
        raise FairsplineError(f"layer {layer.get('name')!r} has no (n, 3) vertices") from None
    n = len(v)
    f = layer.get("faces")
    e = layer.get("edges")
    f = np.zeros((0, 3), np.int64) if f is None or not np.size(f) else np.asarray(f).reshape(-1, 3)
    e = np.zeros((0, 2), np.int64) if e is None or not np.size(e) else np.asarray(e).reshape(-1, 2)
    colors = layer.get("vertex_colors")
    colors = np.full((n, 4), 255, np.uint8) if colors is None else colors
    quality = layer.get("vertex_quality")
    quality = np.zeros(n) if quality is None else quality
    return v, f, e, colors, quality, mesh_arrays


def write_ply(path, layer):
    """Write one output layer as a binary PLY that MeshLab reads (:func:`fairspline.io.write_mesh`).

    ``layer`` has ``vertices`` (n, 3), optional ``faces`` (m, 3), ``edges`` (k, 2), ``vertex_colors``
    (n, 4) or (n, 3) uint8 (white if absent), ``vertex_quality`` (n,) (0 if absent) and ``attributes``.
    Returns ``(n, m, k)``.
    """
    from ..io import write_mesh

    v, f, e, colors, quality, _ = _layer_arrays(layer)
    try:
        write_mesh(
            path,
            v,
            f,
            vertex_colors=colors,
            vertex_quality=quality,
            edges=e,
            attributes=layer.get("attributes"),
            overwrite=True,
        )
    except FairsplineError as exc:
        raise FairsplineError(f"layer {layer.get('name')!r}: {exc}") from None
    return len(v), len(f), len(e)


def layer_buffers(layer):
    """One output layer as the buffers the plugin copies into a MeshLab layer: the values the PLY of
    :func:`write_ply` holds, in its types (coordinates float64, indices int32, RGBA uint8, quality and
    attributes float32), so that the layer is the same either way.

    Parameters
    ----------
    layer : dict
        A layer of the filter's result (as for :func:`write_ply`).

    Returns
    -------
    tuple
        ``(vertices, faces, edges, colors, quality, attribute names, attributes)``: bytes, the names
        joined by newlines, the attributes' float32 values one after the other in that order.
    """
    v, f, e, colors, quality, mesh_arrays = _layer_arrays(layer)
    name = f"layer {layer.get('name')!r}"
    try:
        v, f, e, col, q, attrs = mesh_arrays(
            name, v, f, vertex_colors=colors, vertex_quality=quality, attributes=layer.get("attributes"), edges=e
        )
    except FairsplineError as exc:
        raise FairsplineError(f"layer {layer.get('name')!r}: {exc}") from None
    if f.size and f.max() > np.iinfo(np.int32).max:
        raise FairsplineError(f"{name} has more vertices than a MeshLab layer can index")
    return (
        np.ascontiguousarray(v, "<f8").tobytes(),
        np.ascontiguousarray(f, "<i4").tobytes(),
        np.ascontiguousarray(e, "<i4").tobytes(),
        np.ascontiguousarray(col, "u1").tobytes(),
        np.ascontiguousarray(q, "<f4").tobytes(),
        "\n".join(attrs),
        b"".join(np.ascontiguousarray(a, "<f4").tobytes() for a in attrs.values()),
    )


# --- running --------------------------------------------------------------------------------------


def run(name, input_path, output_path, params=None, report_path=None):
    """Run filter ``name`` on ``input_path``; write the layers and the report; return the report."""
    from ..app import jobs

    filt = filters.get(name)
    stem = os.path.splitext(output_path)[0]
    report_path = report_path or stem + ".json"
    # the plugin's temporary folder holds only what it asked for, so the outputs may replace anything
    # there; a CAD file the user named is the user's, and an existing one is refused as everywhere else
    rep = jobs.run_file(
        filt,
        input_path,
        output_path,
        params=params or {},
        report_path=report_path,
        overwrite=True,
        cad_overwrite=False,
        progress=lambda fraction, text: progress(100 * fraction, text),
    )
    for text in rep["notices"]:
        print(f"notice: {text}", flush=True)
    return rep


class _Cancelled(BaseException):  # noqa: N818 - not an error: passes the pipeline's ``except Exception``
    """The host's progress callback asked the run to stop."""


def run_in_memory(name, params_json, vertices, faces, edges, camera, progress_address=0, context_address=0):
    """Run filter ``name`` on a MeshLab layer handed over in memory: the plugin's in-process engine.

    The plugin calls this through the Python C API, holding the GIL, when it runs inside a Python process
    (pymeshlab).  The job is :func:`fairspline.app.jobs.run_scan`, as :func:`run` runs it through
    :func:`fairspline.app.jobs.run_file`, on the scan :func:`fairspline.io.read_scan` would read from the
    plugin's PLY (:func:`fairspline.io.vcg_layer_scan`); the layers go back as :func:`layer_buffers`.
    Never raises: a failure is the report's ``error``.

    Parameters
    ----------
    name : str
        The catalogue filter.
    params_json : str
        ``{parameter: value}`` as JSON.
    vertices, faces, edges, camera : bytes
        The layer: float64 (n, 3), int32 (k, 3), int32 (e, 2), and VCG's 23 camera values as float64
        (empty: no camera).
    progress_address, context_address : int
        A C function ``int progress(void *context, double percent, const char *text)`` (0: none); it
        returns 0 to ask the run to stop.

    Returns
    -------
    tuple of (str, list)
        The report as JSON (``ok``; then ``layers`` with ``name``, ``vertices``, ``faces``, ``edges``,
        and ``measures``, ``notices``, ``warnings``; or ``kind`` (``bad_input``, ``internal``,
        ``cancelled``) and ``error``) and one :func:`layer_buffers` tuple per layer.
    """
    try:
        import ctypes

        from ..app import jobs
        from ..io import vcg_layer_scan

        say = None
        if progress_address:
            proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_char_p)
            callback = proto(progress_address)

            def say(fraction, text):
                if not callback(context_address, 100.0 * fraction, str(text).encode("utf-8", "replace")):
                    raise _Cancelled()

        filt = filters.get(name)
        params = json.loads(params_json)
        if not isinstance(params, dict):
            raise FairsplineError("the parameters are not a JSON object")
        scan = vcg_layer_scan(
            np.frombuffer(vertices, "<f8"),
            np.frombuffer(faces, "<i4"),
            np.frombuffer(edges, "<i4"),
            np.frombuffer(camera, "<f8") if camera else None,
        )
        # the bridge's own policy: CAD files the user named are not replaced (run_file's cad_overwrite)
        result = jobs.run_scan(filt, scan, params, progress=say, overwrite=False)
        buffers = [layer_buffers(layer) for layer in result["layers"]]
        report = {
            "ok": True,
            "layers": [
                dict(name=str(layer.get("name") or f"layer {k}"), **jobs._layer_counts(layer))
                for k, layer in enumerate(result["layers"])
            ],
            "measures": result["measures"],
            "notices": list(result["notices"]),
            "warnings": list(result["warnings"]),
        }
        return json.dumps(report, default=str), buffers
    except _Cancelled:
        return json.dumps({"ok": False, "kind": "cancelled", "error": "cancelled"}), []
    except Exception as exc:  # noqa: BLE001 - every failure becomes the report's one line, as in main()
        if os.environ.get("FAIRSPLINE_DEBUG"):
            import traceback

            traceback.print_exc()
        bad_input = isinstance(exc, ValueError)
        msg = str(exc).replace("\n", " ").strip() or type(exc).__name__
        if not bad_input:
            msg = f"{type(exc).__name__}: {msg}"
        return json.dumps({"ok": False, "kind": "bad_input" if bad_input else "internal", "error": msg}), []


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="python -m fairspline.doors.bridge", description="Run one fairspline filter for the MeshLab plugin."
    )
    ap.add_argument("filter", help="catalogue filter name (e.g. generate_fair_bspline_surface)")
    ap.add_argument("--input", required=True, help="input mesh (PLY)")
    ap.add_argument("--output", required=True, help="first output layer (PLY); more go beside it")
    ap.add_argument("--params", help="JSON file with {parameter: value}")
    ap.add_argument("--report", help="JSON report (default: <output stem>.json)")
    args = ap.parse_args(argv)
    try:
        params = {}
        if args.params:
            try:
                with open(args.params, encoding="utf-8") as fh:
                    params = json.load(fh)
            except (OSError, ValueError) as exc:
                raise FairsplineError(f"cannot read the parameters {args.params!r}: {exc}") from None
            if not isinstance(params, dict):
                raise FairsplineError(f"the parameters in {args.params!r} are not a JSON object")
        run(args.filter, args.input, args.output, params, args.report)
    except Exception as exc:  # noqa: BLE001 - every failure becomes one ERROR line
        if os.environ.get("FAIRSPLINE_DEBUG"):
            import traceback

            traceback.print_exc()
        bad_input = isinstance(exc, ValueError)  # FairsplineError is a ValueError
        msg = str(exc).replace("\n", " ").strip() or type(exc).__name__
        if not bad_input:
            msg = f"{type(exc).__name__}: {msg}"
        print(f"ERROR {msg}", file=sys.stderr, flush=True)
        return 2 if bad_input else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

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

__all__ = ["main", "write_ply", "run"]


def progress(percent, text=""):
    """One progress line for the plugin (relayed to MeshLab's progress bar)."""
    print(f"PROGRESS {max(0.0, min(100.0, float(percent))):.0f} {text}".rstrip(), flush=True)


# --- writing --------------------------------------------------------------------------------------


def write_ply(path, layer):
    """Write one output layer as a binary PLY that MeshLab reads (:func:`fairspline.io.write_mesh`).

    ``layer`` has ``vertices`` (n, 3), optional ``faces`` (m, 3), ``edges`` (k, 2), ``vertex_colors``
    (n, 4) or (n, 3) uint8 (white if absent), ``vertex_quality`` (n,) (0 if absent) and ``attributes``.
    Returns ``(n, m, k)``.
    """
    from ..io import write_mesh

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
    return n, len(f), len(e)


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

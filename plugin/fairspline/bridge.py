"""The Python side of the MeshLab bridge plugin (``plugin/meshlab/filter_fairspline``).

The C++ plugin writes the current MeshLab layer to a PLY and runs::

    python -m fairspline.bridge <filter> --input in.ply --output out.ply --params params.json \
        [--report report.json]

This module reads the mesh, checks the parameters against the catalogue (:mod:`fairspline.filters`),
runs the filter's function on plain arrays and writes

* each output layer as a binary PLY (vertices, faces, edges, RGBA colour, quality): the first to
  ``--output``, the next ones beside it as ``<stem>_1.ply``, ``<stem>_2.ply``...;
* a JSON report (``--report``, default ``<stem>.json``)::

      {"filter": ..., "params": {...}, "seconds": ...,
       "layers": [{"name": ..., "file": "out.ply", "vertices": n, "faces": m, "edges": k}, ...],
       "measures": {...}}

Protocol with the plugin: ``PROGRESS <percent> <text>`` lines on stdout; on failure one line
``ERROR <message>`` on stderr and a non-zero exit (2: bad input or parameters, 1: anything else).
Set ``FAIRSPLINE_DEBUG=1`` to also get the traceback on stderr.

Like every door, it translates and computes nothing: the numbers come from the filter's runner.
"""
from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import sys
import time

import numpy as np

from . import filters
from .errors import FairsplineError

__all__ = ["main", "read_mesh", "write_ply", "run"]

#: Test-only hook, see :func:`_selftest`.  Never set it outside tests of the C++ plumbing.
SELFTEST_ENV = "FAIRSPLINE_BRIDGE_SELFTEST"


def progress(percent, text=""):
    """One progress line for the plugin (relayed to MeshLab's progress bar)."""
    print(f"PROGRESS {max(0.0, min(100.0, float(percent))):.0f} {text}".rstrip(), flush=True)


# --- reading --------------------------------------------------------------------------------------

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _ply_camera(path):
    """The ``camera`` element of a binary little-endian PLY written by VCG (first element), or None."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return None
    end = head.find(b"end_header\n")
    if end < 0 or b"format binary_little_endian" not in head[:end]:
        return None
    props, in_camera, first = [], False, True
    for line in head[:end].decode("ascii", "replace").splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "element":
            if in_camera:
                break
            in_camera = words[1] == "camera" and words[2] == "1" and first
            if not in_camera:
                return None
            first = False
        elif words[0] == "property" and in_camera:
            if words[1] == "list" or words[1] not in _PLY_TYPES:
                return None
            props.append((words[2], "<" + _PLY_TYPES[words[1]]))
    if not props:
        return None
    rec = np.frombuffer(head, dtype=np.dtype(props), count=1, offset=end + len(b"end_header\n"))[0]
    return {name: rec[name].item() for name, _ in props}


def read_mesh(path):
    """Read ``path`` into the mesh dict the runners take.

    Uses ``fairspline.io.read_scan`` when that module exists; until then pymeshlab, plus the VCG
    ``camera`` element (range maps) read from the PLY header.
    """
    if not os.path.isfile(path):
        raise FairsplineError(f"input mesh {path!r} does not exist")
    try:
        from .io import read_scan  # the project's reader, when it has landed
    except ImportError:
        read_scan = None
    if read_scan is not None:
        return read_scan(path)
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(path)
    except Exception as exc:  # pymeshlab raises its own PyMeshLabException
        raise FairsplineError(f"cannot read the input mesh {path!r}: {exc}") from None
    m = ms.current_mesh()
    mesh = {
        "name": os.path.splitext(os.path.basename(path))[0],
        "path": path,
        "vertices": np.asarray(m.vertex_matrix(), dtype=np.float64),
        "faces": np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3),
        "edges": np.asarray(m.edge_matrix(), dtype=np.int64).reshape(-1, 2),
        "vertex_colors": None,
        "vertex_quality": None,
        "camera": _ply_camera(path),
    }
    if m.has_vertex_color():
        mesh["vertex_colors"] = np.clip(np.rint(np.asarray(m.vertex_color_matrix()) * 255), 0, 255).astype(np.uint8)
    if m.has_vertex_scalar():
        mesh["vertex_quality"] = np.asarray(m.vertex_scalar_array(), dtype=np.float64)
    return mesh


# --- writing --------------------------------------------------------------------------------------

def _array(layer, key, shape_tail, dtype):
    value = layer.get(key)
    if value is None:
        return np.zeros((0,) + shape_tail, dtype=dtype)
    a = np.asarray(value)
    if a.size == 0:
        return np.zeros((0,) + shape_tail, dtype=dtype)
    return a.reshape((-1,) + shape_tail).astype(dtype, copy=False)


def write_ply(path, layer):
    """Write one output layer as a binary little-endian PLY that MeshLab reads.

    ``layer`` has ``vertices`` (n, 3), optional ``faces`` (m, 3), ``edges`` (k, 2),
    ``vertex_colors`` (n, 4) or (n, 3) uint8, ``vertex_quality`` (n,), ``vertex_normals`` (n, 3).
    Returns ``(n, m, k)``.
    """
    v = _array(layer, "vertices", (3,), np.float64)
    n = len(v)
    if not np.all(np.isfinite(v)):
        raise FairsplineError(f"layer {layer.get('name')!r} has non-finite vertex coordinates")
    f = _array(layer, "faces", (3,), np.int64)
    e = _array(layer, "edges", (2,), np.int64)
    for what, idx in (("face", f), ("edge", e)):
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise FairsplineError(f"layer {layer.get('name')!r} has {what} indices outside 0..{n - 1}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    normals = layer.get("vertex_normals")
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    fields += [("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1"), ("quality", "<f4")]
    vert = np.zeros(n, dtype=fields)
    vert["x"], vert["y"], vert["z"] = v[:, 0], v[:, 1], v[:, 2]
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64).reshape(n, 3)
        vert["nx"], vert["ny"], vert["nz"] = nrm[:, 0], nrm[:, 1], nrm[:, 2]
    colors = layer.get("vertex_colors")
    if colors is None:
        rgba = np.full((n, 4), 255, dtype=np.uint8)
    else:
        rgba = np.asarray(colors)
        if rgba.dtype.kind == "f":  # 0..1 floats, as pymeshlab gives them
            rgba = np.clip(np.rint(rgba * 255), 0, 255)
        rgba = rgba.astype(np.uint8).reshape(n, -1)
        if rgba.shape[1] == 3:
            rgba = np.column_stack([rgba, np.full(n, 255, dtype=np.uint8)])
    for i, c in enumerate(("red", "green", "blue", "alpha")):
        vert[c] = rgba[:, i]
    quality = layer.get("vertex_quality")
    if quality is not None:
        vert["quality"] = np.asarray(quality, dtype=np.float64).reshape(n)
    face = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, f
    edge = e.astype("<i4")
    header = ["ply", "format binary_little_endian 1.0", "comment fairspline bridge",
              f"element vertex {n}"]
    header += [f"property {'float' if t == '<f4' else 'uchar'} {name}" for name, t in fields]
    header += [f"element face {len(f)}", "property list uchar int vertex_indices"]
    header += [f"element edge {len(e)}", "property int vertex1", "property int vertex2", "end_header"]
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(vert.tobytes())
        fh.write(face.tobytes())
        fh.write(edge.tobytes())
    return n, len(f), len(e)


def _jsonable(value):
    """Measures as plain JSON: numpy scalars/arrays to numbers/lists, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return str(value)


# --- running --------------------------------------------------------------------------------------

def _runner(filt):
    try:
        return filt.runner()
    except (ImportError, AttributeError) as exc:
        raise RuntimeError(f"the engine of {filt.name} ({filt.run}) is not available: {exc}") from None


def run(name, input_path, output_path, params=None, report_path=None):
    """Run filter ``name`` on ``input_path``; write the layers and the report; return the report."""
    t0 = time.monotonic()
    filt = filters.get(name)
    checked = filters.check_params(filt, params or {})
    selftest = os.environ.get(SELFTEST_ENV, "").strip().lower()
    progress(0, f"reading {os.path.basename(input_path)}")
    mesh = read_mesh(input_path)
    progress(5, f"running {filt.name}")
    if selftest:
        result = _selftest(selftest, mesh, output_path, report_path)
    else:
        func = _runner(filt)
        kwargs = dict(checked)
        try:
            accepts_progress = "progress" in inspect.signature(func).parameters
        except (TypeError, ValueError):
            accepts_progress = False
        if accepts_progress:
            kwargs["progress"] = lambda p, text="": progress(5 + 0.85 * float(p), text)
        result = func(mesh, **kwargs)
    if not isinstance(result, dict) or not isinstance(result.get("layers"), (list, tuple)):
        raise RuntimeError(f"{filt.run} returned {type(result).__name__}, not a dict with a 'layers' list")
    if not result["layers"]:
        raise RuntimeError(f"{filt.run} returned no layer")
    progress(90, "writing the result")
    stem, ext = os.path.splitext(output_path)
    layers = []
    for i, layer in enumerate(result["layers"]):
        path = output_path if i == 0 else f"{stem}_{i}{ext or '.ply'}"
        nv, nf, ne = write_ply(path, layer)
        layers.append({"name": str(layer.get("name") or f"{filt.name} {i}"), "file": os.path.basename(path),
                       "vertices": nv, "faces": nf, "edges": ne})
    report = {"filter": filt.name, "params": checked, "layers": layers,
              "measures": _jsonable(result.get("measures") or {}),
              "seconds": round(time.monotonic() - t0, 3)}
    report_path = report_path or stem + ".json"
    with open(report_path, "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=1, allow_nan=False)
    progress(100, "done")
    return report


def _selftest(mode, mesh, output_path, report_path):
    """TEST-ONLY failure injection for the C++ plumbing (env FAIRSPLINE_BRIDGE_SELFTEST).

    ``echo``: return the input mesh with quality = z and a grey ramp colour;
    ``crash``: abort the interpreter (SIGABRT); ``hang``: sleep forever (the plugin's timeout must
    stop it); ``garbage``: write a truncated report and exit 0; ``garbage_ply``: a valid report naming a
    file that is not a PLY;
    ``raise``: a plain Python exception.
    """
    if mode == "crash":
        sys.stdout.flush()
        os.abort()
    if mode == "hang":
        progress(10, "selftest: hanging")
        while True:
            time.sleep(3600)
    if mode == "garbage":
        with open(output_path, "wb") as fh:
            fh.write(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n"
                     b"end_header\n" + os.urandom(64))
        report_path = report_path or os.path.splitext(output_path)[0] + ".json"
        with open(report_path, "w", encoding="utf-8") as fh:
            fh.write('{"layers": [{"name": "garbage", "file": "' + os.path.basename(output_path) + '", "vert')
        print("selftest: garbage written", flush=True)
        os._exit(0)
    if mode == "garbage_ply":  # a valid report naming a file that is not a PLY
        with open(output_path, "wb") as fh:
            fh.write(b"this is not a PLY file\n" + os.urandom(256))
        report_path = report_path or os.path.splitext(output_path)[0] + ".json"
        with open(report_path, "w", encoding="utf-8") as fh:
            json.dump({"layers": [{"name": "garbage", "file": os.path.basename(output_path),
                                   "vertices": 1000}], "measures": {}}, fh)
        os._exit(0)
    if mode == "raise":
        raise RuntimeError("selftest: a Python error inside the engine")
    if mode == "echo":
        v = np.asarray(mesh["vertices"], dtype=np.float64)
        z = v[:, 2] if len(v) else np.zeros(0)
        span = (z.max() - z.min()) if len(z) else 0.0
        t = (z - z.min()) / span if span > 0 else np.zeros_like(z)
        grey = np.rint(255 * t).astype(np.uint8)
        colors = np.column_stack([grey, grey, 255 - grey, np.full(len(v), 255, dtype=np.uint8)])
        return {"layers": [{"name": "selftest echo", "vertices": v, "faces": mesh.get("faces"),
                            "edges": mesh.get("edges"), "vertex_colors": colors, "vertex_quality": z}],
                "measures": {"vertices": len(v), "camera": mesh.get("camera") is not None}}
    raise FairsplineError(f"{SELFTEST_ENV}={mode!r}; use echo, crash, hang, garbage, garbage_ply or raise")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m fairspline.bridge",
                                 description="Run one fairspline filter for the MeshLab plugin.")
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

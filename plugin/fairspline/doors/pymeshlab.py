"""The pymeshlab door: ``import fairspline.meshlab`` adds the catalogue's filters to pymeshlab.

>>> import pymeshlab, fairspline.meshlab
>>> ms = pymeshlab.MeshSet()
>>> ms.load_new_mesh("face000.ply")
>>> out = ms.generate_fair_bspline_surface(tolerance=0.5, curvature="mean")
>>> out["rms_error"], out["segments"]

Two ways in, the same filters and the same results:

* **native** -- the C++ plugin ``libfilter_fairspline.so`` built for this pymeshlab wheel (``python -m
  fairspline.meshlab --install``, or ``scripts/install-meshlab-plugin --pymeshlab`` in a checkout) is
  loaded with ``pymeshlab.load_plugin``.  The filters are then pymeshlab's own: in
  ``pymeshlab.filter_list()``, ``pymeshlab.print_filter_parameter_list(name)``,
  ``ms.apply_filter(name, ...)``, FilterScripts (``ms.load_filter_script`` + ``ms.apply_filter_script``)
  and, through ``pymeshlab.bind_function``, ``ms.<name>(...)``.  The plugin runs the engine in this
  interpreter, the layers handed over in memory (:func:`fairspline.doors.bridge.run_in_memory`);
  ``FAIRSPLINE_ENGINE=subprocess`` makes it run ``python -m fairspline.doors.bridge`` as MeshLab does.
* **python** -- where the plugin is not built or cannot load, the same ``ms.<name>(...)`` and
  ``ms.apply_filter(name, ...)`` run the pipeline in this process; one :class:`FairsplineWarning` says why.
  FilterScripts and ``filter_list()`` need the native door.

Either way a filter works on the current layer, which it never modifies, adds its result as new layers
(the first becomes current, as with pymeshlab's own ``generate_*`` filters) and returns a dict of the
measurements it made plus ``layer_ids``.  Parameters are keyword-only, from :mod:`fairspline.app.catalogue`,
and typed as pymeshlab types them: ``curvature="MEAN"``, ``degree="3"`` or ``inserted_layer="no"`` are
refused; lengths in mesh units (``tolerance``, ``cell_size``) take a number, ``pymeshlab.PureValue`` or
``pymeshlab.PercentageValue`` (of the layer's bounding-box diagonal).  A bad call raises
:class:`FairsplineMeshLabError` -- both a :class:`FairsplineError` and a ``pymeshlab.PyMeshLabException``
-- with one line saying what is wrong, and leaves the MeshSet as it was.

``FAIRSPLINE_PYMESHLAB_DOOR`` (``auto``, ``native`` or ``python``) chooses at import; :func:`install`
switches later.  ``FAIRSPLINE_PYMESHLAB_PLUGIN`` names a plugin file other than the installed one.
"""

from __future__ import annotations

import ctypes
import json
import numbers
import os
import sys
import warnings

import numpy as np
import pymeshlab

from ..app import catalogue as filters
from ..app import jobs
from ..core.errors import FairsplineError, FairsplineWarning
from ..io import jsonable

__all__ = [
    "PLUGIN_NAME",
    "FairsplineMeshLabError",
    "apply",
    "door",
    "install",
    "layer_to_mesh",
    "load_scan",
    "plugin_install_dir",
    "plugin_path",
    "scan_from_mesh",
]

PLUGIN_NAME = "libfilter_fairspline.so"
_OURS = {f.name: f for f in filters.FILTERS}
_LENGTH_UNIT = "mesh units"  # plugin/meshlab/gen_catalogue.py makes these RichAbsPerc (PercentageValue)
#: pymeshlab's own ``MeshSet.apply_filter``, before :func:`install` wraps it: for our filters it takes
#: pymeshlab's types only (lengths as PureValue/PercentageValue) and returns the numeric output values.
_raw_apply_filter = pymeshlab.MeshSet.apply_filter
_raw_apply_filter_script = pymeshlab.MeshSet.apply_filter_script


class FairsplineMeshLabError(FairsplineError, pymeshlab.PyMeshLabException):
    """A fairspline filter refused its input: a :class:`FairsplineError` (ValueError) that is also the
    ``pymeshlab.PyMeshLabException`` pymeshlab's own filters raise."""


_state = {"door": None, "plugin": None, "lib": None, "reason": None, "warned": False}


# --- where the native plugin lives ------------------------------------------------------------------


def _pymeshlab_version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pymeshlab")
    except PackageNotFoundError:
        return "unknown"


def plugin_install_dir(pymeshlab_version=None, user=False):
    """Where the native plugin for this environment's pymeshlab is installed.

    Parameters
    ----------
    pymeshlab_version : str, optional
        The wheel's version (default: the installed one); a plugin is built for exactly one.
    user : bool
        The per-user folder (``$XDG_DATA_HOME/fairspline``) instead of the environment's
        ``<prefix>/lib/fairspline``, for environments one cannot write to.

    Returns
    -------
    str
        ``.../fairspline/pymeshlab-<version>``.
    """
    v = pymeshlab_version or _pymeshlab_version()
    if user:
        base = os.path.join(os.environ.get("XDG_DATA_HOME") or os.path.expanduser("~/.local/share"), "fairspline")
    else:
        base = os.path.join(sys.prefix, "lib", "fairspline")
    return os.path.join(base, f"pymeshlab-{v}")


def plugin_path():
    """The plugin file the native door would load, or None: ``FAIRSPLINE_PYMESHLAB_PLUGIN``, else the
    environment's, else the per-user install folder.

    Returns
    -------
    str or None
    """
    env = os.environ.get("FAIRSPLINE_PYMESHLAB_PLUGIN")
    if env:
        return env
    for user in (False, True):
        path = os.path.join(plugin_install_dir(user=user), PLUGIN_NAME)
        if os.path.isfile(path):
            return path
    return None


def _load_native():
    """Load the plugin into pymeshlab once; returns None, or why it cannot be used."""
    if _state["lib"] is not None:
        return None
    path = plugin_path()
    if path is None:
        return (
            f"the native plugin is not installed for pymeshlab {_pymeshlab_version()} "
            f"(expected {os.path.join(plugin_install_dir(), PLUGIN_NAME)}; run `python -m fairspline.meshlab "
            f"--install`)"
        )
    if not os.path.isfile(path):
        return f"FAIRSPLINE_PYMESHLAB_PLUGIN={path} does not exist"
    try:
        if not all(name in pymeshlab.filter_list() for name in _OURS):
            pymeshlab.load_plugin(path)
        lib = ctypes.CDLL(path)  # the same loaded library: its fairspline_last_report() & co.
        lib.fairspline_last_report.restype = ctypes.c_char_p
        lib.fairspline_restore_std_streams.restype = None
    except (pymeshlab.PyMeshLabException, OSError, AttributeError) as exc:
        return f"{path} cannot be loaded ({str(exc).strip().splitlines()[-1] if str(exc).strip() else exc})"
    missing = [name for name in _OURS if name not in pymeshlab.filter_list()]
    if missing:
        rebuild = "rebuild it: python -m fairspline.meshlab --install"
        return f"{path} loaded but does not provide {', '.join(missing)} ({rebuild})"
    _state.update(plugin=path, lib=lib)
    # for the plugin's subprocess engine (FAIRSPLINE_ENGINE=subprocess): this interpreter, this package
    os.environ.setdefault("FAIRSPLINE_PYTHON", sys.executable)
    os.environ.setdefault(
        "FAIRSPLINE_PYTHONPATH", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    )
    return None


# --- parameters as pymeshlab types them ---------------------------------------------------------------


def _fail(message):
    raise FairsplineMeshLabError(message)


def _refused(filt, message):
    """The one-line error of a refused call, naming the filter as pymeshlab's own errors do."""
    message = str(message).strip()
    return FairsplineMeshLabError(message if message.startswith(filt.name) else f"{filt.name}: {message}")


def _length(value):
    """A length as pymeshlab takes one: (kind, number) with kind "pure" or "percentage"."""
    if isinstance(value, pymeshlab.PercentageValue):
        return "percentage", float(value.value())
    if isinstance(value, pymeshlab.PureValue):
        return "pure", float(value.value())
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return "pure", float(value)
    return None


def _typed(filt, p, value):
    """``value`` checked against the parameter's pymeshlab type (not yet its range)."""
    where = f"{filt.name}: parameter {p.name!r}"
    if p.type == "bool":
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, numbers.Integral) and value in (0, 1)):
            return bool(value)
        _fail(f"{where} must be True or False, not {value!r}")
    if p.type == "int":
        if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        _fail(f"{where} must be an integer, not {value!r}")
    if p.type == "enum":
        if isinstance(value, str) and value in p.choices:
            return value
        if (
            isinstance(value, numbers.Integral)
            and not isinstance(value, (bool, np.bool_))
            and 0 <= value < len(p.choices)
        ):
            return p.choices[int(value)]
        _fail(f"{where} is {value!r}; choose one of {', '.join(repr(c) for c in p.choices)} (as written)")
    if p.type == "path":  # one file, as pymeshlab's save-file parameters take it; "" for none
        if isinstance(value, (str, os.PathLike)):
            return os.fspath(value)
        _fail(f"{where} must be a file name (str), not {value!r}")
    named = p.word(value)  # tolerance="auto", as in the other doors
    if named is not None:
        return ("pure", float(named)) if p.unit == _LENGTH_UNIT else float(named)
    if p.unit == _LENGTH_UNIT:
        got = _length(value)
        if got is None:
            _fail(f"{where} must be a number, pymeshlab.PureValue or pymeshlab.PercentageValue, not {value!r}")
        if not np.isfinite(got[1]):
            _fail(f"{where} must be a finite number, not {value!r}")
        return got
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        if not np.isfinite(value):  # pymeshlab would pass NaN on as a missing value
            _fail(f"{where} must be a finite number, not {value!r}")
        return float(value)
    _fail(f"{where} must be a number, not {value!r}")


def _check_call(ms, filt, kwargs):
    """The call's parameters by the pymeshlab types, after the checks pymeshlab makes first."""
    known = {p.name: p for p in filt.params}
    unknown = sorted(set(kwargs) - set(known))
    if unknown:
        _fail(f"{filt.name}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(known)}")
    if ms.mesh_number() == 0:
        _fail(f"{filt.name}: the MeshSet has no mesh; load one first (ms.load_new_mesh)")
    return {k: _typed(filt, known[k], v) for k, v in kwargs.items()}


def _diagonal(ms):
    return float(ms.current_mesh().bounding_box().diagonal())


# --- the two doors ---------------------------------------------------------------------------------


def _after_failed_filter():
    """Undo what pymeshlab 2025.7.post1 leaves behind a filter that throws (its own filters too):

    * its static progress logger still points at that MeshSet's log; once the MeshSet is gone the
      next mesh load writes through it into freed memory (std::bad_alloc or a crash).  A filter run
      that succeeds resets it.
    * std::cout/std::cerr stay redirected into a buffer, so ``print_filter_parameter_list`` and the
      like print nothing for the rest of the process; the plugin points them back (native door only).
    """
    lib = _state["lib"]
    if lib is not None:
        lib.fairspline_restore_std_streams()
    try:
        pymeshlab.MeshSet().create_cube()
    except Exception:  # noqa: BLE001, S110 - best effort; the original error is what the caller sees
        pass


def _last_report():
    raw = _state["lib"].fairspline_last_report()
    return raw.decode("utf-8") if raw else ""


def _apply_native(ms, filt, kwargs):
    typed = _check_call(ms, filt, kwargs)
    kw = {}
    for k, v in typed.items():
        if isinstance(v, tuple):  # a length: pymeshlab's own wrapper types, computed against the layer's box
            kw[k] = pymeshlab.PercentageValue(v[1]) if v[0] == "percentage" else pymeshlab.PureValue(v[1])
        else:
            kw[k] = v
    before = _last_report()
    before_id, n_faces = ms.current_mesh_id(), ms.current_mesh().face_number()
    try:
        _raw_apply_filter(ms, filt.name, **kw)
    except pymeshlab.PyMeshLabException as exc:
        _after_failed_filter()
        text = _last_report()
        report = json.loads(text) if text and text != before else None
        if report is None or report.get("ok"):
            raise  # pymeshlab refused the call before the plugin ran
        if report.get("kind") == "bad_input":
            raise _refused(filt, report["error"]) from None
        raise pymeshlab.PyMeshLabException(f"{filt.name}: fairspline: {report['error']}") from exc
    report = json.loads(_last_report())
    out = dict(report["measures"])
    out["layer_ids"] = [int(i) for i in report["layer_ids"]]
    if filt.face_marks and out["layer_ids"]:
        try:
            _fill_marks(ms, out, n_faces, typed.get("select_patch", filt.param("select_patch").default))
        except BaseException:
            for mid in out["layer_ids"]:
                ms.set_current_mesh(mid)
                ms.delete_current_mesh()
            ms.set_current_mesh(before_id)
            raise
    return out


def _fill_marks(ms, out, n_faces, select):
    """The hole filler's patch marks on its new (current) layer, which the plugin's PLY does not carry:
    face quality = hole number + 1 on each closed hole's patch faces (appended after the input's
    ``n_faces``, hole by hole, as ``out["holes"]`` lists them), and, with ``select_patch``, those faces
    selected -- as the Python door sets them from the filter's layer."""
    start, ranges = n_faces, []
    for h in out.get("holes") or []:
        if h.get("status") == "closed" and h.get("patch_faces"):
            ranges.append((start, start + int(h["patch_faces"]), int(h["hole"]) + 1))
            start += int(h["patch_faces"])
    for i in range(0, len(ranges), 50):  # muparser expressions of a bounded depth
        expr = "0" if i == 0 else "fq"
        for a, b, k in reversed(ranges[i : i + 50]):
            expr = f"((fi >= {a} && fi < {b}) ? {k} : {expr})"
        ms.compute_scalar_by_function_per_face(q=expr)
    if select and ranges:
        sel = np.zeros(ms.current_mesh().face_number(), bool)
        sel[n_faces:start] = True
        _select_faces(ms, sel)


def scan_from_mesh(mesh):
    """A pymeshlab Mesh as the scan dict the pipeline takes (copies, so the layer stays untouched).

    Parameters
    ----------
    mesh : pymeshlab.Mesh

    Returns
    -------
    dict
        ``vertices``, ``faces``, ``edges`` and ``None`` for what a Mesh does not expose (camera...).
    """
    v = np.array(mesh.vertex_matrix(), dtype=np.float64)
    faces = np.array(mesh.face_matrix(), dtype=np.int64) if mesh.face_number() else None
    edges = np.array(mesh.edge_matrix(), dtype=np.int64) if mesh.edge_number() else None
    return {
        "vertices": v,
        "faces": faces,
        "edges": edges,
        "camera": None,
        "shape": None,
        "heightfield": None,
        "path": None,
    }


def load_scan(ms, path):
    """Load a scan file into ``ms`` as a new current layer, through fairspline's readers, never
    pymeshlab's: the file is parsed and checked (counts, indices, finite coordinates) in Python, and only
    then handed over as arrays (``pymeshlab.Mesh(vertices, faces)``), so no corrupt file reaches native
    code in this process.  Use it instead of ``ms.load_new_mesh`` for files nobody checked.

    Parameters
    ----------
    ms : pymeshlab.MeshSet
    path : str or PathLike
        A scan in one of :data:`fairspline.io.SCAN_FORMATS` (its NaN rows, the missing samples of
        organised scans, are left out, and the faces and edges renumbered).

    Returns
    -------
    int
        The new layer's id.

    Raises
    ------
    FairsplineMeshLabError
        The file cannot be read or is corrupt (one line naming it); ``ms`` is unchanged.
    """
    from ..io import read_scan

    try:
        scan = read_scan(path)
    except FairsplineError as exc:
        raise FairsplineMeshLabError(str(exc)) from None
    keep = np.flatnonzero(scan["valid"])
    new = np.full(len(scan["vertices"]), -1, np.int64)
    new[keep] = np.arange(len(keep))
    kw = {"vertex_matrix": np.ascontiguousarray(scan["vertices"][keep], np.float64)}
    for key, name in (("faces", "face_matrix"), ("edges", "edge_matrix")):
        a = scan.get(key)
        if a is not None and len(a):
            a = new[a]
            a = a[(a >= 0).all(axis=1)]  # those touching a missing sample go with it
            if len(a):
                kw[name] = np.ascontiguousarray(a, np.int32)
    ms.add_mesh(pymeshlab.Mesh(**kw), os.path.splitext(os.path.basename(os.fspath(path)))[0])
    return ms.current_mesh_id()


def layer_to_mesh(layer):
    """A pipeline layer dict as a pymeshlab Mesh (colour in [0, 1], quality, custom vertex attributes).

    Parameters
    ----------
    layer : dict
        A layer of :mod:`fairspline.app.pipeline`'s result.

    Returns
    -------
    pymeshlab.Mesh
    """
    kw = {"vertex_matrix": np.asarray(layer["vertices"], np.float64)}
    if layer.get("faces") is not None and len(layer["faces"]):
        kw["face_matrix"] = np.asarray(layer["faces"], np.int32)
    if layer.get("edges") is not None and len(layer["edges"]):
        kw["edge_matrix"] = np.asarray(layer["edges"], np.int32)
    if layer.get("normals") is not None:
        kw["v_normals_matrix"] = np.asarray(layer["normals"], np.float64)
    if layer.get("vertex_colors") is not None:
        kw["v_color_matrix"] = np.asarray(layer["vertex_colors"], np.float64) / 255.0
    if layer.get("vertex_quality") is not None:
        kw["v_scalar_array"] = np.asarray(layer["vertex_quality"], np.float64)
    if layer.get("face_quality") is not None and "face_matrix" in kw:
        kw["f_scalar_array"] = np.asarray(layer["face_quality"], np.float64)
    m = pymeshlab.Mesh(**kw)
    for name, a in (layer.get("attributes") or {}).items():
        m.add_vertex_custom_scalar_attribute(np.asarray(a, np.float64), name)
    return m


def _select_faces(ms, selection):
    """Select the faces flagged in ``selection`` on the current layer (pymeshlab has no setter: a
    condition on the face index, one range per run of flagged faces)."""
    sel = np.asarray(selection, bool)
    if not sel.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, sel.astype(np.int8), 0]))
    ranges = " || ".join(f"(fi >= {a} && fi < {b})" for a, b in zip(edges[::2], edges[1::2]))
    ms.compute_selection_by_condition_per_face(condselect=ranges)


def _apply_python(ms, filt, kwargs):
    typed = _check_call(ms, filt, kwargs)
    params = {}
    for k, v in typed.items():
        if isinstance(v, tuple):
            params[k] = v[1] * _diagonal(ms) / 100.0 if v[0] == "percentage" else v[1]
        else:
            params[k] = v
    try:
        checked = filters.check_params(filt, params)
        before = ms.current_mesh_id()
        scan = scan_from_mesh(ms.current_mesh())
        result = jobs.run_scan(filt, scan, checked)  # all the work happens before the MeshSet is touched
    except FairsplineMeshLabError:
        raise
    except FairsplineError as exc:
        raise _refused(filt, exc) from None
    meshes = [(layer_to_mesh(layer), layer["name"], layer.get("face_selection")) for layer in result["layers"]]
    added = []
    try:
        for m, name, selection in meshes:
            ms.add_mesh(m, name)
            added.append(ms.current_mesh_id())
            if selection is not None:
                _select_faces(ms, selection)
        ms.set_current_mesh(added[0])
    except BaseException:
        for mid in added:
            ms.set_current_mesh(mid)
            ms.delete_current_mesh()
        ms.set_current_mesh(before)
        raise
    out = jsonable(result["measures"])
    out["layer_ids"] = added
    return out


def apply(ms, filter_name, **params):
    """Run a catalogue filter on the current layer of ``ms`` through the installed door.

    Parameters
    ----------
    ms : pymeshlab.MeshSet
    filter_name : str
        A catalogue filter (``generate_fair_bspline_surface``...).
    **params
        Its parameters, typed as pymeshlab types them.

    Returns
    -------
    dict
        The filter's measures and ``layer_ids`` (the added layers, the first now current).
    """
    filt = _OURS.get(filter_name) or filters.get(filter_name)
    if _state["door"] is None:
        install()
    return (_apply_native if _state["door"] == "native" else _apply_python)(ms, filt, params)


def _apply_filter(self, filter_name, **kwargs):
    if filter_name in _OURS:
        return apply(self, filter_name, **kwargs)
    try:
        return _raw_apply_filter(self, filter_name, **kwargs)
    except pymeshlab.PyMeshLabException:
        _after_failed_filter()
        raise


def _apply_filter_script(self):
    try:
        return _raw_apply_filter_script(self)
    except pymeshlab.PyMeshLabException:
        _after_failed_filter()
        raise


_apply_filter.__name__ = "apply_filter"
_apply_filter.__doc__ = _raw_apply_filter.__doc__
_apply_filter_script.__name__ = "apply_filter_script"
_apply_filter_script.__doc__ = _raw_apply_filter_script.__doc__


def _doc(filt):
    def kind(p):
        if p.unit == _LENGTH_UNIT:
            return "float, PureValue or PercentageValue"
        return {"bool": "bool", "int": "int", "float": "float", "enum": "str", "path": "str, a file name"}[p.type]

    return (
        filt.info
        + "\n\nParameters (keyword-only):\n"
        + "\n".join(
            f"    {p.name} ({kind(p)}, default {p.default!r}{', ' + p.unit if p.unit else ''}"
            f"{'; one of ' + ', '.join(p.choices) if p.choices else ''}): {p.help}"
            for p in filt.params
        )
        + "\n\nReturns the measures as a dict, with layer_ids."
    )


def install(door_name=None):
    """Bind the catalogue's filters to ``pymeshlab.MeshSet`` through a door.

    Parameters
    ----------
    door_name : {"auto", "native", "python"}, optional
        ``native`` needs the plugin (and raises FairsplineError without it); ``auto`` falls back to
        ``python`` with one warning.  Default: ``FAIRSPLINE_PYMESHLAB_DOOR``, else ``auto``.

    Returns
    -------
    str
        The door now in use, ``native`` or ``python``.
    """
    choice = (door_name or os.environ.get("FAIRSPLINE_PYMESHLAB_DOOR") or "auto").strip().lower()
    if choice not in ("auto", "native", "python"):
        raise FairsplineError(f"FAIRSPLINE_PYMESHLAB_DOOR={choice!r}; choose auto, native or python")
    reason = None
    if choice in ("auto", "native"):
        reason = _load_native()
        if reason and choice == "native":
            raise FairsplineError(f"the native pymeshlab door is not available: {reason}")
    chosen = "native" if choice != "python" and reason is None else "python"
    _state.update(door=chosen, reason=reason)
    if chosen == "python" and reason and not _state["warned"]:
        _state["warned"] = True
        warnings.warn(f"fairspline: using the Python door for pymeshlab: {reason}", FairsplineWarning, stacklevel=3)
    pymeshlab.MeshSet.apply_filter = _apply_filter
    pymeshlab.MeshSet.apply_filter_script = _apply_filter_script
    for filt in filters.FILTERS:
        method = pymeshlab.bind_function(filt.name)  # (self, **kwargs) -> self.apply_filter(name, ...)
        method.__doc__ = _doc(filt)
        method.__qualname__ = f"MeshSet.{filt.name}"
        setattr(pymeshlab.MeshSet, filt.name, method)
    return chosen


def door():
    """The door in use (``native`` or ``python``) and, for ``python``, why not native.

    Returns
    -------
    tuple of (str or None, str or None)
    """
    return _state["door"], _state["reason"]

"""The pymeshlab door: ``import fairspline.meshlab`` adds the catalogue's filters to ``pymeshlab.MeshSet``.

>>> import pymeshlab, fairspline.meshlab
>>> ms = pymeshlab.MeshSet()
>>> ms.load_new_mesh("face000.ply")
>>> out = ms.generate_fair_bspline_surface(tolerance=0.5, curvature="mean")
>>> out["rms_error"], out["segments"]

Each filter works on the current layer, which it never modifies, adds its result as new layer(s)
(the first becomes current, as with pymeshlab's own ``generate_*`` filters) and returns a dict of the
measurements it made.  Parameters are keyword-only and come from :mod:`fairspline.app.catalogue`.  If
anything fails, the MeshSet is left as it was: same layers, same current layer.
"""
from __future__ import annotations

import numpy as np
import pymeshlab

from ..app import catalogue as filters
from ..app import jobs
from ..core.errors import FairsplineError
from ..io import jsonable

__all__ = ["scan_from_mesh", "layer_to_mesh", "apply"]


def scan_from_mesh(mesh):
    """A pymeshlab Mesh as the scan dict the pipeline takes (copies, so the layer stays untouched)."""
    v = np.array(mesh.vertex_matrix(), dtype=np.float64)
    faces = np.array(mesh.face_matrix(), dtype=np.int64) if mesh.face_number() else None
    edges = np.array(mesh.edge_matrix(), dtype=np.int64) if mesh.edge_number() else None
    return {"vertices": v, "faces": faces, "edges": edges, "camera": None, "shape": None, "heightfield": None,
            "path": None}


def layer_to_mesh(layer):
    """A pipeline layer dict as a pymeshlab Mesh (colour in [0, 1], quality, custom vertex attributes)."""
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


def apply(ms, filter_name, **params):
    """Run a catalogue filter on the current layer of ``ms``; add its layers; return its measures."""
    filt = filters.get(filter_name)
    checked = filters.check_params(filt, params)
    if ms.mesh_number() == 0:
        raise FairsplineError(f"{filt.name}: the MeshSet has no mesh; load one first (ms.load_new_mesh)")
    before = ms.current_mesh_id()
    scan = scan_from_mesh(ms.current_mesh())
    result = jobs.run_scan(filt, scan, checked)  # all the work happens before the MeshSet is touched
    meshes = [(layer_to_mesh(layer), layer["name"], layer.get("face_selection")) for layer in result["layers"]]
    added = []
    try:
        for m, name, selection in reversed(meshes):  # the main layer last, so it ends current
            ms.add_mesh(m, name)
            added.append(ms.current_mesh_id())
            if selection is not None:
                _select_faces(ms, selection)
    except BaseException:
        for mid in added:
            ms.set_current_mesh(mid)
            ms.delete_current_mesh()
        ms.set_current_mesh(before)
        raise
    out = jsonable(result["measures"])
    out["layer_ids"] = list(reversed(added))
    return out


def _install():
    for filt in filters.FILTERS:
        def method(self, *, _name=filt.name, **params):
            return apply(self, _name, **params)
        method.__name__ = filt.name
        method.__doc__ = (filt.info + "\n\nParameters (keyword-only):\n" +
                          "\n".join(f"    {p.name} ({p.type}, default {p.default!r}"
                                    f"{', ' + p.unit if p.unit else ''}): {p.help}" for p in filt.params))
        setattr(pymeshlab.MeshSet, filt.name, method)


_install()

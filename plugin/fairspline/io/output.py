# SPDX-License-Identifier: GPL-3.0-or-later
"""The output policy: outputs are checked before any work, written atomically, never onto an input,
and an existing file is replaced only when asked."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import tempfile
import threading

import numpy as np

from ..core.errors import FairsplineError
from .base import _colors_u8
from .registry import MESH_FORMATS, WRITERS

__all__ = [
    "check_output",
    "check_holds",
    "atomic_path",
    "staged_outputs",
    "OutputExistsError",
    "jsonable",
    "write_json",
    "write_mesh",
    "mesh_arrays",
]


class OutputExistsError(FairsplineError):
    """An output file exists and replacing it was not asked for.  ``path`` is the file; each door words
    the remedy in its own spelling (``overwrite=True`` here, ``--overwrite`` on the command line)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        super().__init__(f"{self.path}: already exists; pass overwrite=True or choose another name")


def check_output(path, *, overwrite=False, input_paths=(), formats=MESH_FORMATS):
    """Refuse an output path that is an input (links count), exists without ``overwrite``, has an
    extension outside ``formats`` or lies in a missing folder: checked before any work, so a bad output
    name costs nothing and never leaves a half-done run.

    Parameters
    ----------
    path : str or PathLike
    overwrite : bool
        Allow replacing an existing file (never an input).
    input_paths : sequence of str or PathLike
        The run's inputs.
    formats : tuple of str
        Allowed extensions (default: the mesh writers'); empty allows any.

    Returns
    -------
    path : str
    ext : str
        The lower-case extension.
    folder : str
        The absolute folder it goes into.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if formats and ext not in formats:
        raise FairsplineError(
            f"{path}: cannot write {ext or '(no extension)'!r} files here; use one of {', '.join(formats)}"
        )
    for p in input_paths or ():
        p = os.fspath(p)
        same = False
        try:
            same = os.path.exists(path) and os.path.exists(p) and os.path.samefile(path, p)
        except OSError:
            pass
        if same or os.path.realpath(p) == os.path.realpath(path):
            raise FairsplineError(
                f"{path}: is the input scan {p} (or a link to it); refusing to overwrite the "
                "input, choose another output name"
            )
    if os.path.lexists(path) and not overwrite:
        raise OutputExistsError(path)
    if os.path.isdir(path):
        raise FairsplineError(f"{path}: is a folder; give a file name")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FairsplineError(f"{path}: the folder {folder} does not exist; create it first")
    return path, ext, folder


@contextlib.contextmanager
def staged_outputs(paths, *, overwrite=True):
    """Yield one temporary path beside each of ``paths``; on success they all replace their targets at
    once, else they are all removed.

    A set of outputs (a mesh, its extra layers, the spline, the PNG, the report) appears together or
    not at all: every file is written first, then renamed, and a Ctrl-C that arrives during the renames
    is held until the last one is done.  A reader never sees a half-written file.

    Without ``overwrite``, each rename refuses an existing target in the same step as it moves the file
    (:func:`_place`): a second run that checked the name before this one wrote it fails here with
    :class:`OutputExistsError`, and the outputs this set had already placed are taken back, instead of
    one run silently replacing the other's files.

    Parameters
    ----------
    paths : sequence of str or PathLike
        The outputs, already checked (:func:`check_output`).
    overwrite : bool or sequence of bool
        Replace existing files (one flag for all, or one per path); where False, an output that
        appeared since it was checked is an error.

    Yields
    ------
    list of str
        One hidden temporary file per output, in the same folder and with the same extension.

    Raises
    ------
    FairsplineError
        The disk is full ("no space left on the device writing PATH"), or a write or rename failed;
        nothing of the set is left behind.
    OutputExistsError
        Without ``overwrite``: another process wrote an output meanwhile.
    """
    shown = [os.fspath(p) for p in paths]
    paths = [os.path.abspath(p) for p in shown]
    replace = [bool(overwrite)] * len(paths) if np.ndim(overwrite) == 0 else [bool(o) for o in overwrite]
    if len(replace) != len(paths):
        raise ValueError(f"overwrite has {len(replace)} flags for {len(paths)} paths")
    tmps = []
    try:
        for path, name in zip(paths, shown):
            folder = os.path.dirname(path)
            try:
                # hidden, and keeping the extension so writers that go by it (PNG, npz) still work
                fd, tmp = tempfile.mkstemp(
                    prefix="." + os.path.basename(path) + ".tmp.", suffix=os.path.splitext(path)[1], dir=folder
                )
            except OSError as e:
                _raise_if_full(e, name)
                raise FairsplineError(
                    f"{path}: cannot write in folder {folder} ({e.strerror}); choose a writable folder"
                ) from None
            os.close(fd)
            tmps.append(tmp)
        try:
            yield list(tmps)
        except OSError as e:  # a writer ran out of space: name the output it was writing
            if e.errno in _FULL:
                _raise_if_full(e, _being_written(tmps, shown))
            raise
        name = None
        placed = []
        try:
            for tmp, name in zip(tmps, shown):  # noqa: B007 (name is the file in the error below)
                with open(tmp, "rb+") as fh:
                    os.fsync(fh.fileno())
                os.chmod(tmp, 0o644)
            with _sigint_held():
                for tmp, path, name, again in zip(tmps, paths, shown, replace):  # noqa: B007
                    if again:
                        os.replace(tmp, path)
                    else:
                        _place(tmp, path)
                        placed.append(path)
        except FileExistsError:
            for path in placed:  # ours alone: they were new, so taking them back removes nobody's file
                with contextlib.suppress(OSError):
                    os.unlink(path)
            raise OutputExistsError(name) from None
        except OSError as e:
            _raise_if_full(e, name)
            if e.errno in _FULL:  # our file is staged in an outer set, which names the user's file
                raise
            raise FairsplineError(
                f"{name}: writing failed ({e.strerror or e}); check the disk space and permissions"
            ) from None
    finally:
        for tmp in tmps:
            if os.path.exists(tmp):
                os.unlink(tmp)


_FULL = (errno.ENOSPC, errno.EDQUOT)
_STAGED = re.compile(r"^\..+\.tmp\.[^.]+")  # the names mkstemp gives below


def _raise_if_full(e, name):
    """A full disk (or quota) in the words a user acts on, not the errno; left as it is when ``name``
    is itself a staged temporary (a writer called inside :func:`staged_outputs`), so that the outer
    level names the user's file."""
    if e.errno in _FULL and not _STAGED.match(os.path.basename(name)):
        what = "no space left on the device" if e.errno == errno.ENOSPC else "the disk quota is exceeded"
        raise FairsplineError(f"{what} writing {name}; free some space or choose another folder") from None


def _being_written(tmps, shown):
    """The output whose temporary file was written last: the one a full disk stopped."""
    times = []
    for tmp, name in zip(tmps, shown):
        with contextlib.suppress(OSError):
            times.append((os.stat(tmp).st_mtime_ns, os.path.getsize(tmp), name))
    return max(times)[2] if times else shown[0]


def _renameat2():
    """libc's ``renameat2`` (Linux 3.15+, glibc 2.28+), or None."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = [] if os.name == "posix" else [None]
_AT_FDCWD, _RENAME_NOREPLACE = -100, 1


def _place(tmp, path):
    """Move ``tmp`` to ``path`` unless ``path`` exists, as one step of the file system, so two runs
    cannot both find the name free and then replace each other: ``renameat2(RENAME_NOREPLACE)`` where
    the kernel and file system have it, else a hard link (which fails on an existing name) and unlink.

    Raises
    ------
    FileExistsError
        ``path`` exists.
    """
    if not _RENAMEAT2:
        _RENAMEAT2.append(_renameat2())
    fn = _RENAMEAT2[0]
    if fn is not None:
        import ctypes

        if fn(_AT_FDCWD, os.fsencode(tmp), _AT_FDCWD, os.fsencode(path), _RENAME_NOREPLACE) == 0:
            return
        err = ctypes.get_errno()
        if err == errno.EEXIST:
            raise FileExistsError(err, os.strerror(err), path)
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):  # a real failure, not a missing feature
            raise OSError(err, os.strerror(err), path)
    try:
        os.link(tmp, path)  # fails with FileExistsError on an existing name
    except FileExistsError:
        raise
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV):
            raise
        # a file system without hard links (FAT, some network shares): the check and the rename are
        # two steps there, the best it allows
        if os.path.lexists(path):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), path) from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


@contextlib.contextmanager
def _sigint_held():
    """Hold a Ctrl-C (SIGINT) until the block ends, then raise it.  Only the main thread can change
    signal handlers; elsewhere (a Dask worker thread) the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    try:
        previous = signal.signal(signal.SIGINT, lambda *a: caught.append(a))
    except ValueError:  # not the main interpreter
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        if callable(previous):
            previous(*caught[0])
        elif previous == signal.SIG_DFL:
            raise KeyboardInterrupt


@contextlib.contextmanager
def atomic_path(path, *, overwrite=True):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` at once, else it is removed.

    So a reader never sees a half-written file, and an interrupted run leaves the old file (or none).

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    overwrite : bool
        Replace an existing file; if False, one that appeared since it was checked is an error
        (:func:`staged_outputs`).

    Yields
    ------
    str
        A hidden temporary file in the same folder, with the same extension (writers that go by it,
        such as PNG, still work).
    """
    with staged_outputs([path], overwrite=overwrite) as (tmp,):
        yield tmp


def jsonable(x):
    """Plain Python data (dicts, lists, floats) from results holding numpy values, for JSON.

    Parameters
    ----------
    x : object
        Dicts, lists, tuples, numpy arrays and scalars, nested.

    Returns
    -------
    object
        The same with numpy values as Python ones; NaN and infinity become None (JSON has neither).
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None  # JSON has no NaN or infinity
    return x


def write_json(path, data, *, overwrite=False, input_paths=()):
    """Write ``data`` as JSON, atomically, under the same rules as meshes (:func:`check_output`).

    Parameters
    ----------
    path : str or PathLike
        A ``.json`` file.
    data : object
        Anything :func:`jsonable` converts.
    overwrite, input_paths
        As for :func:`check_output`.

    Returns
    -------
    str
        The path written.
    """
    import json

    path, _, _ = check_output(path, overwrite=overwrite, input_paths=input_paths, formats=(".json",))
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "w") as fh:
        json.dump(jsonable(data), fh, indent=1, default=str)
    return path


def check_holds(path, faces=None, edges=None):
    """Refuse a mesh its format cannot hold: STL holds triangles only, so neither edges (a curve) nor
    points alone.  Checked before anything is written, naming the file the user asked for.

    Parameters
    ----------
    path : str or PathLike
    faces, edges : array_like or None
        The mesh's faces and edges (None or empty for none).
    """
    if os.path.splitext(os.fspath(path))[1].lower() != ".stl":
        return
    if edges is not None and np.size(edges):
        raise FairsplineError(f"{os.fspath(path)}: STL cannot hold edges (a curve); write .ply or .obj")
    if faces is None or not np.size(faces):
        raise FairsplineError(
            f"{os.fspath(path)}: STL holds only triangles and this result has none (only points); write .ply or .obj"
        )


def write_mesh(
    path,
    vertices,
    faces,
    *,
    vertex_colors=None,
    vertex_quality=None,
    attributes=None,
    overwrite=False,
    input_paths=(),
    edges=None,
):
    """Write a triangle mesh as PLY (binary: colour, quality and ``attributes`` as float vertex
    properties), OBJ (vertex colours as ``v x y z r g b``) or STL, chosen by extension.
    ``edges`` (e, 2) are written as a PLY ``edge`` element or OBJ ``l`` lines (curves).

    Written atomically (a temporary file in the same folder, then ``os.replace``).  Refuses to write
    onto any of ``input_paths`` (links included), or onto an existing file unless ``overwrite``.

    Parameters
    ----------
    path : str or PathLike
        ``.ply``, ``.obj`` or ``.stl`` (:data:`fairspline.io.MESH_FORMATS`).
    vertices : (n, 3) array_like
        Finite coordinates.
    faces : (k, 3) int array_like or None
    vertex_colors : (n, 3) or (n, 4) array_like, optional
        uint8, or floats in [0, 1].
    vertex_quality : (n,) array_like, optional
    attributes : dict of str to (n,) array_like, optional
        Extra float vertex properties (PLY only), e.g. ``curvature_mean``.
    overwrite, input_paths
        As for :func:`check_output`.
    edges : (e, 2) int array_like, optional

    Returns
    -------
    str
        The path written.
    """
    path, ext, folder = check_output(path, overwrite=overwrite, input_paths=input_paths)
    v, f, e, col, q, attrs = mesh_arrays(
        path,
        vertices,
        faces,
        vertex_colors=vertex_colors,
        vertex_quality=vertex_quality,
        attributes=attributes,
        edges=edges,
    )
    check_holds(path, f, e)
    if ext == ".stl" and len(v) and np.abs(v).max() > np.finfo(np.float32).max:
        raise FairsplineError(f"{path}: coordinates beyond STL's single precision (3.4e38); write .ply or .obj")
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "wb") as fh:
        WRITERS[ext](fh, v, f, col, q, attrs, e)
    return path


def mesh_arrays(path, vertices, faces, *, vertex_colors=None, vertex_quality=None, attributes=None, edges=None):
    """The arrays :func:`write_mesh` writes, checked: what a mesh file of ``path`` would hold.

    The MeshLab plugin's in-process engine hands these to MeshLab instead of a file, so that a layer is
    the same there, value for value, as the PLY the CLI writes.

    Parameters
    ----------
    path : str
        Names the mesh in the messages.
    vertices, faces, vertex_colors, vertex_quality, attributes, edges
        As for :func:`write_mesh`.

    Returns
    -------
    tuple
        ``(v, f, e, colors, quality, attributes)``: float64 (n, 3), int64 (k, 3) and (e, 2), uint8 (n, 4)
        RGBA or None, float64 (n,) or None, and a dict of float64 (n,) arrays by property name.
    """
    v = np.asarray(vertices)
    for name, a in (("vertices", v), ("vertex_quality", vertex_quality)):
        if a is not None and np.asarray(a).dtype.kind not in "biuf":  # complex would lose its imaginary part
            raise FairsplineError(f"{path}: {name} must be real numbers, got dtype {np.asarray(a).dtype}")
    v = v.astype(np.float64, copy=False)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise FairsplineError(f"{path}: vertices must be a finite (n, 3) array, got shape {v.shape}")
    n = len(v)
    f = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces)
    if f.size and (
        f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer) or f.min() < 0 or f.max() >= n
    ):
        raise FairsplineError(f"{path}: faces must be (k, 3) integer indices into the {n} vertices")
    f = f.reshape(-1, 3).astype(np.int64)
    e = np.zeros((0, 2), np.int64) if edges is None else np.asarray(edges)
    if e.size and (
        e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer) or e.min() < 0 or e.max() >= n
    ):
        raise FairsplineError(f"{path}: edges must be (e, 2) integer indices into the {n} vertices")
    e = e.reshape(-1, 2).astype(np.int64)
    col = None if vertex_colors is None else _colors_u8(vertex_colors, n, path)
    q = None
    if vertex_quality is not None:
        q = np.asarray(vertex_quality, np.float64).reshape(-1)
        if q.size != n:
            raise FairsplineError(f"{path}: vertex_quality has {q.size} values for {n} vertices")
    attrs = {}
    for name, a in (attributes or {}).items():
        key = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
        if not key or key in ("x", "y", "z", "red", "green", "blue", "alpha", "quality"):
            raise FairsplineError(f"{path}: attribute name {name!r} is empty or clashes with a standard property")
        a = np.asarray(a, np.float64).reshape(-1)
        if a.size != n:
            raise FairsplineError(f"{path}: attribute {name!r} has {a.size} values for {n} vertices")
        attrs[key] = a
    return v, f, e, col, q, attrs

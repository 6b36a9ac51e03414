# SPDX-License-Identifier: GPL-3.0-or-later
"""Triangle-mesh topology for hole filling: oriented boundary loops, manifold checks, vertex rings.

Numbers in, numbers out: faces are an (k, 3) integer array, vertices are indices.  A *half-edge*
a -> b is an edge as a face lists it; an edge is a *boundary* edge when one face uses it.  A hole's
loop is walked along its boundary half-edges, so it runs the way the faces around it run: the faces
that close the hole must use each of its edges the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import FairsplineError

__all__ = [
    "MeshTopology",
    "Adjacency",
    "mesh_topology",
    "boundary_loops",
    "simple_loops",
    "vertex_adjacency",
    "vertex_rings",
    "faces_within",
    "sorted_unique",
    "sorted_setdiff",
    "median",
]


@dataclass(frozen=True)
class MeshTopology:
    """What hole filling needs to know about a mesh's edges.

    loops : list of (m,) int arrays, each a boundary loop in the direction its faces run, walked
        through the faces' fans (:func:`boundary_loops`); empty where a non-manifold edge makes the
        loops ambiguous.
    nonmanifold_edges : (e, 2) vertex pairs used by more than two faces.
    misoriented_edges : (e, 2) vertex pairs used twice in the same direction (flipped neighbours).
    bad_rim_vertices : pinch vertices, visited more than once by the loops: two holes touch there, or
        one rim touches itself (:func:`simple_loops` splits it).
    """

    loops: list
    nonmanifold_edges: np.ndarray
    misoriented_edges: np.ndarray
    bad_rim_vertices: np.ndarray


def sorted_unique(a):
    """The sorted distinct values of an integer array, by a sort: :func:`numpy.unique` without its
    optional outputs asks ``numpy.ma`` whether the array is masked, and so imports it (numpy 2.4), some
    20-30 ms of a mesh fill's start-up.

    Parameters
    ----------
    a : array_like of int

    Returns
    -------
    (k,) array
        The distinct values of ``a``, ascending (``np.unique(a)``).
    """
    a = np.sort(np.ravel(a))
    return a[np.r_[True, a[1:] != a[:-1]]] if a.size else a


def sorted_setdiff(a, b):
    """``np.setdiff1d(a, b)`` for integer arrays, by sorts (see :func:`sorted_unique`).

    Parameters
    ----------
    a, b : array_like of int

    Returns
    -------
    (k,) array
        The distinct values of ``a`` not in ``b``, ascending.
    """
    u = sorted_unique(a)
    bs = np.sort(np.ravel(b))
    if not bs.size:
        return u
    at = np.minimum(np.searchsorted(bs, u), bs.size - 1)
    return u[bs[at] != u]


def median(x):
    """``np.median`` of a finite 1-D array by a partition: numpy's checks for NaN through ``numpy.ma``,
    which it imports (see :func:`sorted_unique`).

    Parameters
    ----------
    x : array_like of float

    Returns
    -------
    float
    """
    a = np.asarray(x, float).ravel()
    if not a.size or not np.isfinite(a).all():
        return float(np.median(a))
    k = a.size // 2
    part = np.partition(a, [k - 1, k] if a.size % 2 == 0 else k)
    return float(part[k] if a.size % 2 else 0.5 * (part[k - 1] + part[k]))


def _half_edges(faces):
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    h = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    return h[h[:, 0] != h[:, 1]]  # degenerate faces' collapsed edges are no edges


def boundary_loops(faces, n_vertices=None):
    """Every boundary loop of a triangle mesh, as ordered vertex indices, walked through the faces.

    A boundary edge belongs to one face.  From a loop's edge ``(a, b)`` the next one is found by turning
    around ``b`` through the faces of its fan (across edges shared by two faces) until the fan ends in a
    boundary edge ``(b, c)``.  So at a pinch vertex, where two loops (or a loop and itself) touch, the
    walk stays in its own fan, which following vertex adjacency cannot tell apart; the faces'
    orientation need not be consistent.  A loop through a pinch vertex of its own lists that vertex
    once per visit (:func:`simple_loops` splits it).

    Parameters
    ----------
    faces : (k, 3) int array
    n_vertices : int, optional
        Number of vertices (default: ``faces.max() + 1``).

    Returns
    -------
    list of (m_i,) int arrays
        One per loop, without the first vertex repeated; in the faces' orientation where it is
        consistent (a loop runs each of its edges the way its face lists it).

    Raises
    ------
    FairsplineError
        Where the boundary runs through an edge shared by more than two faces, or a boundary edge is
        reached twice (duplicated faces).
    """
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]  # degenerate faces have no fan
    if not len(f):
        return []
    n = int(f.max()) + 1 if n_vertices is None else int(n_vertices)
    a = f.ravel()  # slot 3 i + s: the edge of face i from its corner s to corner s + 1
    b = f[:, [1, 2, 0]].ravel()
    key = np.minimum(a, b) * np.int64(n) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    new = np.r_[True, ks[1:] != ks[:-1]]
    eid = np.empty(len(ks), np.int64)
    eid[order] = np.cumsum(new) - 1
    count = np.bincount(eid)
    mate = np.full(len(ks), -1, np.int64)  # the other face's slot of an edge shared by exactly two faces
    pair = np.flatnonzero(~new)
    pair = pair[count[eid[order[pair]]] == 2]
    mate[order[pair]], mate[order[pair - 1]] = order[pair - 1], order[pair]
    border = count[eid] == 1
    used = np.zeros(len(ks), bool)
    loops = []
    for k0 in np.flatnonzero(border):
        if used[k0]:
            continue
        used[k0] = True
        loop, here, k = [int(a[k0])], int(b[k0]), k0
        while True:
            k = _next_border_slot(k, here, a, b, mate, border)
            if k == k0:
                break
            if used[k]:  # a boundary edge reached twice: duplicated faces or a broken fan
                raise FairsplineError(
                    "the mesh's boundary could not be followed (a boundary edge is reached "
                    "twice); remove duplicated faces and repair non-manifold edges first"
                )
            used[k] = True
            loop.append(here)
            here = int(b[k]) if a[k] == here else int(a[k])
        loops.append(np.array(loop, np.int64))
    return loops


def _next_border_slot(k, v, a, b, mate, border):
    """Turn around vertex ``v`` from slot ``k`` through its fan of faces to the next boundary slot."""
    for _ in range(len(a)):
        face = int(k) // 3
        k = next(j for j in range(3 * face, 3 * face + 3) if j != k and v in (a[j], b[j]))
        if border[k]:
            return k
        if mate[k] < 0:
            raise FairsplineError(
                "the boundary runs through a non-manifold edge (one shared by more than two "
                "faces), so its loops are ambiguous; repair non-manifold edges first (MeshLab: "
                "Cleaning and Repairing)"
            )
        k = mate[k]
    raise FairsplineError("the mesh's boundary could not be followed; clean the mesh and try again")


def simple_loops(loop):
    """A boundary loop split at the vertices it visits more than once into loops that visit each once.

    A rim that touches itself at a vertex (a pinch) bounds two holes there; each piece is one of them.

    Parameters
    ----------
    loop : (m,) int array, as :func:`boundary_loops` gives.

    Returns
    -------
    list of (m_i,) int arrays, each without repeated vertices, in the loop's direction.
    """
    out, stack, where = [], [], {}
    for v in (int(x) for x in loop):
        if v in where:  # close the piece from v's last visit to here
            i = where[v]
            piece = stack[i:]
            del stack[i + 1 :]
            for w in piece[1:]:
                where.pop(w, None)
            if len(piece) >= 3:
                out.append(np.array(piece, np.int64))
            continue
        where[v] = len(stack)
        stack.append(v)
    if len(stack) >= 3:
        out.append(np.array(stack, np.int64))
    return out


def mesh_topology(faces, n_vertices):
    """Boundary loops and defects of a triangle mesh (see :class:`MeshTopology`).

    Parameters
    ----------
    faces : (k, 3) int array of vertex indices.
    n_vertices : number of vertices (indices are below it).

    Returns
    -------
    MeshTopology
    """
    h = _half_edges(faces)
    n = np.int64(n_vertices)
    und = np.sort(h, axis=1)
    key = und[:, 0] * n + und[:, 1]
    uniq, count = np.unique(key, return_counts=True)
    nonmanifold = np.stack([uniq[count > 2] // n, uniq[count > 2] % n], 1)
    # an edge used twice must be used once each way
    dkey = h[:, 0] * n + h[:, 1]
    d_uniq, dcount = np.unique(dkey, return_counts=True)
    twice = d_uniq[dcount > 1]
    misoriented = np.stack([twice // n, twice % n], 1)
    try:
        loops = boundary_loops(faces, n_vertices)
    except FairsplineError:  # through a non-manifold edge: the loops are ambiguous (nonmanifold_edges says so)
        loops = []
    visits = np.bincount(np.concatenate(loops), minlength=n_vertices) if loops else np.zeros(n_vertices, int)
    bad = np.flatnonzero(visits > 1)
    return MeshTopology(loops, nonmanifold, misoriented, bad)


class Adjacency:
    """A mesh's vertex adjacency in compressed rows, without scipy: the neighbours of vertex v are
    ``indices[indptr[v]:indptr[v + 1]]``, sorted (what a scipy CSR matrix of it holds, so either serves
    :func:`vertex_rings` and the patches' ring searches)."""

    __slots__ = ("indptr", "indices", "shape")

    def __init__(self, indptr, indices, n):
        self.indptr, self.indices, self.shape = indptr, indices, (n, n)


def vertex_adjacency(faces, n_vertices):
    """Which vertices share an edge, in either direction (:class:`Adjacency`).

    Parameters
    ----------
    faces : (k, 3) int array.  n_vertices : int.

    Returns
    -------
    Adjacency
    """
    h = _half_edges(faces)
    n = np.int64(n_vertices)
    key = np.sort(np.r_[h[:, 0] * n + h[:, 1], h[:, 1] * n + h[:, 0]])
    key = key[np.r_[True, key[1:] != key[:-1]]] if key.size else key  # np.unique's hash table is slower here
    rows, cols = np.divmod(key, n)
    indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=int(n)))]
    return Adjacency(indptr, cols, int(n))


def _adjacency(faces, n_vertices):
    """The vertex adjacency as a scipy CSR matrix of booleans (for graph algorithms on it)."""
    import scipy.sparse as sp

    h = _half_edges(faces)
    a = sp.coo_matrix((np.ones(len(h), bool), (h[:, 0], h[:, 1])), shape=(n_vertices, n_vertices)).tocsr()
    return (a + a.T).astype(bool).tocsr()


def vertex_rings(faces, n_vertices, seeds, rings, adjacency=None):
    """Graph distance (in edges, up to ``rings``) of every vertex from ``seeds``; -1 beyond.

    Parameters
    ----------
    faces : (k, 3) int array.  n_vertices : int.  seeds : vertex indices (distance 0).
    rings : how many rings of neighbours to reach.
    adjacency : the mesh's vertex adjacency, if already built (:func:`vertex_adjacency`, or a scipy
        CSR matrix, :func:`_adjacency`).

    Returns
    -------
    (n_vertices,) int array
    """
    A = vertex_adjacency(faces, n_vertices) if adjacency is None else adjacency
    indptr, indices = A.indptr, A.indices
    dist = np.full(n_vertices, -1, np.int64)
    front = sorted_unique(np.asarray(seeds, np.int64))
    dist[front] = 0
    for k in range(1, int(rings) + 1):
        # the neighbours of the front: the rows' index ranges, concatenated
        lo, hi = indptr[front], indptr[front + 1]
        run = hi - lo
        at = np.repeat(lo - np.r_[0, np.cumsum(run)[:-1]], run) + np.arange(int(run.sum()))
        reach = indices[at]
        front = sorted_unique(reach[dist[reach] < 0])
        if not front.size:
            break
        dist[front] = k
    return dist


def faces_within(faces, dist):
    """The faces whose three vertices lie within the rings.

    Parameters
    ----------
    faces : (k, 3) int array.  dist : (n,) int, as :func:`vertex_rings` gives (-1: beyond).

    Returns
    -------
    int ndarray of face indices
    """
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    return np.flatnonzero((dist[f] >= 0).all(axis=1))

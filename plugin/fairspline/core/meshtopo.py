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

__all__ = ["MeshTopology", "mesh_topology", "vertex_rings", "faces_within", "boundary_components"]


@dataclass(frozen=True)
class MeshTopology:
    """What hole filling needs to know about a mesh's edges.

    loops : list of (m,) int arrays, each a boundary loop in the direction its faces run.
    nonmanifold_edges : (e, 2) vertex pairs used by more than two faces.
    misoriented_edges : (e, 2) vertex pairs used twice in the same direction (flipped neighbours).
    bad_rim_vertices : vertices with more than one boundary edge out (or in): pinched rims where two
        holes touch, or rims through a flipped face; their loops are not walked.
    """

    loops: list
    nonmanifold_edges: np.ndarray
    misoriented_edges: np.ndarray
    bad_rim_vertices: np.ndarray


def _half_edges(faces):
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    h = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    return h[h[:, 0] != h[:, 1]]  # degenerate faces' collapsed edges are no edges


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
    uniq, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    nonmanifold = np.stack([uniq[count > 2] // n, uniq[count > 2] % n], 1)
    # an edge used twice must be used once each way
    dkey = h[:, 0] * n + h[:, 1]
    d_uniq, dcount = np.unique(dkey, return_counts=True)
    twice = d_uniq[dcount > 1]
    misoriented = np.stack([twice // n, twice % n], 1)
    border = h[count[inv] == 1]
    out_deg = np.bincount(border[:, 0], minlength=n_vertices)
    in_deg = np.bincount(border[:, 1], minlength=n_vertices)
    rim = np.flatnonzero((out_deg > 0) | (in_deg > 0))
    bad = rim[(out_deg[rim] != 1) | (in_deg[rim] != 1)]
    nxt = np.full(n_vertices, -1, np.int64)
    ok = (out_deg[border[:, 0]] == 1) & (in_deg[border[:, 0]] == 1)
    nxt[border[ok, 0]] = border[ok, 1]
    badset = np.zeros(n_vertices, bool)
    badset[bad] = True
    seen = np.zeros(n_vertices, bool)
    loops = []
    for s in border[ok, 0]:
        if seen[s]:
            continue
        loop = [s]
        seen[s] = True
        cur = nxt[s]
        closed = True
        while cur != s:
            if cur < 0 or badset[cur] or seen[cur]:
                closed = False
                break
            seen[cur] = True
            loop.append(cur)
            cur = nxt[cur]
        if closed and len(loop) >= 3:
            loops.append(np.array(loop, np.int64))
    return MeshTopology(loops, nonmanifold, misoriented, bad)


def _adjacency(faces, n_vertices):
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
    adjacency : the mesh's (n, n) bool vertex adjacency, if already built (:func:`_adjacency`).

    Returns
    -------
    (n_vertices,) int array
    """
    A = _adjacency(faces, n_vertices) if adjacency is None else adjacency
    dist = np.full(n_vertices, -1, np.int64)
    front = np.zeros(n_vertices, bool)
    front[np.asarray(seeds, np.int64)] = True
    dist[front] = 0
    for k in range(1, int(rings) + 1):
        reach = (A @ front.astype(np.int8)) > 0
        front = reach & (dist < 0)
        if not front.any():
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


def boundary_components(faces, n_vertices):
    """The boundary vertices of a mesh grouped by connected piece of boundary edges.

    Unlike :class:`MeshTopology`'s loops, pieces that pinch (bow-tie vertices) are one piece each, as
    :func:`fairspline.core.tessellate.boundary_loops` counts them.

    Parameters
    ----------
    faces : (k, 3) int array.  n_vertices : int.

    Returns
    -------
    list of (m,) int arrays of vertex indices
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    h = _half_edges(faces)
    und = np.sort(h, axis=1)
    uniq, count = np.unique(und, axis=0, return_counts=True)
    border = uniq[count == 1]
    if not len(border):
        return []
    g = sp.coo_matrix((np.ones(len(border)), (border[:, 0], border[:, 1])), shape=(n_vertices, n_vertices))
    _, lab = connected_components(g, directed=False)
    nodes = np.unique(border)
    order = np.argsort(lab[nodes], kind="stable")
    nodes = nodes[order]
    cuts = np.flatnonzero(np.diff(lab[nodes])) + 1
    return np.split(nodes, cuts)

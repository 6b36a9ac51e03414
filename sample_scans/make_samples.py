#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Generate small scans with known truth for fairspline's scan stage, tests and demos.

    python sample_scans/make_samples.py [OUTDIR]      (default: sample_scans/out/, git-ignored)

Every sample is deterministic (fixed seeds) and is written next to its truth (``*_truth.npz``).
Each ``make_*`` function takes an output folder, writes the files and returns a dict with the truth
arrays and the paths, so tests can generate the samples in a temporary folder::

    spec = importlib.util.spec_from_file_location("make_samples", ".../sample_scans/make_samples.py")

Samples
-------
rangemap  ``rangemap.ply``: a perspective range map (camera element in MeshLab/VCG layout, grid
          faces) of a bumpy blob with a hole, dropouts and a floating island; truth = pixel of each
          vertex.
sheet     ``sheet.ply`` (unorganised point cloud) and ``sheet.ptx`` (organised, 0 0 0 = dropout) of a
          noisy tilted bumpy sheet with a hole and random dropouts; truth = clean grid and mask.
head      ``head.ply``: a 360 degree head-like scan on a (height, angle) lattice, tilted axis, with a
          missing patch; truth = lattice and radius function.
dem       ``dem.asc`` and ``dem.npz``: a terrain height field with a NODATA lake; truth = clean z.
profile   ``profile.ply``: a noisy face-profile curve (vertices + edges) with a gap, and
          ``table2.ply``: the paper's Table 2 data set (a jump between x = 4 and x = 5).
tube      ``tube.ply``: an open cylinder, whose two ends are tubular holes (no height field).

Holes punched into a real mesh (pymeshlab's ``bunny.obj``, read from the installed package, never
copied): :func:`punch_holes` cuts discs of faces at smooth, well separated spots and keeps the cut
faces as the truth; :func:`make_holed_bunny` writes the holed mesh and its truth; :func:`make_ear_band`
cuts a band around one of the bunny's ears (two tubular holes).
"""

from __future__ import annotations

import os
import struct
import sys

import numpy as np

from fairspline.io import write_mesh

HERE = os.path.dirname(os.path.abspath(__file__))

__all__ = [
    "make_rangemap",
    "make_sheet",
    "make_head",
    "make_dem",
    "make_profile",
    "make_tube",
    "make_all",
    "write_ply",
    "punch_holes",
    "make_holed_bunny",
    "make_ear_band",
]


def write_ply(path, vertices, faces=None, edges=None, camera=None):
    """Binary PLY with optional VCG camera element, faces and edges (what MeshLab writes for range maps)."""
    v = np.asarray(vertices, np.float32)
    head = ["ply", "format binary_little_endian 1.0", "comment fairspline sample"]
    body = []
    if camera is not None:
        names = [
            "view_px",
            "view_py",
            "view_pz",
            "x_axisx",
            "x_axisy",
            "x_axisz",
            "y_axisx",
            "y_axisy",
            "y_axisz",
            "z_axisx",
            "z_axisy",
            "z_axisz",
            "focal",
            "scalex",
            "scaley",
            "centerx",
            "centery",
        ]
        head.append("element camera 1")
        head += [f"property float {n}" for n in names]
        head += ["property int viewportx", "property int viewporty"]
        head += [f"property float k{i}" for i in range(1, 5)]
        vals = np.r_[
            camera["position"],
            np.asarray(camera["rotation"]).ravel(),
            camera["focal"],
            camera["pixel_size"],
            camera["center"],
        ].astype("<f4")
        body.append(vals.tobytes() + struct.pack("<ii", *map(int, camera["viewport"])) + bytes(16))
    head += [f"element vertex {len(v)}", "property float x", "property float y", "property float z"]
    body.append(v.astype("<f4").tobytes())
    if faces is not None:
        f = np.asarray(faces, np.int64)
        head += [f"element face {len(f)}", "property list uchar int vertex_indices"]
        fa = np.empty(len(f), np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
        fa["n"], fa["i"] = 3, f
        body.append(fa.tobytes())
    if edges is not None:
        e = np.asarray(edges, "<i4")
        head += [f"element edge {len(e)}", "property int vertex1", "property int vertex2"]
        body.append(e.tobytes())
    head.append("end_header")
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        for b in body:
            fh.write(b)
    return path


def _grid_faces(index):
    """Triangles of the grid quads whose four corners exist (index: (nr, nc) vertex id or -1)."""
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    ok = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    return np.concatenate([np.stack([a[ok], b[ok], c[ok]], 1), np.stack([b[ok], d[ok], c[ok]], 1)])


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def make_rangemap(outdir, seed=1):
    """Perspective range map: 60 x 44 pixels of a 96 x 72 camera, bumpy blob at depth ~100."""
    rng = np.random.default_rng(seed)
    cam = {
        "position": np.array([1.0, -2.0, 30.0]),
        "rotation": np.diag([1.0, 1.0, -1.0]),
        "focal": 12.0,
        "pixel_size": np.array([0.04, 0.04]),
        "center": np.array([48.0, 36.0]),
        "viewport": (96, 72),
    }
    cols, rows = np.meshgrid(np.arange(18, 78), np.arange(14, 58))  # pixel (x = col, y = row)
    x = (cols - cam["center"][0]) * cam["pixel_size"][0] / cam["focal"]
    y = (rows - cam["center"][1]) * cam["pixel_size"][1] / cam["focal"]
    depth = 100.0 - 8 * np.exp(-((cols - 48) ** 2 + (rows - 36) ** 2) / 300.0) + 1.5 * np.sin(cols / 5.0)
    pc = np.stack([x * depth, y * depth, depth], -1)
    world = pc @ cam["rotation"] + cam["position"]  # rotation rows are the camera axes
    meas = np.ones(cols.shape, bool)
    meas[(cols - 60) ** 2 + (rows - 30) ** 2 < 16] = False  # a hole
    meas &= rng.random(cols.shape) > 0.02  # dropouts
    meas[:8, 40] = False  # a one-pixel crack opening onto the top edge (a scanner stripe)
    meas[:5, :5] = False
    island = np.zeros_like(meas)
    island[:2, :2] = True  # a 4-pixel floating island in the corner
    meas |= island
    index = np.full(cols.shape, -1)
    index[meas] = np.arange(meas.sum())
    faces = _grid_faces(index)
    verts = world[meas]
    pix = np.stack([cols[meas], rows[meas]], 1)
    path = write_ply(os.path.join(outdir, "rangemap.ply"), verts, faces, camera=cam)
    truth = os.path.join(outdir, "rangemap_truth.npz")
    np.savez(truth, pixel=pix, vertices=verts, faces=faces, mask=meas, island=island)
    return {
        "path": path,
        "truth_path": truth,
        "pixel": pix,
        "vertices": verts.astype(np.float32).astype(float),
        "faces": faces,
        "camera": cam,
        "mask": meas,
        "island": island,
    }


def make_sheet(outdir, seed=2, nu=48, nv=32, spacing=1.0, noise=0.02):
    """Tilted bumpy sheet on a nu x nv lattice, noisy along its normal, with a hole and dropouts."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    x, y = i * spacing, j * spacing
    z = 2.0 * np.exp(-((x - 14) ** 2 + (y - 12) ** 2) / 40.0) - 1.2 * np.exp(-((x - 34) ** 2 + (y - 20) ** 2) / 60.0)
    clean = np.stack([x, y, z], -1)
    R, t = _rotation(seed), np.array([5.0, -3.0, 12.0])
    clean_w = clean @ R.T + t
    normal = R[:, 2]
    noisy = clean_w + rng.normal(0, noise, size=(nu, nv, 1)) * normal
    mask = np.ones((nu, nv), bool)
    mask[(x - 30) ** 2 + (y - 10) ** 2 < 12] = False
    mask &= rng.random((nu, nv)) > 0.03
    pts = noisy[mask]
    ply = write_mesh(os.path.join(outdir, "sheet.ply"), pts, None, overwrite=True)
    # organised version, PTX: columns = nu lines of nv rows each (PTX stores column-major)
    ptx = os.path.join(outdir, "sheet.ptx")
    org = np.where(mask[..., None], noisy, 0.0).reshape(-1, 3)
    with open(ptx, "w") as fh:
        fh.write(f"{nu}\n{nv}\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
        fh.write("".join("%.9g %.9g %.9g 0.5\n" % tuple(p) for p in org))
    truth = os.path.join(outdir, "sheet_truth.npz")
    np.savez(truth, grid=clean_w, noisy=noisy, mask=mask, spacing=spacing, noise=noise, rotation=R)
    return {
        "ply": ply,
        "ptx": ptx,
        "truth_path": truth,
        "grid": clean_w,
        "noisy": noisy,
        "mask": mask,
        "points": pts,
        "spacing": spacing,
        "noise": noise,
        "normal": normal,
    }


def make_head(outdir, seed=3, nh=64, nang=96, step=1.0):
    """360 degree head-like scan: nh heights x nang angles, arc step = height step = ``step``."""
    rng = np.random.default_rng(seed)
    R0 = nang * step / (2 * np.pi)
    h = np.arange(nh) * step
    th = 2 * np.pi * np.arange(nang) / nang
    H, T = np.meshgrid(h, th, indexing="ij")
    r = R0 + 1.2 * np.cos(2 * T) + 0.8 * np.cos(3 * T) * np.sin(np.pi * H / h[-1])
    local = np.stack([r * np.cos(T), r * np.sin(T), H], -1)
    Rm, t = _rotation(seed), np.array([10.0, 20.0, -5.0])
    world = local @ Rm.T + t
    mask = np.ones((nh, nang), bool)
    mask[20:30, 40:52] = False  # e.g. hair the scanner missed
    mask &= rng.random(mask.shape) > 0.01
    pts = world[mask]
    ply = write_mesh(os.path.join(outdir, "head.ply"), pts, None, overwrite=True)
    truth = os.path.join(outdir, "head_truth.npz")
    np.savez(truth, grid=world, mask=mask, axis=Rm[:, 2], radius=r, step=step)
    return {
        "ply": ply,
        "truth_path": truth,
        "grid": world,
        "mask": mask,
        "points": pts,
        "axis": Rm[:, 2],
        "step": step,
        "radius": r,
    }


def make_dem(outdir, seed=4, ny=30, nx=40, cellsize=2.5, origin=(1000.0, 2000.0), nodata=-9999.0):
    """Terrain height field z (ny, nx), rows along y (south to north), with a NODATA lake."""
    rng = np.random.default_rng(seed)
    x = origin[0] + np.arange(nx) * cellsize
    y = origin[1] + np.arange(ny) * cellsize
    X, Y = np.meshgrid(x, y)
    z = 50 + 10 * np.sin((X - origin[0]) / 20.0) * np.cos((Y - origin[1]) / 15.0) + 0.05 * rng.normal(size=X.shape)
    valid = np.ones_like(z, bool)
    valid[((X - x[25]) / 12) ** 2 + ((Y - y[10]) / 8) ** 2 < 1] = False
    zfile = np.where(valid, z, nodata)
    asc = os.path.join(outdir, "dem.asc")
    with open(asc, "w") as fh:
        fh.write(
            f"ncols {nx}\nnrows {ny}\nxllcorner {origin[0] - cellsize / 2}\nyllcorner {origin[1] - cellsize / 2}\n"
            f"cellsize {cellsize}\nNODATA_value {nodata}\n"
        )
        for row in zfile[::-1]:  # ESRI grids list the northern row first
            fh.write(" ".join("%.6f" % val for val in row) + "\n")
    npz = os.path.join(outdir, "dem.npz")
    np.savez(npz, z=zfile, spacing=cellsize, origin=np.array(origin), nodata=nodata)
    truth = os.path.join(outdir, "dem_truth.npz")
    np.savez(truth, z=z, valid=valid, spacing=cellsize, origin=np.array(origin))
    return {
        "asc": asc,
        "npz": npz,
        "truth_path": truth,
        "z": z,
        "valid": valid,
        "spacing": cellsize,
        "origin": origin,
        "nodata": nodata,
    }


TABLE2 = np.array(
    [[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], [0.0, 0.1, 0.2, 0.4, 1.0, 6.6, 7.2, 7.4, 7.5, 7.6]]
).T


def make_profile(outdir, seed=5, n=119, gap=(60, 72), noise=0.15):
    """A noisy face-like profile of ``n`` points (like the paper's Fig. 6) with the points in ``gap``
    missing, as a PLY of vertices + edges (no edge bridges the gap); and the paper's Table 2 points."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    yv = 100 * s
    xv = 8 * np.exp(-(((s - 0.55) / 0.05) ** 2)) + 3 * np.sin(6 * s) + 2 * np.exp(-(((s - 0.3) / 0.04) ** 2))
    clean = np.stack([xv, yv, np.zeros(n)], 1)
    noisy = clean + np.c_[rng.normal(0, noise, (n, 2)), np.zeros(n)]
    keep = np.ones(n, bool)
    keep[gap[0] : gap[1]] = False
    idx = np.flatnonzero(keep)
    pts = noisy[idx]
    edges = np.array([(k, k + 1) for k in range(len(idx) - 1) if idx[k + 1] == idx[k] + 1])
    ply = write_ply(os.path.join(outdir, "profile.ply"), pts, edges=edges)
    t2 = write_ply(
        os.path.join(outdir, "table2.ply"),
        np.c_[TABLE2, np.zeros(len(TABLE2))],
        edges=np.stack([np.arange(9), np.arange(1, 10)], 1),
    )
    truth = os.path.join(outdir, "profile_truth.npz")
    np.savez(truth, clean=clean, kept=keep, points=pts, edges=edges, table2=TABLE2)
    return {"ply": ply, "table2": t2, "truth_path": truth, "clean": clean, "kept": keep, "points": pts, "edges": edges}


def make_tube(outdir, n_around=48, n_along=30, radius=1.0, length=4.0):
    """An open cylinder along z: both ends are boundary loops around a tube, not height fields."""
    a = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0.0, length, n_along)
    A, Z = np.meshgrid(a, z, indexing="ij")
    verts = np.stack([radius * np.cos(A), radius * np.sin(A), Z], -1).reshape(-1, 3)
    idx = np.arange(n_around * n_along).reshape(n_around, n_along)
    i0, i1 = idx, np.roll(idx, -1, axis=0)
    a0, b0, a1, b1 = i0[:, :-1], i0[:, 1:], i1[:, :-1], i1[:, 1:]
    faces = np.concatenate([np.stack([a0, a1, b1], -1).reshape(-1, 3), np.stack([a0, b1, b0], -1).reshape(-1, 3)])
    path = write_ply(os.path.join(outdir, "tube.ply"), verts, faces)
    return {"path": path, "vertices": verts.astype(np.float32).astype(float), "faces": faces}


def _read_mesh(path):
    from fairspline.io import read_scan

    scan = read_scan(path)
    return np.asarray(scan["vertices"], float), np.asarray(scan["faces"], np.int64)


def _cut(vertices, faces, remove):
    """The mesh without the faces flagged in ``remove`` (grown where the cut would pinch a vertex), and
    without the vertices no face uses.  Returns (vertices, faces, removed faces, kept vertex indices)."""
    from fairspline.core.meshtopo import mesh_topology

    remove = remove.copy()
    while True:
        bad = mesh_topology(faces[~remove], len(vertices)).bad_rim_vertices
        if not len(bad):
            break
        remove |= np.isin(faces, bad).any(axis=1)
    kept_faces = faces[~remove]
    used = np.unique(kept_faces)
    new = np.full(len(vertices), -1, np.int64)
    new[used] = np.arange(len(used))
    return vertices[used], new[kept_faces], faces[remove], used


def punch_holes(vertices, faces, count, radius, seed, max_angle=35.0, separation=4.0, tries=4000):
    """Cut ``count`` discs of faces of ``radius`` out of a closed mesh at smooth, well separated spots.

    A spot is a random face centre whose ball of 1.6 ``radius`` holds one connected sheet of faces (no
    ear or fold of the surface nearby), none of them turned more than ``max_angle`` degrees from their
    mean normal; spots are ``separation`` radii apart.  The faces whose centres lie within ``radius``
    of a spot are cut.

    Returns
    -------
    dict: ``vertices``, ``faces`` (the holed mesh, unused vertices dropped), ``removed`` (the cut faces,
    indexing the original vertices: the truth), ``centres`` (count, 3), ``kept`` (the original index of
    each holed-mesh vertex).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    V, F = np.asarray(vertices, float), np.asarray(faces, np.int64)
    rng = np.random.default_rng(seed)
    h = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(h, 1) @ np.array([len(V), 1])
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    fi = np.tile(np.arange(len(F)), 3)[order]
    adj = coo_matrix((np.ones(int(same.sum())), (fi[:-1][same], fi[1:][same])), shape=(len(F), len(F))).tocsr()
    adj = adj + adj.T
    centre = V[F].mean(1)
    normal = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tree = cKDTree(centre)
    spots, remove = [], np.zeros(len(F), bool)
    for _ in range(tries):
        if len(spots) == count:
            break
        c = centre[int(rng.integers(len(F)))]
        if any(np.linalg.norm(c - q) < separation * radius for q in spots):
            continue
        ball = np.array(tree.query_ball_point(c, 1.6 * radius))
        if connected_components(adj[ball][:, ball], directed=False)[0] != 1:
            continue
        m = normal[ball].mean(0)
        m /= np.linalg.norm(m)
        if np.degrees(np.arccos(np.clip(normal[ball] @ m, -1, 1))).max() > max_angle:
            continue
        spots.append(c)
        remove[ball[np.linalg.norm(centre[ball] - c, axis=1) <= radius]] = True
    if len(spots) < count:
        raise RuntimeError(f"found only {len(spots)} smooth, well separated spots of radius {radius:g} (seed {seed})")
    v, f, removed, kept = _cut(V, F, remove)
    return {"vertices": v, "faces": f, "removed": removed, "centres": np.array(spots), "kept": kept}


def make_holed_bunny(outdir, bunny_path, seed=1, count=4, radius=0.05):
    """``bunny_holes_<seed>.ply``: pymeshlab's bunny with ``count`` holes of ``radius`` x its bounding-box
    diagonal (:func:`punch_holes`), and ``bunny_holes_<seed>_truth.npz`` (the original mesh, the cut faces)."""
    V, F = _read_mesh(bunny_path)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    out = punch_holes(V, F, count, radius * diag, seed)
    path = os.path.join(outdir, f"bunny_holes_{seed}.ply")
    from fairspline.io import write_mesh

    write_mesh(path, out["vertices"], out["faces"], overwrite=True)
    truth = os.path.join(outdir, f"bunny_holes_{seed}_truth.npz")
    np.savez(truth, vertices=V, faces=F, removed=out["removed"], centres=out["centres"], kept=out["kept"])
    return dict(out, path=path, truth_path=truth, original_vertices=V, original_faces=F, diagonal=diag)


def make_ear_band(outdir, bunny_path, band=(0.45, 0.47)):
    """``bunny_ear_band.ply``: the bunny with a band of faces cut around its taller ear (heights ``band``
    along y, within 0.12 of the ear's axis): two holes whose surroundings are tubes."""
    V, F = _read_mesh(bunny_path)
    axis = V[V[:, 1].argmax(), [0, 2]]
    for _ in range(2):  # the ear's axis at the band: the mean of the ear's vertices there
        at = (V[:, 1] > band[0]) & (V[:, 1] < band[1]) & (np.linalg.norm(V[:, [0, 2]] - axis, axis=1) < 0.12)
        axis = V[at][:, [0, 2]].mean(0)
    centre = V[F].mean(1)
    near = np.linalg.norm(centre[:, [0, 2]] - axis, axis=1) < 0.12
    v, f, removed, kept = _cut(V, F, (centre[:, 1] > band[0]) & (centre[:, 1] < band[1]) & near)
    from fairspline.io import write_mesh

    path = write_mesh(os.path.join(outdir, "bunny_ear_band.ply"), v, f, overwrite=True)
    return {"path": path, "vertices": v, "faces": f, "removed": removed}


def make_all(outdir):
    os.makedirs(outdir, exist_ok=True)
    return {
        "rangemap": make_rangemap(outdir),
        "sheet": make_sheet(outdir),
        "head": make_head(outdir),
        "dem": make_dem(outdir),
        "profile": make_profile(outdir),
        "tube": make_tube(outdir),
    }


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    outdir = argv[0] if argv else os.path.join(HERE, "out")
    made = make_all(outdir)
    for name, spec in made.items():
        files = [p for k, p in spec.items() if isinstance(p, str) and os.path.isfile(p)]
        sys.stdout.write(f"{name}: {', '.join(os.path.relpath(p) for p in files)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

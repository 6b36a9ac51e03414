#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""A plain pymeshlab batch script: fit a fair B-spline surface to every scan in a folder.

    python scripts/pymeshlab_batch_example.py SCANS_DIR OUT_DIR [--tolerance 0.5]

For users who write their own pipelines with pymeshlab filters around ours.  ``import
fairspline.meshlab`` adds ``generate_fair_bspline_surface`` (and the other catalogue filters) to
``pymeshlab.MeshSet``; the filter adds the surface as a new current layer and returns a dict of
measurements.  The scans are read by ``fairspline.meshlab.load_scan`` (parsed and checked in Python,
handed to pymeshlab as arrays), so a corrupt file is one failed scan, not a crashed process.  For many
scans on several cores or a cluster, ``fairspline batch`` does the same
with a process pool or Dask, resume and a report.
"""

import argparse
import os
import sys

import pymeshlab

import fairspline.meshlab  # adds the fairspline filters to pymeshlab.MeshSet
from fairspline import FairsplineError

SCANS = (".ply", ".obj", ".stl", ".off", ".ptx")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scans", help="folder of scans")
    ap.add_argument("out", help="output folder")
    ap.add_argument(
        "--tolerance",
        default="auto",
        help="RMS tolerance in mesh units (default: auto, chosen from the scan's estimated noise; 0 is the same)",
    )
    args = ap.parse_args(argv)
    scans, outdir = os.path.abspath(args.scans), os.path.abspath(args.out)  # pymeshlab may chdir while loading
    os.makedirs(outdir, exist_ok=True)
    failed = 0
    for name in sorted(os.listdir(scans)):
        stem, ext = os.path.splitext(name)
        if ext.lower() not in SCANS:
            continue
        ms = pymeshlab.MeshSet()
        try:
            fairspline.meshlab.load_scan(ms, os.path.join(scans, name))  # not ms.load_new_mesh: files nobody checked
            # any pymeshlab clean-up first, e.g. ms.meshing_remove_duplicate_vertices()
            tolerance = args.tolerance if args.tolerance == "auto" else float(args.tolerance)
            out = ms.generate_fair_bspline_surface(tolerance=tolerance, curvature="mean")
            ms.save_current_mesh(os.path.join(outdir, stem + "_fair.ply"))
        except (FairsplineError, pymeshlab.PyMeshLabException) as e:
            failed += 1
            print(f"{name}: failed: {' '.join(str(e).split())}", file=sys.stderr)
            continue
        print(
            f"{name}: segments {out['segments']}, rms {out['rms_error']:.3g}, "
            f"{out['filled_samples']} missing samples filled"
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""The ``fairspline`` command: sub-commands and options generated from the filter catalogue.

    fairspline surface SCAN -o fair.ply [--tolerance 0.5] [--png render.png] [--report report.json]
    fairspline curve POLYLINE -o curve.ply [--png curve.png]
    fairspline grid SCAN -o grid.ply
    fairspline demo [-o OUTDIR]        the real face scan that pymeshlab ships
    fairspline batch INPUT... -o OUTDIR [--workers N | --scheduler tcp://HOST:PORT]

Exit codes: 0 success, 1 internal failure, 2 bad input or usage (one line on stderr, never a
traceback; ``--debug`` shows it).  Outputs are written atomically, an input is never overwritten,
and an existing output is replaced only with ``--overwrite``.
"""
from __future__ import annotations

import argparse
import sys

from .. import __version__
from ..app import catalogue as filters
from ..app.jobs import demo, run_filter
from ..core.errors import FairsplineError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise _UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


class _UsageError(Exception):
    pass


def _add_catalogue_options(parser, filt, paths=True):
    group = parser.add_argument_group(f"{filt.name} parameters")
    for p in filt.params:
        flag = "--" + p.name.replace("_", "-")
        p = _escaped(p)
        unit = f" [{p.unit}]" if p.unit else ""
        if p.type == "path":
            if paths:  # an output file of the filter; a repeatable option when it takes several
                group.add_argument(flag, dest=p.name, action="append" if p.multiple else "store", default=None,
                                   metavar="PATH", help=p.help)
        elif p.type == "bool":
            group.add_argument(flag, dest=p.name, action=argparse.BooleanOptionalAction, default=None,
                               help=f"{p.help} (default: {'on' if p.default else 'off'})")
        elif p.type == "enum":
            group.add_argument(flag, dest=p.name, choices=p.choices, default=None, metavar="{" + ",".join(p.choices) + "}",
                               help=f"{p.help} (default: {p.default})")
        else:
            rng = ""
            if p.minimum is not None or p.maximum is not None:
                rng = f", range {p.minimum if p.minimum is not None else '-inf'} to " \
                      f"{p.maximum if p.maximum is not None else 'inf'}"
            group.add_argument(flag, dest=p.name, default=None, metavar=p.type.upper(),
                               help=f"{p.help}{unit} (default: {p.default}{rng})")


def _escaped(p):
    """argparse treats '%' in help as a format character."""
    import dataclasses
    return dataclasses.replace(p, help=p.help.replace("%", "%%"), unit=p.unit.replace("%", "%%"))


def _params(args, filt):
    return {p.name: getattr(args, p.name) for p in filt.params if getattr(args, p.name, None) is not None}


def _common_outputs(parser, png=True):
    parser.add_argument("-o", "--output", required=True, help="output mesh (.ply binary with colour and "
                        "quality, .obj or .stl)")
    parser.add_argument("--report", help="write the measurements as JSON here")
    if png:
        parser.add_argument("--png", help="write a rendered PNG here")
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")


def build_parser():
    parser = _Parser(prog="fairspline", description="Fair B-spline surfaces and curves from scan grids, by "
                     "insertion of additional data points (Vassilev).")
    parser.add_argument("--version", action="version", version=f"fairspline {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of failures")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for filt in filters.FILTERS:
        short = filt.name.split("_")[-1]
        p = sub.add_parser(short, help=filt.menu_name, description=filt.info)
        p.add_argument("input", help="scan or mesh file (.ply, .obj, .stl, .off, .ptx, .npy, .npz, .asc)")
        _common_outputs(p, png=short != "grid")
        if short == "surface":
            p.add_argument("--spline", help="also save the spline itself (.npz: control points, knots, degree; "
                           "fairspline.load_spline reads it)")
        _add_catalogue_options(p, filt)
        p.set_defaults(filter=filt)
    d = sub.add_parser("demo", help="fit the real face scan shipped with pymeshlab",
                       description="Runs the surface filter on pymeshlab's face000.ply range scan and writes "
                       "fair.ply, render.png (raw scan beside the fair surface), curvature.png and report.json.")
    d.add_argument("-o", "--output", default="demo-out", help="output folder (default: demo-out)")
    d.add_argument("--overwrite", action="store_true", help="replace existing output files")
    d.add_argument("--tolerance", default="0.5", help="RMS tolerance [mm] (default: 0.5)")
    b = sub.add_parser("batch", help="fit many scans on local processes or a Dask cluster",
                       description="Fits every scan in the inputs (files, folders, globs) and writes one mesh "
                       "per scan plus report.json and report.csv under OUTDIR.")
    b.add_argument("inputs", nargs="+", help="files, folders or glob patterns")
    b.add_argument("-o", "--output", required=True, help="output folder")
    b.add_argument("--workers", type=int, default=None, help="local worker processes (default: cores)")
    b.add_argument("--scheduler", help="dask.distributed scheduler address, e.g. tcp://127.0.0.1:8786")
    b.add_argument("--filter", dest="batch_filter", choices=("surface", "curve"), default="surface",
                   help="which filter to run (default: surface)")
    b.add_argument("--format", default=".ply", choices=(".ply", ".obj", ".stl"), help="output mesh format")
    b.add_argument("--spline", action="store_true", help="also save each spline as .npz")
    b.add_argument("--no-resume", dest="resume", action="store_false",
                   help="redo scans whose output is newer than the input (default: skip them)")
    _add_catalogue_options(b, filters.SURFACE, paths=False)  # one output file for many scans makes no sense
    return parser


class _Progress:
    """A tqdm bar on stderr driven by the pipeline's (fraction, text) callback."""

    def __init__(self, quiet):
        self.bar = None
        if not quiet:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=100, unit="%", file=sys.stderr, leave=False,
                                bar_format="{l_bar}{bar}| {elapsed}", disable=None)
            except ImportError:
                pass

    def __call__(self, fraction, text):
        if self.bar is not None:
            self.bar.set_description_str(text[:60])
            self.bar.update(max(0, round(100 * fraction) - self.bar.n))

    def close(self):
        if self.bar is not None:
            self.bar.close()


def main(argv=None):
    parser = build_parser()
    debug = "--debug" in (sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        progress = _Progress(args.quiet)
        try:
            if args.command == "demo":
                m = demo(args.output, args.tolerance, args.overwrite, progress)
                print(f"wrote {args.output}/fair.ply ({m['vertices']} vertices, segments {m['segments']}, rms "
                      f"{m['rms_error']:.3g}), render.png, curvature.png, report.json in {m['seconds']:.1f} s")
                return 0
            if args.command == "batch":
                from . import batch
                return batch.main_from_args(args, progress_quiet=args.quiet)
            m = run_filter(args.filter, args.input, args.output, params=_params(args, args.filter),
                           report=args.report, png=getattr(args, "png", None), spline=getattr(args, "spline", None),
                           overwrite=args.overwrite, progress=progress)
        finally:
            progress.close()
        if not args.quiet:
            seg = m.get("segments")
            print(f"wrote {m['output']}: {m.get('vertices', '?')} vertices, segments {seg}, rms "
                  f"{m.get('rms_error', float('nan')):.3g} in {m['seconds']:.2f} s", file=sys.stderr)
        return 0
    except (FairsplineError, _UsageError) as e:
        if debug:
            raise
        print(f"fairspline: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fairspline: interrupted; finished outputs are intact, no partial files were left", file=sys.stderr)
        return 130
    except Exception as e:  # an internal failure: one line, the traceback with --debug
        if debug:
            raise
        print(f"fairspline: internal error: {type(e).__name__}: {_one_line(e)} (run with --debug for the "
              f"traceback, and please report it)", file=sys.stderr)
        return 1


def _one_line(e):
    return " ".join(str(e).split())


if __name__ == "__main__":
    sys.exit(main())

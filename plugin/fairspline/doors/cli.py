# SPDX-License-Identifier: GPL-3.0-or-later
"""The ``fairspline`` command: sub-commands and options generated from the filter catalogue.

    fairspline surface SCAN -o fair.ply [--tolerance 0.5] [--png render.png] [--report report.json]
    fairspline curve POLYLINE -o curve.ply [--png curve.png]
    fairspline grid SCAN -o grid.ply
    fairspline fill MESH -o closed.ply [--rings 2] [--max-hole-size 25]
    fairspline demo [-o OUTDIR]        the real face scan that pymeshlab ships
    fairspline batch INPUT... -o OUTDIR [--workers N | --scheduler tcp://HOST:PORT] [--filter curve|fill]

Every sub-command runs the one job runner (:mod:`fairspline.app.jobs`); this module only translates
options and results.

Streams, as Unix tools do: the result (one ``wrote ...`` line per command) goes to stdout, so it can be
piped or logged apart; the progress bar (on a terminal only), notices and errors go to stderr.  ``-q``
(before or after the sub-command) leaves only the errors.

Exit codes: 0 success, 1 internal failure (or, for ``batch``, some scans failed), 2 bad input or usage
(one line on stderr; ``--debug`` adds the traceback and keeps the exit code), 3 ``fill`` wrote its
result but left some holes open (one line on stderr says how many and why), 130 interrupted.  Outputs
are written atomically and together, an input is never overwritten, and an existing output is replaced
only with ``--overwrite``.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading

from .. import __version__
from ..app import catalogue as filters
from ..app import jobs
from ..core.errors import FairsplineError
from ..core.errors import one_line as _one_line

# every filter runs with BLAS on one thread (jobs.py says why): OpenBLAS told so before numpy loads
# (none of the imports above loads it) starts no thread pool that would only spin (a third of a fill's
# CPU time on a small mesh); and with every BLAS family told so, the job runner need not load scipy up
# front to limit its BLAS
for _blas_threads in jobs.ONE_THREAD_ENV:
    os.environ.setdefault(_blas_threads, "1")

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise _UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


class _UsageError(FairsplineError):
    pass


# ----------------------------------------------------------------------------- options from the catalogue


def _int(text):
    """An integer option: '3' or '3.0', never a truncated '3.7'."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        x = float(text)
    except ValueError:
        x = None
    if x is None or not x.is_integer():
        raise argparse.ArgumentTypeError(f"must be an integer, not {text!r}")
    return int(x)


def _float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, not {text!r}") from None


def _worded(p, kind):
    """``kind``, also taking the parameter's words (``--tolerance auto``); the catalogue converts them."""
    if not p.words:
        return kind

    def convert(text):
        return text.strip().lower() if p.word(text) is not None else kind(text)

    convert.__name__ = kind.__name__  # argparse names the type in its error
    return convert


def _default(p):
    """The default as the help shows it: its word where it has one (``auto``)."""
    return next((w for w, v in p.words if v == p.default), p.default)


def _range(p):
    lo, hi = p.minimum, p.maximum
    if lo is not None and hi is not None:
        return f", {lo} to {hi}"
    if lo is not None:
        return f", at least {lo}"
    return f", at most {hi}" if hi is not None else ""


def _add_param(group, p, choices=None, more=""):
    flag = "--" + p.name.replace("_", "-")
    text = (p.help + more).replace("%", "%%")  # argparse treats '%' in help as a format character
    unit = f" [{p.unit}]".replace("%", "%%") if p.unit else ""
    if p.type == "path":  # an output file of the filter; a repeatable option when it takes several
        group.add_argument(
            flag,
            dest=p.name,
            action="append" if p.multiple else "store",
            default=None,
            metavar="PATH",
            help=text + (" (repeatable)" if p.multiple else ""),
        )
    elif p.type == "bool":
        group.add_argument(
            flag,
            dest=p.name,
            action=argparse.BooleanOptionalAction,
            default=None,
            help=f"{text} (default: {'on' if p.default else 'off'})",
        )
    elif p.type == "text":
        group.add_argument(flag, dest=p.name, default=None, metavar=p.label.upper() or "TEXT", help=text)
    elif p.type == "enum":
        choices = choices or p.choices
        group.add_argument(
            flag,
            dest=p.name,
            choices=choices,
            default=None,
            metavar="{" + ",".join(choices) + "}",
            help=f"{text} (default: {p.default})",
        )
    else:
        group.add_argument(
            flag,
            dest=p.name,
            default=None,
            metavar=p.type.upper(),
            type=_worded(p, _int if p.type == "int" else _float),
            help=f"{text}{unit} (default: {_default(p)}{_range(p)})",
        )


def _add_catalogue_options(parser, filt, paths=True):
    group = parser.add_argument_group(f"{filt.name} parameters")
    for p in filt.params:
        if paths or p.type != "path":
            _add_param(group, p)
    if filt.cli_params and paths:
        group = parser.add_argument_group(
            "a height field bigger than memory (.npy, .zarr, GeoTIFF), fitted tile by tile",
            "-o then names the fitted height field (.npy, .zarr, .tif: the grid evaluated at its cells, of the "
            "input's shape) or a mesh (up to a size); --spline saves the control net.",
        )
        for p in filt.cli_params:
            _add_param(group, p)


def _add_batch_options(parser):
    """The surface filter's options, then the curve filter's own; the options they share apply to
    whichever --filter runs, with that filter's default."""
    _add_catalogue_options(parser, filters.SURFACE, paths=False)  # one output file for many scans makes no sense
    shared = [p for p in filters.CURVE.params if p.name in {q.name for q in filters.SURFACE.params}]
    differ = [
        f"--{p.name.replace('_', '-')} {p.default if p.type != 'bool' else ('on' if p.default else 'off')}"
        for p in shared
        if p.default != filters.SURFACE.param(p.name).default
    ]
    group = parser.add_argument_group(
        f"{filters.CURVE.name} parameters (with --filter curve)",
        "The surface options above that the curve filter shares ("
        + ", ".join("--" + p.name.replace("_", "-") for p in shared)
        + ") apply to it too; its defaults differ for "
        + ", ".join(differ)
        + ".",
    )
    for p in filters.CURVE.params:
        if p not in shared and p.type != "path":
            _add_param(group, p)
    # a shared choice list must accept either filter's choices; the catalogue checks the one that runs
    for action in parser._actions:
        if action.dest in {p.name for p in shared} and action.choices is not None:
            extra = [c for c in filters.CURVE.param(action.dest).choices if c not in action.choices]
            action.choices = list(action.choices) + extra
    # the fill filter's own options; those it shares with the surface filter apply with its defaults
    seen = {p.name for p in filters.SURFACE.params} | {p.name for p in filters.CURVE.params}
    fill_shared = [p for p in filters.FILL.params if p.name in seen]
    group = parser.add_argument_group(
        f"{filters.FILL.name} parameters (with --filter fill)",
        "The options above that the fill filter shares ("
        + ", ".join("--" + p.name.replace("_", "-") for p in fill_shared)
        + ") apply to it too, with its own defaults.",
    )
    for p in filters.FILL.params:
        if p.name not in seen and p.type != "path":
            _add_param(group, p)


def _params(args, filt):
    """The catalogue parameters of ``filt`` given on the command line; another filter's option is an error."""
    own = {p.name for p in filt.params}
    given = {p.name for f in filters.FILTERS for p in f.params if getattr(args, p.name, None) is not None}
    stray = sorted(given - own)
    if stray:  # only batch offers two filters' options
        flags = ", ".join("--" + n.replace("_", "-") for n in stray)
        raise FairsplineError(
            f"{flags}: not an option of the {filt.short} filter; leave it out, or "
            f"choose the filter it belongs to with --filter"
        )
    return {n: getattr(args, n) for n in sorted(given & own)}


def _common_outputs(parser, png=True):
    parser.add_argument(
        "-o", "--output", required=True, help="output mesh (.ply binary with colour and quality, .obj or .stl)"
    )
    parser.add_argument("--report", help="write the report (parameters, layers, measures, notices) as JSON here")
    if png:
        parser.add_argument("--png", help="write a rendered PNG here")
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")


def _global_options(parser, top):
    # before or after the sub-command; a sub-command's copy must not reset the value given before it
    default = {} if top else {"default": argparse.SUPPRESS}
    parser.add_argument("--debug", action="store_true", help="show tracebacks of failures", **default)
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print errors only: no progress bar, success line or notices",
        **default,
    )


def build_parser():
    parser = _Parser(
        prog="fairspline",
        description="Fair B-spline surfaces and curves from scan grids, by "
        "insertion of additional data points (Vassilev).",
        epilog="Exit codes: 0 success; 1 internal failure (batch: some scans failed); 2 bad input or "
        "usage; 3 fill left some holes open (the result is written); 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"fairspline {__version__}")
    _global_options(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for filt in filters.FILTERS:
        short = filt.short
        p = sub.add_parser(
            short,
            help=filt.menu_name,
            description=filt.info,
            epilog="Exit codes: 0 every hole closed (or none found), 2 bad input, 3 the result is written but "
            "some holes stay open (the report and one line on stderr say why)."
            if short == "fill"
            else None,
        )
        p.add_argument("input", help=f"scan or mesh file ({', '.join(filters.SCAN_FORMATS)})")
        _common_outputs(p, png=bool(filt.render))
        if filt.spline == "surface":
            p.add_argument(
                "--spline",
                help="also save the spline itself (.npz: control points, knots, degree; "
                "fairspline.load_spline reads it)",
            )
        _global_options(p, top=False)
        _add_catalogue_options(p, filt)
        p.set_defaults(filter=filt)
    d = sub.add_parser(
        "demo",
        help="fit the real face scan shipped with pymeshlab",
        description="Runs the surface filter on pymeshlab's face000.ply range scan, at its default "
        "tolerance unless given, and writes fair.ply, render.png (raw scan beside the fair surface), "
        "curvature.png and report.json.",
    )
    d.add_argument("-o", "--output", default="demo-out", help="output folder (default: demo-out)")
    d.add_argument("--overwrite", action="store_true", help="replace existing output files")
    tol = filters.SURFACE.param("tolerance")
    d.add_argument(
        "--tolerance",
        default="auto",
        type=_worded(tol, _float),
        help="RMS tolerance [mm] (default: auto, chosen from the scan's estimated noise, as the surface filter's)",
    )
    _global_options(d, top=False)
    b = sub.add_parser(
        "batch",
        help="fit many scans on local processes or a Dask cluster",
        description="Fits every scan in the inputs (files, folders, globs) and writes one mesh "
        "per scan plus report.json and report.csv under OUTDIR.",
    )
    b.add_argument("inputs", nargs="+", help="files, folders or glob patterns")
    b.add_argument("-o", "--output", required=True, help="output folder")
    b.add_argument("--workers", type=_int, default=None, help="local worker processes (default: cores)")
    b.add_argument("--scheduler", help="dask.distributed scheduler address, e.g. tcp://127.0.0.1:8786")
    b.add_argument(
        "--filter",
        dest="batch_filter",
        choices=("surface", "curve", "fill"),
        default="surface",
        help="which filter to run (default: surface)",
    )
    b.add_argument("--format", default=".ply", choices=filters.MESH_FORMATS, help="output mesh format")
    b.add_argument("--spline", action="store_true", help="also save each spline as .npz")
    b.add_argument(
        "--no-resume",
        dest="resume",
        action="store_false",
        help="redo scans whose output is newer than the input (default: skip them)",
    )
    _global_options(b, top=False)
    _add_batch_options(b)
    return parser


# ----------------------------------------------------------------------------- progress


class _Progress:
    """A tqdm bar on stderr (on a terminal only) driven by the job's ``(fraction, text)`` callback.

    A fit is one long step, so a ticker refreshes the bar every second: its clock keeps moving while the
    solver works."""

    def __init__(self, quiet):
        self.bar = None
        self._stop = threading.Event()
        # tqdm draws nothing off a terminal (disable=None below); not importing it there saves its start-up
        if quiet or not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()):
            return
        try:
            from tqdm import tqdm
        except ImportError:  # the bar is optional
            return
        self.bar = tqdm(
            total=100,
            unit="%",
            file=sys.stderr,
            leave=False,
            dynamic_ncols=True,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}",
            desc="starting",
            disable=None,
        )
        if self.bar.disable:
            self.bar = None
            return
        self._lock = threading.Lock()
        threading.Thread(target=self._tick, daemon=True, name="fairspline-progress").start()

    def _tick(self):
        while not self._stop.wait(1.0):
            with self._lock:
                if self.bar is not None:
                    self.bar.refresh()

    def __call__(self, fraction, text):
        if self.bar is not None:
            with self._lock:
                self.bar.n = max(self.bar.n, min(100, round(100 * fraction)))
                self.bar.set_description_str(text[:60], refresh=False)
                self.bar.refresh()

    def close(self):
        self._stop.set()
        if self.bar is not None:
            with self._lock:
                self.bar.close()
                self.bar = None


# ----------------------------------------------------------------------------- success lines


def _num(x, fmt=".3g"):
    return "n/a" if x is None else format(x, fmt)


def _summary(rep):
    """One line saying what the job wrote, worded for its filter (:meth:`Filter.describe`)."""
    layers = rep["layers"]
    what = filters.get(rep["filter"]).describe(rep["measures"], layers[0])
    extra = f"; layers also in {', '.join(x['file'] for x in layers[1:])}" if len(layers) > 1 else ""
    return f"wrote {rep['output']}: {what} in {rep['seconds']:.2f} s{extra}"


def _notices(rep, quiet):
    if not quiet:
        for text in rep.get("notices", ()):
            print(f"fairspline: notice: {text}", file=sys.stderr)


# ----------------------------------------------------------------------------- main


def _run(args):
    if args.command == "batch":
        from . import batch

        return batch.main_from_args(args, _params(args, filters.get(args.batch_filter)), progress_quiet=args.quiet)
    progress = _Progress(args.quiet)
    try:
        if args.command == "demo":
            rep = jobs.demo(args.output, args.tolerance, args.overwrite, progress)
        else:
            grid = {p.name: getattr(args, p.name) for p in args.filter.cli_params if getattr(args, p.name) is not None}
            rep = jobs.run_file(
                args.filter,
                args.input,
                args.output,
                params=_params(args, args.filter),
                grid_params=grid,
                report_path=args.report,
                png=getattr(args, "png", None),
                spline=getattr(args, "spline", None),
                overwrite=args.overwrite,
                progress=progress,
            )
    finally:
        progress.close()
    _notices(rep, args.quiet)
    if not args.quiet:
        if args.command == "demo":
            m = rep["measures"]
            print(
                f"wrote {args.output}/fair.ply ({m['vertices']:,} vertices, {m['segments'][0]} x {m['segments'][1]} "
                f"segments, rms {_num(m['rms_error'])}), render.png, curvature.png, report.json in "
                f"{rep['seconds']:.1f} s"
            )
        else:
            print(_summary(rep))
    left = rep["measures"].get("left_open") if rep.get("filter") == filters.FILL.name else None
    if left:  # the result is written; say what stayed open, even with -q
        first = left[0]
        print(
            f"fairspline: {len(left)} hole(s) left open (hole {first['hole']}, {first['rim_edges']} rim edges: "
            f"{first['reason']}); the report lists each",
            file=sys.stderr,
        )
        return 3
    return 0


def main(argv=None):
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        return _run(args)
    except (FairsplineError, _UsageError) as e:
        if debug:  # the traceback, and still the exit code of bad input
            import traceback

            traceback.print_exc()
        from ..io import OutputExistsError  # here, not at the top: the parser and help need no numpy

        if isinstance(e, OutputExistsError):  # the command line's spelling of the remedy
            msg = f"{e.path}: already exists; pass --overwrite or choose another name"
        else:
            msg = _one_line(e)
        print(f"fairspline: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fairspline: interrupted; finished outputs are intact, no partial files were left", file=sys.stderr)
        return 130
    except Exception as e:  # an internal failure: one line, the traceback with --debug
        if debug:
            raise
        print(
            f"fairspline: internal error: {_one_line(e)} (run with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())

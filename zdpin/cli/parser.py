"""The argument parser of ``zdpin``: :func:`build_parser`, the argparse types and the exit codes."""

from __future__ import annotations

import argparse
import math
import warnings
from typing import Any

from zdpin.checks import check_nonneg, check_positive
from zdpin.errors import ConfigError, ZdpinWarning

EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_TRACKING_LOST = 3
EXIT_INTERRUPTED = 130

#: The exit codes of ``zdpin run`` and ``zdpin compare``, as ``--help`` shows them.
EXIT_CODES = """exit codes:
  0    ok: every run tracked its path within the tolerance
  1    a run failed: diverged, singular (--on-singular stop), a sink or output failed
  2    bad input: an option, a file, a robot model, a path
  3    tracking lost: a run ended with an error above --tolerance
  130  interrupted by Ctrl-C (SIGINT); 143 by SIGTERM, 129 by SIGHUP (128 + signal):
       the runs stop between two blocks and every output is written with status "interrupted"
"""


class UsageError(Exception):
    """A bad command-line value (exit code 2)."""


def parse_floats(text: str, what: str) -> list[float]:
    """Parse ``"a,b,c"`` into floats; a bad item is a usage error naming ``what``."""
    try:
        values = [float(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise UsageError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise UsageError(f"{what} is empty")
    return values


def _number(strict: bool) -> Any:
    """An argparse type: a finite number > 0 (``strict``) or >= 0."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        try:
            return (check_positive if strict else check_nonneg)("the value", v)  # the library's rule
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("the value ")) from None

    return parse


positive_float = _number(strict=True)
nonneg_float = _number(strict=False)


def _name(kind: str) -> Any:
    """An argparse type: a non-empty file or folder name (``--json ""`` is an error, not "no JSON")."""

    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"empty {kind} name; give a {kind} path (or leave the option out)")
        return text

    return parse


_DEFAULT_VIEWER = "rerun+http://127.0.0.1:9876/proxy"


def _url(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("empty URL; expected rerun+http://HOST:PORT/proxy")
    return text


_file = _name("file")
folder_arg = _name("folder")


class _Given(argparse.Action):
    """Store the value and remember that the option was given (its default is not "given")."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: Any = None
    ) -> None:
        setattr(namespace, self.dest, values)
        namespace.given = {*getattr(namespace, "given", ()), self.dest}


def given(args: argparse.Namespace, dest: str) -> bool:
    """Whether an option was given on the command line (not left at its default)."""
    return dest in getattr(args, "given", ()) or (dest not in _TRACKED and getattr(args, dest, None) is not None)


_TRACKED = ("plane", "bind")  # options with a non-None default, tracked by _Given


# -- arguments ---------------------------------------------------------------------------------------


def add_viewer_args(p: argparse.ArgumentParser, save_help: str = "save the Rerun recording to FILE.rrd") -> None:
    """Add the Rerun output options (``--save``, ``--spawn``, ``--connect``, ...) to ``p``."""
    g = p.add_argument_group("Rerun output")
    g.add_argument("--save", metavar="FILE", type=_file, help=save_help)
    g.add_argument("--spawn", action="store_true", help="spawn the native Rerun viewer")
    g.add_argument(
        "--connect",
        nargs="?",
        const=_DEFAULT_VIEWER,
        type=_url,
        metavar="URL",
        help="stream to a running viewer (default %(const)s)",
    )
    g.add_argument(
        "--url", type=_url, metavar="URL", help="the running viewer to stream to (Rerun's spelling of --connect URL)"
    )
    g.add_argument("--serve", action="store_true", help="serve the web viewer (on --bind, loopback by default)")
    g.add_argument(
        "--stdout",
        action="store_true",
        help="write the recording to standard output, e.g. `| rerun -` (the text goes to stderr)",
    )
    g.add_argument("--headless", action="store_true", help="open no viewer (zdpin's default; Rerun's flag accepted)")
    add_precision_arg(g)
    g.add_argument(
        "--bind",
        default="127.0.0.1",
        action=_Given,
        metavar="ADDR",
        help="address the web viewer and gRPC proxy listen on (default %(default)s; others warn)",
    )


def add_precision_arg(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--record-precision float64|float32``: the plotted series' values in a recording."""
    p.add_argument(
        "--record-precision",
        choices=["float64", "float32"],
        default="float64",
        help="the plotted series' values in the recording: float64, the run's to the last bit (default), or "
        "float32, rounded to 7 digits, a third fewer bytes a step and a cheaper recording",
    )


def add_engine_arg(p: argparse.ArgumentParser | argparse._ArgumentGroup, default: str = "numpy") -> None:
    """``--engine numpy|numba|auto``, ``default`` when it is not given."""
    p.add_argument(
        "--engine",
        choices=["numpy", "numba", "auto"],
        default=default,
        help="the tick's engine: numpy (the reference), numba (compiled kernels, the same results to 1e-12, "
        "7-14x faster a step; a process spends ~0.4 s loading them, so a run gains from ~30,000 steps on; "
        "`pip install .` compiles them into the package, else the first use compiles for 20-50 s, cached on "
        "disk), auto (numba once compiled, else numpy while a background process at the lowest priority "
        "compiles; default %(default)s)",
    )


def add_task_args(p: argparse.ArgumentParser) -> None:
    """Add the robot, path and loop options shared by ``run``, ``compare`` and ``sweep`` to ``p``."""
    from zdpin.cli.inspect import add_robot_args

    g = p.add_argument_group("robot and task")
    add_robot_args(g, frame_help="task frame (default: the robot's tool frame)")  # type: ignore[arg-type]
    g.add_argument(
        "--q0", metavar="V1,V2,...", help="start configuration, one value per joint (default: the robot's reference)"
    )
    g = p.add_argument_group("path")
    g.add_argument(
        "--path",
        default="circle",
        choices=["square", "circle", "line", "lissajous", "figure8"],
        help="desired path, placed at the start (default %(default)s)",
    )
    g.add_argument("--side", type=positive_float, help="square side [m] (--path square)")
    g.add_argument("--radius", type=positive_float, help="circle radius [m] (--path circle)")
    g.add_argument(
        "--size",
        type=positive_float,
        help="line length or Lissajous amplitude [m] (for a square or circle: its side or radius)",
    )
    g.add_argument(
        "--period", type=positive_float, help="period of a periodic path [s] (default: --duration; not for a line)"
    )
    g.add_argument(
        "--plane",
        default="xy",
        action=_Given,
        choices=["xy", "xz", "yz"],
        help="plane of the path (3-D tasks; a planar task moves in xy)",
    )
    g = p.add_argument_group("loop")
    g.add_argument("--duration", type=positive_float, default=10.0, help="T [s] (default %(default)s)")
    g.add_argument("--tau", type=positive_float, default=1e-3, help="sampling period τ [s] (default %(default)s)")
    gg = g.add_mutually_exclusive_group()
    gg.add_argument("--h", type=positive_float, help="step size h = τγ (default: the solver's)")
    gg.add_argument("--gamma", type=positive_float, help="ZD gain γ [1/s]")
    g.add_argument(
        "--allow-unstable",
        action="store_true",
        help="run a ZeaD model at an h (or an --integral h2) outside its stable interval: a warning instead of "
        "the error (the divergence screen ends a run that diverges; the chapter's models only warn anyway)",
    )
    g.add_argument(
        "--kappa",
        type=nonneg_float,
        default=None,
        help="position-feedback gain κ [1/s] (default 10 for `run`/`compare`)",
    )
    g.add_argument(
        "--on-singular",
        choices=["damp", "continue", "stop"],
        default="damp",
        help="near a singularity: damped fallback, only report, or stop (default %(default)s)",
    )
    g.add_argument(
        "--nullspace",
        action="append",
        default=[],
        metavar="OBJECTIVE[:WEIGHT]",
        help="secondary objective in the null space: centring, limits, manipulability, posture (repeatable)",
    )
    g.add_argument(
        "--joint-update",
        choices=["euler", "second-order"],
        default="euler",
        help="joint update: the chapter's forward Euler, or the second-order one (per-step error O(tau^3); "
        "default %(default)s)",
    )
    add_engine_arg(g)
    g.add_argument(
        "--feedforward",
        choices=["rate", "displacement"],
        default="rate",
        help="feed-forward: the path's rate at t_k, or its displacement to t_k+1 over tau (default %(default)s)",
    )
    g.add_argument(
        "--tolerance",
        type=positive_float,
        metavar="E",
        help="tracking tolerance [m]: a larger error ends the run with status tracking-lost (exit 3); "
        "default 10%% of the path's size, at least 1 mm",
    )
    g.add_argument(
        "--velocity-limits",
        choices=["on", "off"],
        default="off",
        help="scale commands to the URDF joint velocity limits (default %(default)s)",
    )
    _add_zd_option_args(p)
    g = p.add_argument_group("outputs")
    g.add_argument("--json", metavar="FILE", type=_file, help="write the run record as JSON")
    g.add_argument(
        "--export",
        metavar="FILE",
        type=_file,
        help="write the per-step time series (.npz, .csv or .mat; compare: FILE-SOLVER.csv per solver)",
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_viewer_args(p)


# -- noise branch: the ZD options and the measurement noise -------------------------------------------

#: The ZD options of ``run``/``compare``: option dest → the solver's keyword.
ZD_OPTIONS = {"activation": "activation", "integral": "integral", "noise": "noise"}


def _add_zd_option_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ZD options and noise (see docs/theory.md#noise-and-activations)")
    g.add_argument(
        "--activation",
        metavar="NAME[:P1[,P2]]",
        help="activation function of the ZD model: linear, power:p, sigmoid:xi, power-sigmoid:p,xi, sinh:xi, "
        "sign-bi-power:r",
    )
    g.add_argument(
        "--integral",
        type=nonneg_float,
        metavar="H2",
        help="integration-enhanced (noise-tolerant) ZD: gain h2 = lambda tau^2 of the running-sum term",
    )
    g.add_argument(
        "--noise",
        metavar="KIND:P1[,P2...]",
        help="additive noise in the model's dynamics: constant:C, linear:A,B, uniform:BOUND[,SEED], "
        "harmonic:AMP,OMEGA[,PHASE]",
    )
    g.add_argument("--q-noise", metavar="KIND:P1[,P2...]", help="measurement noise on the joint readings [rad]")
    g.add_argument(
        "--jacobian-noise", metavar="KIND:P1[,P2...]", help="measurement noise on the Jacobian the solver sees"
    )


def takes_option(name: str, option: str) -> bool:
    """Whether solver ``name`` takes the ZD option ``option`` (``activation``, ``integral``, ``noise``).

    Its ``zd_options`` trait, else whether its constructor has the keyword (``ctzd``: activation only).
    """
    from zdpin.solvers import solver_class

    if getattr(getattr(solver_class(name), "traits", None), "zd_options", False):
        return True
    return _takes_keyword(name, option)


def checks_h(name: str) -> bool:
    """Whether solver ``name`` refuses an h outside its stable interval unless told not to (``check_h``)."""
    return _takes_keyword(name, "check_h")


def _takes_keyword(name: str, keyword: str) -> bool:
    """Whether solver ``name``'s constructor has the keyword ``keyword``."""
    import inspect

    from zdpin.solvers import solver_class

    return keyword in inspect.signature(solver_class(name).__init__).parameters


def _check_zd_options(args: argparse.Namespace, names: list[str]) -> None:
    """--activation/--integral/--noise: an error when no solver takes one, a warning when some do not."""
    for dest in ZD_OPTIONS:
        if getattr(args, dest, None) is None:
            continue
        flag = f"--{dest}"
        without = [n for n in names if not takes_option(n, dest)]
        if len(without) == len(names):
            raise UsageError(
                f"{flag} does not apply to solver {', '.join(names)}: "
                f"{'it takes' if len(names) == 1 else 'they take'} no {dest} (see `zdpin solvers`: the ZD models "
                "edtzd, tdtzd, zead, zd-mp take it)"
            )
        if without:
            warnings.warn(
                f"{flag} applies to {', '.join(n for n in names if n not in without)} only: "
                f"{', '.join(without)} run without it",
                ZdpinWarning,
                stacklevel=2,
            )


# --


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``zdpin run: error: ... (see zdpin run --help)``, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print the one-line error and exit with :data:`EXIT_USAGE`."""
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``zdpin``."""
    parser = Parser(
        prog="zdpin",
        description="Redundancy resolution of robot arms with zeroing-dynamics pseudoinverse solvers.",
        epilog=EXIT_CODES,  # one table of exit codes, here and in run/compare --help
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version="zdpin 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    p = sub.add_parser(
        "run",
        help="one MVN run on any arm",
        description="One MVN run on any arm.",
        epilog=EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--solver", default="tdtzd-u", help="pseudoinverse model (see `zdpin solvers`)")
    add_task_args(p)

    p = sub.add_parser(
        "compare",
        help="the same task under several solvers, side by side",
        epilog=EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--solvers", default="tdtzd-u,edtzd-u,newton,pinv", help="comma-separated solver names")
    add_task_args(p)

    p = sub.add_parser("paper", help="reproduce the chapter's scenarios S1 and S2")
    p.add_argument("--json", metavar="FILE", type=_file, help="write the records as JSON")
    p.add_argument("--save", metavar="DIR", type=folder_arg, help="write one .rrd per scenario into DIR")
    add_precision_arg(p)
    p.add_argument("--plots", metavar="DIR", type=folder_arg, help="write the chapter-style PNG figures into DIR")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument(
        "--explain",
        action="store_true",
        help="also run the studies that show where the errors come from (pinv, tau/10, kappa > 0)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_engine_arg(p, default="auto")  # some 300,000 steps in one process: the compiled kernels pay for themselves

    from zdpin.cli.inspect import add_inspect_parser

    add_inspect_parser(sub)
    from zdpin.cli.noise import add_noise_parser  # noise branch

    add_noise_parser(sub)
    sub.add_parser("robots", help="the named arms")
    sub.add_parser("solvers", help="the pseudoinverse models")

    p = sub.add_parser("sweep", help="a parameter sweep over a grid (see `zdpin sweep --help`)")
    p.add_argument("grid", nargs="?", type=_file, help="grid file (TOML or JSON)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=V1,V2,...", help="a grid axis (repeatable)")
    p.add_argument(
        "--backend",
        default="process",
        help="where points run: inline (this process, for debugging), process (default: a local pool "
        "on all cores) or dask (a Dask cluster; pip install 'zdpin[cluster]')",
    )
    p.add_argument(
        "--address",
        metavar="tcp://HOST:8786",
        help="Dask scheduler to connect to (with --backend dask; default: a local cluster on 127.0.0.1)",
    )
    p.add_argument(
        "--record",
        action="append",
        default=[],
        metavar="all|NAME=V1,V2,...",
        help="save a Rerun recording (OUT/recordings/KEY.rrd) of every point (all) or of the points "
        "matching (repeatable: all must match)",
    )
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    p.add_argument(
        "--out", metavar="DIR", type=folder_arg, default="sweep-out", help="output folder (default %(default)s)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_engine_arg(p)  # numpy by default: the stored rows stay the reference engine's, to the last bit
    return parser


# -- options that do not apply -------------------------------------------------------------------------


def takes_gain(name: str) -> bool:
    """Whether ``zdpin run``/``compare`` give solver ``name`` the --h or --gamma of the command line.

    Its ``has_gain`` trait where solvers declare one; else: a default h that is a number, Newton
    aside (its h = 1 is the iteration itself). Raises UnknownNameError for an unknown name.
    """
    from zdpin.solvers import solver_class

    cls = solver_class(name)
    trait = getattr(getattr(cls, "traits", None), "has_gain", getattr(cls, "has_gain", None))
    if isinstance(trait, bool):
        return trait
    return not math.isnan(getattr(cls, "default_h", math.nan)) and name != "newton"


def gainless_solvers() -> list[str]:
    """The registered solvers that run without a ZD gain."""
    from zdpin.solvers import solver_names

    return [n for n in solver_names() if not takes_gain(n)]


#: The size option of each path and what it is; --size is the generic one.
_SIZE_OPTION = {"square": ("side", "the square's side"), "circle": ("radius", "the circle's radius")}


def solver_list(text: str) -> list[str]:
    """The names of ``--solvers``: comma-separated, none empty, none twice."""
    names = [s.strip() for s in text.split(",")]
    if not any(names):
        raise UsageError(f"--solvers {text!r} names no solver; give comma-separated names (see `zdpin solvers`)")
    if "" in names:
        raise UsageError(f"--solvers {text!r} has an empty name; give comma-separated names (see `zdpin solvers`)")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise UsageError(f"--solvers {text!r} names {', '.join(twice)} more than once")
    return names


def check_args(args: argparse.Namespace) -> None:
    """Fail on options that would be silently dropped: given, but not applying to what else was given.

    Raises:
        UsageError: naming the option, what it applies to and what was given instead.
    """
    if args.command in ("run", "compare"):
        _check_task_args(args)
    if args.command == "sweep" and args.workers is not None and args.backend == "inline":
        raise UsageError("--workers does not apply to --backend inline (one point after the other in this process)")


def _check_viewer_args(args: argparse.Namespace) -> None:
    """The Rerun outputs: zdpin's flags and Rerun's ``rr.script_add_args`` ones, one meaning each."""
    if args.url is not None:  # --connect --url URL (Rerun) is --connect URL (zdpin)
        default = args.connect in (None, _DEFAULT_VIEWER)
        if not default and args.connect != args.url:
            raise UsageError(f"--connect {args.connect} and --url {args.url} name two viewers: give one")
        args.connect = args.url
    if args.spawn and args.connect is not None:
        raise UsageError("--spawn streams to the viewer it starts; --connect streams to a running one: give one")
    if args.headless and (args.spawn or args.serve):
        raise UsageError(f"--headless opens no viewer, --{'spawn' if args.spawn else 'serve'} opens one: give one")
    others = [f"--{o}" for o in ("save", "spawn", "serve") if getattr(args, o)]
    others += ["--connect"] if args.connect is not None else []
    if args.stdout and others:
        raise UsageError(f"--stdout writes the recording to standard output only; it does not combine with {others[0]}")


def _check_task_args(args: argparse.Namespace) -> None:
    for option, path in (("side", "square"), ("radius", "circle")):
        if given(args, option) and args.path != path:
            other = _SIZE_OPTION.get(args.path, ("size", f"the {args.path}'s size"))
            raise UsageError(
                f"--{option} applies to --path {path} only; for --path {args.path} give --{other[0]} ({other[1]})"
            )
        if given(args, option) and given(args, "size"):
            raise UsageError(f"--{option} and --size both set {_SIZE_OPTION[path][1]}: give one")
    if given(args, "period") and args.path == "line":
        raise UsageError("--period does not apply to --path line (a line runs once over --duration)")
    if given(args, "bind") and not args.serve:
        raise UsageError(f"--bind {args.bind} applies to --serve only (the address the web viewer listens on)")
    _check_viewer_args(args)
    names = [args.solver] if args.command == "run" else solver_list(args.solvers)
    _check_zd_options(args, names)  # noise branch
    if args.allow_unstable and not any(checks_h(n) for n in names):
        from zdpin.solvers import solver_names

        raise UsageError(
            f"--allow-unstable does not apply to {', '.join(names)}: only the ZeaD models refuse an unstable h "
            f"({', '.join(n for n in solver_names() if checks_h(n))}); the others warn and run"
        )
    gain = "h" if given(args, "h") else "gamma" if given(args, "gamma") else None
    without = [n for n in names if not takes_gain(n)] if gain else []
    if gain and without and len(without) < len(names):
        warnings.warn(
            f"--{gain} applies to {', '.join(n for n in names if n not in without)} only: "
            f"{', '.join(without)} run without a ZD gain",
            ZdpinWarning,
            stacklevel=2,
        )
    if gain and len(without) == len(names):
        raise UsageError(
            f"--{gain} does not apply to {', '.join(names)}: "
            f"{'it takes' if len(names) == 1 else 'they take'} no ZD gain "
            f"({', '.join(gainless_solvers())} run without one)"
        )


def check_task_options(args: argparse.Namespace, robot: Any) -> None:
    """Options that do not apply to the loaded robot's task (``--plane`` on a planar task).

    Raises:
        UsageError: naming the option and the task.
    """
    if given(args, "plane") and robot.task == "planar":
        raise UsageError(
            f"--plane {args.plane} does not apply to the planar task of {robot.name} (it moves in its xy plane); "
            "leave --plane out, or use --task position"
        )

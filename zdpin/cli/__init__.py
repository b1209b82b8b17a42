"""The ``zdpin`` command line: run, compare, paper, noise, inspect, robots, solvers, sweep.

Heavy modules (Pinocchio, Rerun, matplotlib) are imported inside the commands, so
``zdpin --help`` starts fast. Every error the library reports becomes one line on stderr and a
non-zero exit code, never a traceback: 2 for bad input of any kind (an option, a file, a robot
model, a path: :data:`zdpin.errors.INPUT_ERRORS`), 1 for a run that failed, 3 for tracking lost,
128 + signal when interrupted (the table: :data:`zdpin.cli.parser.EXIT_CODES`, in ``--help``).

The package, one module per part:

- :mod:`~zdpin.cli.parser`: :func:`build_parser`, the argparse types and the exit codes;
- :mod:`~zdpin.cli.runs`: ``zdpin run`` and ``zdpin compare``;
- :mod:`~zdpin.cli.paper`: ``zdpin paper``;
- :mod:`~zdpin.cli.noise`: ``zdpin noise``;
- this module: :func:`main`, the dispatch and the small commands (``robots``, ``solvers``, ``sweep``).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from zdpin.cli.paper import cmd_paper
from zdpin.cli.parser import EXIT_FAILED as EXIT_FAILED
from zdpin.cli.parser import EXIT_INTERRUPTED as EXIT_INTERRUPTED
from zdpin.cli.parser import EXIT_TRACKING_LOST as EXIT_TRACKING_LOST
from zdpin.cli.parser import EXIT_USAGE as EXIT_USAGE
from zdpin.cli.parser import UsageError, solver_list
from zdpin.cli.parser import build_parser as build_parser
from zdpin.cli.parser import check_args as check_args
from zdpin.cli.runs import cmd_run

__all__ = ["EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_TRACKING_LOST", "EXIT_USAGE", "build_parser", "main"]


def _cmd_robots() -> int:
    from zdpin.robot import KNOWN_ROBOTS, load_robot

    print(f"{'name':<16}{'DOF':>4}  {'task':<9}{'default frame':<26}source file")
    for name, entry in KNOWN_ROBOTS.items():
        try:
            robot = load_robot(name)
            dof, src = str(robot.nv), str(robot.urdf_path)
        except Exception as exc:  # a missing optional package shows up in the list, not as a crash
            dof, src = "?", f"unavailable: {exc}"
        print(f"{name:<16}{dof:>4}  {entry.task:<9}{entry.frame:<26}{src}")
    return 0


def _cmd_solvers() -> int:
    from zdpin.solvers import format_solvers

    print(format_solvers())
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from zdpin.sweep import cli_sweep

    return int(cli_sweep(args))


#: The BLAS threads the command line asks for, unless the environment says otherwise (see :func:`main`).
BLAS_THREADS = "1"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``zdpin`` (and ``python -m zdpin``). Returns the exit code.

    OpenBLAS runs single-threaded unless ``OPENBLAS_NUM_THREADS`` is set: each OpenBLAS library a
    process loads (numpy's, and SciPy's when numba loads) starts a thread per further core that
    spins for about 80 ms of CPU, and zdpin's matrices (at most 6 × n) are far too small for it to use
    them. Set before anything imports numpy; in a process that has imported it already (``main``
    called from Python), numpy keeps its threads and only child processes see the setting.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors: the exit code, also when called in process
        return int(exc.code or 0)
    from zdpin.errors import ZdpinWarning

    with warnings.catch_warnings():  # warnings as one line each, restored when main returns
        warnings.simplefilter("default", ZdpinWarning)
        warnings.showwarning = _show_warning
        return _dispatch(args)


def _show_warning(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any) -> None:
    print(f"zdpin: warning: {message}", file=sys.stderr)


_OUTPUT_FILES = {"run": ("json", "export", "save"), "compare": ("json", "export", "save"), "paper": ("json",)}


def _resolve_outputs(args: argparse.Namespace) -> None:
    """Check every output file before anything runs; a symbolic link becomes its target (with a notice).

    The output options then name the regular files that will be written, so a later atomic
    replace goes to the link's target and the link stays.
    """
    from zdpin.io import export_path, output_target

    targets: dict[str, str] = {}
    if getattr(args, "urdf", None):  # an input is never an output
        targets[os.path.realpath(args.urdf)] = "urdf"
    for dest in _OUTPUT_FILES.get(args.command, ()):
        value = getattr(args, dest, None)
        if value is None:
            continue
        if dest == "export" and args.command == "compare":  # one file per solver, named after the option
            for name in solver_list(args.solvers):
                target = str(output_target(export_path(value, name), f"--export (for {name})", notice=True))
                if target in targets:
                    raise UsageError(f"--{targets[target]} and --export both name {target}: give each its own file")
                targets[target] = dest
            continue
        target = str(output_target(value, f"--{dest}", notice=True))
        if target in targets:
            raise UsageError(f"--{targets[target]} and --{dest} both name {target}: give each its own file")
        targets[target] = dest
        setattr(args, dest, target)


def _dispatch(args: argparse.Namespace) -> int:
    from zdpin.errors import INPUT_ERRORS, ZdpinError

    try:
        check_args(args)
        if args.command == "paper":  # its folders first: the Quickstart puts --json inside --save's folder
            from zdpin.io import check_writable_dir

            for option in ("save", "plots"):
                if getattr(args, option, None):
                    check_writable_dir(getattr(args, option), f"--{option} folder")
        _resolve_outputs(args)
        if args.command in ("run", "compare"):
            solvers = [args.solver] if args.command == "run" else solver_list(args.solvers)
            return cmd_run(args, solvers)
        if args.command == "paper":
            return cmd_paper(args)
        if args.command == "inspect":
            from zdpin.cli.inspect import cmd_inspect

            return cmd_inspect(args)
        if args.command == "noise":
            from zdpin.cli.noise import cmd_noise

            return cmd_noise(args)
        if args.command == "robots":
            return _cmd_robots()
        if args.command == "solvers":
            return _cmd_solvers()
        return _cmd_sweep(args)
    except UsageError as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except INPUT_ERRORS as exc:  # bad input of any kind, robot models included: exit 2
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ZdpinError as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:  # SIGTERM/SIGHUP handled as an interrupt carry their exit code
        print(f"zdpin: {str(exc) or 'interrupted'}", file=sys.stderr)
        return int(getattr(exc, "exit_code", EXIT_INTERRUPTED))
    except OSError as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_FAILED

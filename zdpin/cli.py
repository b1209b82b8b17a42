"""The ``zdpin`` command line: run, compare, paper, robots, solvers, sweep.

Heavy modules (Pinocchio, Rerun, matplotlib) are imported inside the commands, so
``zdpin --help`` starts fast. Every error the library reports becomes one line on stderr and a
non-zero exit code (2 for bad usage), never a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class _UsageError(Exception):
    """A bad command-line value (exit code 2)."""


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise _UsageError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise _UsageError(f"{what} is empty")
    return values


def _number(strict: bool) -> Any:
    """An argparse type: a finite number > 0 (``strict``) or >= 0."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
            raise argparse.ArgumentTypeError(f"must be a finite number {'>' if strict else '>='} 0, got {text}")
        return v

    return parse


_positive_float = _number(strict=True)
_nonneg_float = _number(strict=False)


# -- arguments ---------------------------------------------------------------------------------------


def _add_viewer_args(p: argparse.ArgumentParser, save_help: str = "save the Rerun recording to FILE.rrd") -> None:
    g = p.add_argument_group("Rerun output")
    g.add_argument("--save", metavar="FILE", help=save_help)
    g.add_argument("--spawn", action="store_true", help="spawn the native Rerun viewer")
    g.add_argument(
        "--connect",
        nargs="?",
        const="rerun+http://127.0.0.1:9876/proxy",
        metavar="URL",
        help="stream to a running viewer (default %(const)s)",
    )
    g.add_argument("--serve", action="store_true", help="serve the web viewer (on --bind, loopback by default)")
    g.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDR",
        help="address the web viewer and gRPC proxy listen on (default %(default)s; others warn)",
    )


def _add_task_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("robot and task")
    src = g.add_mutually_exclusive_group()
    src.add_argument("--robot", default="planar5", help="a named arm (see `zdpin robots`; default %(default)s)")
    src.add_argument("--urdf", metavar="PATH", help="any URDF file")
    g.add_argument("--frame", help="task frame (default: the robot's tool frame)")
    g.add_argument("--task", choices=["planar", "position", "pose"], help="task kind (default per robot)")
    g.add_argument("--lock", action="append", default=[], metavar="JOINT[=VALUE]", help="lock a joint (repeatable)")
    g.add_argument("--q0", metavar="V1,V2,...", help="start configuration (default: the robot's reference)")
    g = p.add_argument_group("path")
    g.add_argument(
        "--path",
        default="circle",
        choices=["square", "circle", "line", "lissajous", "figure8"],
        help="desired path, placed at the start (default %(default)s)",
    )
    g.add_argument("--side", type=_positive_float, help="square side [m]")
    g.add_argument("--radius", type=_positive_float, help="circle radius [m]")
    g.add_argument("--size", type=_positive_float, help="line length or Lissajous amplitude [m]")
    g.add_argument("--period", type=_positive_float, help="period of the path [s] (default: --duration)")
    g.add_argument("--plane", default="xy", choices=["xy", "xz", "yz"], help="plane of the path (3-D tasks)")
    g = p.add_argument_group("loop")
    g.add_argument("--duration", type=_positive_float, default=10.0, help="T [s] (default %(default)s)")
    g.add_argument("--tau", type=_positive_float, default=1e-3, help="sampling period τ [s] (default %(default)s)")
    gg = g.add_mutually_exclusive_group()
    gg.add_argument("--h", type=_positive_float, help="step size h = τγ (default: the solver's)")
    gg.add_argument("--gamma", type=_positive_float, help="ZD gain γ [1/s]")
    g.add_argument(
        "--kappa",
        type=_nonneg_float,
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
        "--velocity-limits",
        choices=["on", "off"],
        default="off",
        help="scale commands to the URDF joint velocity limits (default %(default)s)",
    )
    g = p.add_argument_group("outputs")
    g.add_argument("--json", metavar="FILE", help="write the run record as JSON")
    g.add_argument("--export", metavar="FILE", help="write the per-step time series (.npz, .csv or .mat)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_viewer_args(p)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``zdpin run: error: ... (see zdpin run --help)``, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``zdpin``."""
    parser = _Parser(
        prog="zdpin",
        description="Redundancy resolution of robot arms with zeroing-dynamics pseudoinverse solvers.",
    )
    parser.add_argument("--version", action="version", version="zdpin 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("run", help="one MVN run on any arm", description="One MVN run on any arm.")
    p.add_argument("--solver", default="tdtzd-u", help="pseudoinverse model (see `zdpin solvers`)")
    _add_task_args(p)

    p = sub.add_parser("compare", help="the same task under several solvers, side by side")
    p.add_argument("--solvers", default="tdtzd-u,edtzd-u,newton,pinv", help="comma-separated solver names")
    _add_task_args(p)

    p = sub.add_parser("paper", help="reproduce the chapter's scenarios S1 and S2")
    p.add_argument("--json", metavar="FILE", help="write the records as JSON")
    p.add_argument("--save", metavar="DIR", help="write one .rrd per scenario into DIR")
    p.add_argument("--plots", metavar="DIR", help="write the chapter-style PNG figures into DIR")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument(
        "--explain",
        action="store_true",
        help="also run the studies that show where the errors come from (pinv, tau/10, kappa > 0)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    sub.add_parser("robots", help="the named arms")
    sub.add_parser("solvers", help="the pseudoinverse models")

    p = sub.add_parser("sweep", help="a parameter sweep over a grid (see `zdpin sweep --help`)")
    p.add_argument("grid", nargs="?", help="grid file (TOML or JSON)")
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
    p.add_argument("--out", metavar="DIR", default="sweep-out", help="output folder (default %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


# -- helpers -------------------------------------------------------------------------------------------


def _load_robot(args: argparse.Namespace) -> Any:
    from zdpin.robot import load_robot

    lock: dict[str, float | None] | None = None
    if args.lock:
        lock = {}
        for item in args.lock:
            name, _, value = item.partition("=")
            lock[name] = float(_floats(value, f"--lock {name}")[0]) if value else None
    q0 = _floats(args.q0, "--q0") if args.q0 else None
    return load_robot(args.urdf or args.robot, frame=args.frame, task=args.task, lock=lock, q_reference=None), q0


def _make_path(args: argparse.Namespace, robot: Any, q0: Any) -> Any:
    import numpy as np

    from zdpin.paths import PosePath, make_path

    q = robot.check_q(robot.q_reference if q0 is None else q0, "--q0")
    start = robot.placement(q)
    size = {"square": args.side, "circle": args.radius}.get(args.path) or args.size
    if robot.task == "pose":
        pos = make_path(args.path, start.translation, args.duration, size, args.plane, args.period)
        return PosePath(pos, start.rotation), q
    f = robot.fk(q)
    plane = "xy" if robot.task == "planar" else args.plane
    return make_path(args.path, np.asarray(f), args.duration, size, plane, args.period), q


def _options(args: argparse.Namespace, robot: Any, default_kappa: float = 10.0) -> Any:
    from zdpin.control import RunOptions

    vlim = None
    if args.velocity_limits == "on":
        from zdpin.nullspace import velocity_limits

        vlim = velocity_limits(robot, True)
    return RunOptions(
        tau=args.tau,
        duration=args.duration,
        kappa=default_kappa if args.kappa is None else args.kappa,
        on_singular=args.on_singular,
        velocity_limit=vlim,
        progress=not args.no_progress,
    )


def _solver_kw(args: argparse.Namespace) -> dict[str, float]:
    if args.gamma is not None:
        return {"gamma": args.gamma}
    return {} if args.h is None else {"h": args.h}


def _nullspace(args: argparse.Namespace, robot: Any) -> Any:
    if not args.nullspace:
        return None
    from zdpin.nullspace import make_nullspace

    return make_nullspace(args.nullspace, robot)


def _check_outputs(args: argparse.Namespace) -> None:
    from zdpin.io import EXPORT_FORMATS, check_writable

    for flag in ("json", "export", "save"):
        value = getattr(args, flag, None)
        if value:
            check_writable(value, f"--{flag}")
    if getattr(args, "export", None) and Path(args.export).suffix.lower() not in EXPORT_FORMATS:
        raise _UsageError(f"--export {args.export}: unknown format; use one of {', '.join(EXPORT_FORMATS)}")


def _open_viewer(args: argparse.Namespace, name: str) -> Any:
    """A Rerun recording for the requested outputs, or None when none is requested."""
    if not (args.save or args.spawn or args.connect or args.serve):
        return None
    from zdpin.recording import open_recording

    return open_recording(
        application_id="zdpin",
        recording_name=name,
        save=args.save,
        spawn=args.spawn,
        connect=args.connect,
        serve=args.serve,
        bind=args.bind,
    )


def _summary_lines(result: Any) -> list[str]:
    s = result.summary()
    lines = [
        f"  status {s['status']}, {s['steps']} steps, max ||e|| = {s['max_error']:.3e} m, "
        f"final ||e|| = {s['final_error']:.3e} m, {s['time_per_step_us']:.1f} us/step",
        f"  max ||JX - I|| = {s['max_residual'].get('right_inverse', math.nan):.3e}, "
        f"min sigma(J) = {s['min_sigma']:.3g}",
    ]
    if s["singular_steps"] or s["damped_steps"]:
        lines.append(f"  near-singular steps {s['singular_steps']}, damped steps {s['damped_steps']}")
    if s["scaled_steps"]:
        lines.append(f"  velocity-scaled steps {s['scaled_steps']}")
    for joint, v in s["limit_violations"].items():
        lines.append(f"  joint {joint} outside its limits at {v['count']} steps (worst by {v['worst_excess']:.3g})")
    return lines


# -- commands ------------------------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace, solvers: Sequence[str]) -> int:
    from zdpin.control import run
    from zdpin.io import export_timeseries, write_json
    from zdpin.solvers import make_solver

    _check_outputs(args)
    robot, q0 = _load_robot(args)
    path, q = _make_path(args, robot, q0)
    opts = _options(args, robot)
    kw = _solver_kw(args)
    made = [make_solver(name, tau=opts.tau, **({} if name in ("newton", "pinv", "dls") else kw)) for name in solvers]
    nullspace = _nullspace(args, robot)
    rec = _open_viewer(args, f"{args.command} {robot.name}")
    results: list[tuple[str, Any]] = []
    status = 0
    try:
        for solver in made:
            sinks = []
            if rec is not None:
                from zdpin.recording import Recorder

                sinks.append(Recorder(rec, prefix=f"runs/{solver.name}" if len(made) > 1 else "run"))
            try:
                res = run(robot, path, solver, q0=q, options=opts, sinks=sinks, nullspace=nullspace)
            except KeyboardInterrupt as exc:
                results.append((solver.name, exc.result))  # type: ignore[attr-defined]
                print(f"zdpin: interrupted during {solver.name}; partial outputs saved", file=sys.stderr)
                status = EXIT_INTERRUPTED
                break
            except Exception as exc:
                from zdpin.errors import ZdpinError

                if not isinstance(exc, ZdpinError) or not hasattr(exc, "result"):
                    raise
                results.append((solver.name, exc.result))
                print(f"zdpin: error: {exc}", file=sys.stderr)
                status = EXIT_FAILED
                if len(made) == 1:
                    break
                continue
            results.append((solver.name, res))
    finally:
        if rec is not None:
            from zdpin.recording import close_recording

            close_recording(rec)
        records = [r.to_record(robot=robot.describe(), path=path.describe()) for _, r in results]
        if args.json and records:
            write_json(args.json, records[0] if args.command == "run" else records)
        if args.export and results and args.command == "run":
            export_timeseries(results[0][1], args.export)
    print(robot.describe())
    if args.command == "run":
        for name, res in results:
            print(f"{name}:")
            print("\n".join(_summary_lines(res)))
    else:
        print(_compare_table(results))
    if rec is not None and args.serve:
        from zdpin.recording import wait_for_viewers

        wait_for_viewers(rec)
    return status


def _compare_table(results: Sequence[tuple[str, Any]]) -> str:
    head = [
        "solver",
        "status",
        "max ||e|| [m]",
        "final ||e|| [m]",
        "max ||JX-I||",
        "max ||XJX-X||",
        "max ||XJJ'-J'||",
        "us/step",
    ]
    rows = []
    for name, res in results:
        s = res.summary()
        mr = s["max_residual"]
        rows.append(
            [
                name,
                s["status"],
                f"{s['max_error']:.3e}",
                f"{s['final_error']:.3e}",
                f"{mr.get('right_inverse', math.nan):.2e}",
                f"{mr.get('zd', math.nan):.2e}",
                f"{mr.get('min_norm', math.nan):.2e}",
                f"{s['time_per_step_us']:.1f}",
            ]
        )
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)), *(fmt.format(*r) for r in rows)])


def _cmd_paper(args: argparse.Namespace) -> int:
    from zdpin.io import check_writable, check_writable_dir, write_json
    from zdpin.scenarios import SCENARIOS, results_table, run_scenario

    save_dir = check_writable_dir(args.save, "--save folder") if args.save else None
    plot_dir = check_writable_dir(args.plots, "--plots folder") if args.plots else None
    if args.json:
        check_writable(args.json, "--json")
    all_results = []
    for name in SCENARIOS:
        rec = None
        if save_dir is not None:
            from zdpin.recording import Recorder, open_recording

            rec = open_recording(
                application_id="zdpin", recording_name=f"paper {name}", save=str(save_dir / f"{name}.rrd")
            )

            def sinks(spec: Any, rec: Any = rec) -> list[Any]:
                return [Recorder(rec, prefix=f"{spec.solver}_tau{spec.tau:g}")]

        try:
            results = run_scenario(name, sinks=sinks if rec is not None else None, progress=not args.no_progress)
        finally:
            if rec is not None:
                from zdpin.recording import close_recording

                close_recording(rec)
        all_results.extend(results)
        if plot_dir is not None:
            _paper_plots(name, results, plot_dir)
    records = [r.record() for r in all_results]
    print(results_table(records, markdown=args.markdown))
    if args.explain:
        from zdpin.scenarios import explain

        studies = [r.record() for name in SCENARIOS for r in explain(name, progress=not args.no_progress)]
        print("\nwhere the error comes from (studies with changed settings; no chapter figure applies):")
        print(results_table(studies, markdown=args.markdown))
        records = records + [{**r, "study": True} for r in studies]
    if args.json:
        write_json(args.json, records)
    if save_dir is not None:
        print(f"recordings: {', '.join(str(save_dir / f'{n}.rrd') for n in SCENARIOS)}")
    if plot_dir is not None:
        print(f"figures: {plot_dir}/")
    return 0


def _paper_plots(name: str, results: Sequence[Any], out: Path) -> None:
    from zdpin import plots

    if name == "S1":
        main = next(r for r in results if r.spec.solver == "tdtzd-u")
        plots.save(
            plots.joint_figure(main.result, "S1, tdtzd-u: joint angles and velocities (Fig. 1.3)"),
            out / "S1_fig1.3_joints.png",
        )
        plots.save(
            plots.motion_figure(main.result, main.robot, title="S1, tdtzd-u: motion and error (Fig. 1.4)"),
            out / "S1_fig1.4_motion.png",
        )
        runs = [(r.spec.solver, r.result) for r in results if r.spec.solver != "tdtzd-u"]
        plots.save(
            plots.error_figure(runs, "S1: Euler-type models and Newton iteration (Fig. 1.5)"),
            out / "S1_fig1.5_errors.png",
        )
    else:
        runs = [(f"{r.spec.solver}, tau={r.spec.tau:g} s", r.result) for r in results]
        plots.save(plots.error_figure(runs, "S2: three-link arm, h = 1 (Fig. 1.6)"), out / "S2_fig1.6_errors.png")
        main = results[-1]
        plots.save(
            plots.motion_figure(main.result, main.robot, title=f"S2, {main.spec.solver}: motion and error"),
            out / "S2_motion.png",
        )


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
    from zdpin.solvers import solver_descriptions

    d = solver_descriptions()
    w = max(map(len, d))
    for name, text in d.items():
        print(f"{name:<{w}}  {text}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from zdpin.sweep import cli_sweep

    return int(cli_sweep(args))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``zdpin`` (and ``python -m zdpin``). Returns the exit code."""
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


def _dispatch(args: argparse.Namespace) -> int:
    from zdpin.errors import ConfigError, UnknownNameError, ZdpinError

    try:
        if args.command in ("run", "compare"):
            solvers = [args.solver] if args.command == "run" else [s for s in args.solvers.split(",") if s]
            return _cmd_run(args, solvers)
        if args.command == "paper":
            return _cmd_paper(args)
        if args.command == "robots":
            return _cmd_robots()
        if args.command == "solvers":
            return _cmd_solvers()
        return _cmd_sweep(args)
    except _UsageError as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ConfigError, UnknownNameError) as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ZdpinError as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("zdpin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        print(f"zdpin: error: {exc}", file=sys.stderr)
        return EXIT_FAILED

"""``zdpin run`` and ``zdpin compare``: the task from the arguments, the runs, their outputs and summaries."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from zdpin.cli.parser import EXIT_FAILED, EXIT_INTERRUPTED, _floats, _UsageError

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
    from zdpin.io import OutputAttempts, export_runs, write_json
    from zdpin.solvers import make_solver

    _check_outputs(args)
    robot, q0 = _load_robot(args)
    path, q = _make_path(args, robot, q0)
    opts = _options(args, robot)
    # -- robust branch: options that do not apply to this robot, and the task checked before any run
    from zdpin.cli.parser import check_task_options
    from zdpin.preflight import check_task

    check_task_options(args, robot)
    check_task(robot, path, opts.tau, opts.duration, q)
    # --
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
        outputs = OutputAttempts()  # robust branch: every output attempted, one line per failure
        if rec is not None:
            from zdpin.recording import close_recording

            with outputs.attempt("--save", args.save):
                close_recording(rec)
        records = [r.to_record(robot=robot.describe(), path=path.describe()) for _, r in results]
        if args.json and records:
            with outputs.attempt("--json", args.json):
                write_json(args.json, records[0] if args.command == "run" else records)
        if args.export and results:
            with outputs.attempt("--export", args.export):
                export_runs(results, args.export, per_solver=args.command == "compare")
        status = outputs.report(status)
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

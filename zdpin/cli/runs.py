"""``zdpin run`` and ``zdpin compare``: the task from the arguments, the runs, their outputs and summaries."""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from zdpin.cli.parser import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_TRACKING_LOST, UsageError, parse_floats

# -- helpers -------------------------------------------------------------------------------------------


def _load_robot(args: argparse.Namespace) -> Any:
    from zdpin.cli.inspect import parse_locks, robot_file_kwargs
    from zdpin.robot import load_robot

    lock = parse_locks(args.lock)
    q0 = parse_floats(args.q0, "--q0") if args.q0 else None
    kw = robot_file_kwargs(args)  # --package-dir, --xacro-arg
    return load_robot(args.urdf or args.robot, frame=args.frame, task=args.task, lock=lock, q_reference=None, **kw), q0


def path_from_args(args: argparse.Namespace, robot: Any, q0: Any) -> Any:
    """The desired path the options describe, started at the tool's pose at ``q0``; returns (path, q0)."""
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
    """The run's options; it streams (no per-step arrays) unless ``--export`` needs them."""
    from zdpin.control import RunOptions

    vlim = None
    if args.velocity_limits == "on":
        from zdpin.nullspace import velocity_limits

        vlim = velocity_limits(robot, True)
    return RunOptions(  # τ is the solvers' (made with --tau)
        duration=args.duration,
        kappa=default_kappa if args.kappa is None else args.kappa,
        on_singular=args.on_singular,
        velocity_limit=vlim,
        joint_update=getattr(args, "joint_update", "euler"),
        feedforward=getattr(args, "feedforward", "rate"),
        engine=getattr(args, "engine", "numpy"),
        tolerance=getattr(args, "tolerance", None),
        keep_arrays=bool(getattr(args, "export", None)),  # run and compare (one file per solver) export arrays
        progress=not args.no_progress,
        measurement_noise=_measurement_noise(args),
    )


def _solver_kw(args: argparse.Namespace) -> dict[str, float]:
    if args.gamma is not None:
        return {"gamma": args.gamma}
    return {} if args.h is None else {"h": args.h}


def _zd_kw(args: argparse.Namespace, name: str) -> dict[str, Any]:
    """--activation, --integral, --noise for solver ``name``: those it takes (the parser checked the rest)."""
    from zdpin.cli.parser import ZD_OPTIONS, takes_option

    return {
        kw: getattr(args, dest)
        for dest, kw in ZD_OPTIONS.items()
        if getattr(args, dest, None) is not None and takes_option(name, dest)
    }


def _measurement_noise(args: argparse.Namespace) -> Any:
    """--q-noise and --jacobian-noise as a MeasurementNoise (None without either)."""
    q, J = getattr(args, "q_noise", None), getattr(args, "jacobian_noise", None)
    if q is None and J is None:
        return None
    from zdpin.control import MeasurementNoise

    return MeasurementNoise(q=q, J=J)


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
            final = Path(value).resolve()  # through a symlink: its target is what gets written
            if final.exists() and not final.is_file():
                raise UsageError(f"--{flag} {value}: not a regular file (a device, a pipe?); give a file path")
            check_writable(final, f"--{flag}")
    if getattr(args, "export", None) and Path(args.export).suffix.lower() not in EXPORT_FORMATS:
        raise UsageError(f"--export {args.export}: unknown format; use one of {', '.join(EXPORT_FORMATS)}")


def _partial_name(save: str) -> Path:
    """Where a recording is written until the command ends.

    Beside ``save`` (beside its target when it is a symlink), hidden, this process's.
    """
    target = Path(save).resolve()
    return target.with_name(f".{target.name}.{os.getpid()}.partial.rrd")


def _open_viewer(args: argparse.Namespace, name: str) -> Any:
    """A Rerun recording for the requested outputs, or None when none is requested.

    A saved recording is written under a temporary name (:func:`_partial_name`) and moved over
    ``--save`` when the command ends, so an older recording stays whole until then.
    """
    if not (args.save or args.spawn or args.connect or args.serve or args.stdout):
        return None
    from zdpin.recording import open_recording

    if args.stdout:  # the only output (check_args): the .rrd stream on file descriptor 1
        import signal

        # a reader that goes away (`| head`) ends zdpin as it ends any pipeline's writer: Rerun's
        # stdout sink would otherwise wait forever on the closed pipe
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
        rec = open_recording(application_id="zdpin", recording_name=name)
        rec.stdout()
        return rec
    return open_recording(
        application_id="zdpin",
        recording_name=name,
        save=_partial_name(args.save) if args.save else None,
        spawn=args.spawn,
        connect=args.connect,
        serve=args.serve,
        bind=args.bind,
    )


def _live(args: argparse.Namespace) -> bool:
    """Whether the recording goes to a viewer as it is made (not only to ``--save``)."""
    return bool(args.spawn or args.connect or args.serve or args.stdout)


def _choice_lines(robot: Any, q0: Any) -> list[str]:
    """What the run starts from and why: the tool frame, the reference configuration, q0 in joint terms."""
    from zdpin.control.records import joint_record

    rec = joint_record(robot, q0)
    start = ", ".join(f"{n} = {v:.4g}" for n, v in rec["q0"].items())
    lines = [f"  tool frame {robot.frame!r}: {robot.frame_reason or 'given'}"]
    lines.append(f"  reference configuration: {rec['reference']['source'] or 'the robot default'}")
    lines.append(f"  q0 ({rec['q0_source']}): {start}")
    return lines


def _summary_lines(result: Any) -> list[str]:
    s = result.summary()
    if not result.steps_done:
        return [f"  status {s['status']}, no steps" + (f" ({s['error']})" if s["error"] else "")]
    lines = [
        f"  status {s['status']}, {s['steps']} steps, max ||e|| = {s['max_error']:.3e} m "
        f"(t = {s['max_error_t']:g} s), final ||e|| = {s['final_error']:.3e} m, {s['time_per_step_us']:.1f} us/step"
        + (f" (after {s['start_time_s']:.2f} s of start-up)" if s["start_time_s"] >= 0.01 else ""),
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


def cmd_run(args: argparse.Namespace, solvers: Sequence[str]) -> int:
    """``zdpin run`` / ``zdpin compare``.

    Signals (SIGINT, SIGTERM, SIGHUP) stop the runs between two blocks; the outputs are written
    whatever stopped them.
    """
    from zdpin.control.interrupts import TERMINATING, deferred_signals

    with deferred_signals(TERMINATING) as pending, _text_to_stderr(args.stdout):
        status, serving = _run_all(args, solvers, pending)
    if serving is not None:  # outside the deferral: Ctrl-C stops the served viewer at once
        from zdpin.recording import wait_for_viewers

        wait_for_viewers(serving)
    return status


def _text_to_stderr(on: bool) -> Any:
    """With ``--stdout`` the recording owns standard output: zdpin's own text goes to stderr."""
    import contextlib

    return contextlib.redirect_stdout(sys.stderr) if on else contextlib.nullcontext()


def _run_all(args: argparse.Namespace, solvers: Sequence[str], pending: Any) -> tuple[int, Any]:
    """The runs and their outputs; returns the exit code and the recording to keep serving (or None)."""
    from zdpin.control import Run
    from zdpin.errors import ZdpinError
    from zdpin.solvers import make_solver, solver_class

    _check_outputs(args)
    robot, q0 = _load_robot(args)
    path, q = path_from_args(args, robot, q0)
    opts = _options(args, robot)
    # -- robust branch: options that do not apply to this robot, and the task checked before any run
    from zdpin.cli.parser import check_task_options, checks_h
    from zdpin.preflight import check_task

    check_task_options(args, robot)
    check_task(robot, path, args.tau, opts.duration, q, allow_singular=True)  # the policy handles a singular q0
    # --
    kw = _solver_kw(args)
    made = [
        make_solver(
            name,
            tau=args.tau,
            **(kw if solver_class(name).traits.has_gain else {}),
            **_zd_kw(args, name),
            **({"check_h": False} if args.allow_unstable and checks_h(name) else {}),
        )
        for name in solvers
    ]
    nullspace = _nullspace(args, robot)
    rec = _open_viewer(args, f"{args.command} {robot.name}")
    results: list[tuple[str, Any]] = []
    status = 0
    stopped: BaseException | None = None
    try:
        for solver in made:
            sinks = []
            if rec is not None:
                from zdpin.recording import Recorder

                prefix = f"runs/{solver.name}" if len(made) > 1 else "run"
                # a viewer gets the layout at each run's start; a file once more at the end
                live = _live(args) or not results
                sinks.append(Recorder(rec, prefix=prefix, blueprint=live, precision=args.record_precision))
            job = Run(robot, path, solver, q0=q, options=opts, sinks=sinks, nullspace=nullspace)
            results.append((solver.name, job.result))  # before it can fail: it holds whatever happens
            try:
                job.execute()
            except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (Interrupted)
                stopped = exc
                break
            except Exception as exc:
                if not isinstance(exc, ZdpinError):
                    stopped = exc  # a sink failed (e.g. the disk is full): no more runs
                    break
                print(f"zdpin: error: {exc}", file=sys.stderr)
                status = EXIT_FAILED
                if len(made) == 1:
                    break
                continue
            if job.result.status == "tracking-lost":
                print(f"zdpin: {solver.name}: {job.result.error}", file=sys.stderr)
                status = status or EXIT_TRACKING_LOST
    except KeyboardInterrupt as exc:  # between runs, or while a recorder started
        stopped = exc
    finally:
        pending.insist = False  # the outputs are written even if the user presses Ctrl-C again
        status = _write_outputs(args, robot, path, rec, results, status)
    try:
        pending.check()  # a signal that came while the last outputs were written
    except KeyboardInterrupt as exc:
        stopped = stopped or exc
    if stopped is not None:
        status = _report_stop(stopped, results[-1][0] if results else "set-up")
    print(robot.describe())
    print("\n".join(_choice_lines(robot, q)))  # jointterms: the frame and the start, and why
    if args.command == "run":
        for name, res in results:
            print(f"{name}:")
            print("\n".join(_summary_lines(res)))
    else:
        print(_compare_table(results))
    return status, rec if rec is not None and args.serve and stopped is None else None


def _report_stop(stopped: BaseException, during: str) -> int:
    """One line on stderr for what stopped the runs; the exit code it gives."""
    from zdpin.control import Interrupted

    if isinstance(stopped, KeyboardInterrupt):
        how = str(stopped) if isinstance(stopped, Interrupted) else "interrupted"
        print(f"zdpin: {how} during {during}; partial outputs saved", file=sys.stderr)
        return stopped.exit_code if isinstance(stopped, Interrupted) else EXIT_INTERRUPTED
    print(f"zdpin: error: {type(stopped).__name__}: {stopped}; partial outputs saved", file=sys.stderr)
    return EXIT_FAILED


def _write_outputs(
    args: argparse.Namespace, robot: Any, path: Any, rec: Any, results: list[tuple[str, Any]], status: int
) -> int:
    """Close the recording and move it to ``--save``; write the JSON and the export (each attempted).

    Returns:
        ``status``, or :data:`EXIT_FAILED` if it was 0 and an output could not be written (each
        failure said on stderr in one line).
    """
    from zdpin.io import OutputAttempts, export_runs, write_json

    for _, res in results:
        if res.status == "running":  # stopped before it began
            res.status, res.error = "interrupted", res.error or "stopped before the first step"
    outputs = OutputAttempts()
    if rec is not None:
        from zdpin.recording import close_recording, send_default_blueprint

        with outputs.attempt("--save", args.save):
            send_default_blueprint(rec)  # every run's views, unless the last layout sent has them
            close_recording(rec)
            if args.save:
                os.replace(_partial_name(args.save), Path(args.save).resolve())  # a symlink stays a link
    records = [r.to_record(joints=robot, robot=robot.describe(), path=path.describe()) for _, r in results]
    if args.json and records:
        with outputs.attempt("--json", args.json):
            write_json(args.json, records[0] if args.command == "run" else records)
    if args.export and results:
        with outputs.attempt("--export", args.export):
            export_runs(results, args.export, per_solver=args.command == "compare", robot=robot)
    return outputs.report(status, EXIT_FAILED)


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
                "-" if s["time_per_step_us"] is None else f"{s['time_per_step_us']:.1f}",
            ]
        )
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)), *(fmt.format(*r) for r in rows)])

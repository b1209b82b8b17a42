"""``zdpin noise``: plain vs integration-enhanced ZD under each noise kind, on the chapter's arms and the Panda.

Writes into ``--out``: ``residual_<arm>.png`` and ``tracking_<arm>.png`` per arm, ``table.md`` and
``table.json``, and one recording ``noise.rrd`` with every run under its own entity prefix.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

#: The files ``zdpin noise`` writes besides the figures.
TABLE_MD, TABLE_JSON, RECORDING = "table.md", "table.json", "noise.rrd"


def add_noise_parser(sub: Any) -> None:
    """The ``noise`` subcommand's arguments."""
    from zdpin.cli.parser import add_precision_arg, folder_arg
    from zdpin.experiments.kinds import CASE_NAMES, NOISES

    p = sub.add_parser(
        "noise",
        help="the noise experiment: plain vs integration-enhanced ZD under each noise kind",
        description=(
            "Runs each arm's ZD model plain and with the integral term under each noise in the model's dynamics "
            f"({', '.join(f'{k} = {v}' for k, v in NOISES.items() if v)}); writes the residual and tracking-error "
            "figures, a table (Markdown and JSON) and one Rerun recording with the runs side by side."
        ),
    )
    p.add_argument(
        "--out", metavar="DIR", type=folder_arg, default="noise-out", help="output folder (default %(default)s)"
    )
    p.add_argument("--cases", default=",".join(CASE_NAMES), metavar="A,B", help="arms to run (default %(default)s)")
    p.add_argument("--noises", default=",".join(NOISES), metavar="A,B", help="noise kinds to run (default %(default)s)")
    p.add_argument("--quick", action="store_true", help="1 s runs instead of one lap (a smoke test)")
    p.add_argument("--no-record", action="store_true", help="no Rerun recording")
    add_precision_arg(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _names(text: str, option: str, known: Any) -> list[str]:
    from zdpin.cli.parser import UsageError

    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if not names or bad:
        raise UsageError(f"{option} {text!r}: unknown {', '.join(bad) or 'empty'}; choose from {', '.join(known)}")
    return names


def cmd_noise(args: argparse.Namespace) -> int:
    """Run the experiment and write its outputs. Returns the exit code (1 if a run did not end ``ok``)."""
    from zdpin import plots
    from zdpin.experiments import noise as experiment
    from zdpin.io import OutputAttempts, check_writable_dir, write_json

    cases = _names(args.cases, "--cases", experiment.CASES)
    kinds = _names(args.noises, "--noises", experiment.NOISES)
    out = Path(check_writable_dir(args.out, "--out folder"))
    rec = None
    sinks = None
    if not args.no_record:
        from zdpin.recording import Recorder, open_recording, recorded_runs

        rec = open_recording(application_id="zdpin", recording_name="noise", save=str(out / RECORDING))

        def sinks(job: Any) -> list[Any]:
            # the Panda's meshes (~7 MB) once per arm: drawn in its noise-free plain run only
            draw = job.case.robot.startswith("planar") or (job.noise == kinds[0] and not job.enhanced)
            prefix = f"runs/{job.case.name}/{job.label}"
            first = not recorded_runs(rec)  # the layout at the first run and at the end (30 runs: 3 s of layouts)
            return [
                Recorder(
                    rec, prefix=prefix, robot=draw, path_samples=2000, blueprint=first, precision=args.record_precision
                )
            ]

    outputs = OutputAttempts()
    try:
        runs = experiment.run_noise_experiment(
            cases, kinds, quick=args.quick, sinks=sinks, progress=False if args.no_progress else None
        )
    finally:
        if rec is not None:
            from zdpin.recording import close_recording, send_default_blueprint

            with outputs.attempt("recording", out / RECORDING):
                send_default_blueprint(rec)  # every run's views, unless the first run's layout has them
                close_recording(rec)
    table = experiment.noise_table(runs)
    with outputs.attempt("table", out / TABLE_MD):
        (out / TABLE_MD).write_text(table + "\n")
    with outputs.attempt("table", out / TABLE_JSON):
        write_json(out / TABLE_JSON, [r.record() for r in runs])
    for case in cases:
        for name, figure in (("residual", experiment.residual_figure), ("tracking", experiment.tracking_figure)):
            with outputs.attempt("figure", out / f"{name}_{case}.png"):
                plots.save(figure(runs, case), out / f"{name}_{case}.png")
    print(table)
    print(
        f"\noutputs: {out}/ ({TABLE_MD}, {TABLE_JSON}, residual_*.png, tracking_*.png"
        + (f", {RECORDING})" if rec is not None else ")")
    )
    failed = [r.label for r in runs if r.result.status != "ok"]
    if failed:
        import sys

        print(f"zdpin: runs not ok: {', '.join(failed)}", file=sys.stderr)
    return outputs.report(1 if failed else 0)

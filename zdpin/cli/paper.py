"""``zdpin paper``: the chapter's scenarios S1 and S2, their table, recordings and figures.

After the chapter's table comes a second one, labelled as beyond the chapter: the same runs (same τ,
h, κ = 0, every model) under the second-order joint update, with the chapter's figure and the Euler
update's max ‖ε‖ beside for comparison. Recordings and figures are of the chapter's runs only.
"""

from __future__ import annotations

import argparse
import functools
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from zdpin.control.options import Engine

SECOND_ORDER: Final = "second-order"
#: The heading of the second table.
BEYOND_TITLE = (
    "beyond the chapter: the same runs under the second-order joint update "
    "θ̇ = X(ṙ_d + κε − ½τJ̇θ̇⁰), same τ, h and κ = 0 as the chapter's; "
    "the chapter's figure and the Euler update's max ||e|| beside, for comparison:"
)

#: The figures ``paper --plots DIR`` writes, by scenario.
PLOTS = {
    "S1": ("S1_fig1.3_joints.png", "S1_fig1.4_motion.png", "S1_fig1.5_errors.png"),
    "S2": ("S2_fig1.6_errors.png", "S2_motion.png"),
}


def cmd_paper(args: argparse.Namespace) -> int:
    """``zdpin paper``: the chapter's two scenarios, their table, recordings and figures. Returns the exit code."""
    from zdpin.io import check_writable, check_writable_dir, output_target
    from zdpin.scenarios import SCENARIOS

    save_dir = check_writable_dir(args.save, "--save folder") if args.save else None
    plot_dir = check_writable_dir(args.plots, "--plots folder") if args.plots else None
    if args.json:
        check_writable(args.json, "--json")
    files = [("--save", save_dir, [f"{n}.rrd" for n in SCENARIOS]), ("--plots", plot_dir, sum(PLOTS.values(), ()))]
    for option, folder, names in files:  # every file is a regular file (or a link to one) before anything runs
        if folder is not None:
            for file in names:
                output_target(folder / file, option, notice=True)
    with _beside(functools.partial(second_order_records, args.engine)) as beyond_records:
        return _paper_tables(args, save_dir, plot_dir, beyond_records)


def second_order_records(engine: Engine = "numpy") -> list[dict[str, Any]]:
    """The records of S1 and S2 under the second-order joint update (every model, the chapter's settings)."""
    from zdpin.scenarios import SCENARIOS, run_scenario

    runs = (run_scenario(name, joint_update=SECOND_ORDER, engine=engine) for name in SCENARIOS)
    return [r.record() for results in runs for r in results]


@contextmanager
def _beside(work: Callable[[], list[dict[str, Any]]]) -> Iterator[Callable[[], list[dict[str, Any]]]]:
    """Runs ``work`` in a second process while the chapter's runs go on (one process on one core).

    Yields the function that returns ``work``'s result (waiting for it). The second table's runs
    have no sinks and no progress bar, so only their records cross the process boundary.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if cores < 2:
        yield work
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        future = pool.submit(work)
        try:
            yield future.result
        finally:
            future.cancel()


def _paper_tables(
    args: argparse.Namespace,
    save_dir: Path | None,
    plot_dir: Path | None,
    beyond_records: Callable[[], list[dict[str, Any]]],
) -> int:
    from zdpin.io import OutputAttempts, write_json
    from zdpin.scenarios import SCENARIOS, results_table, run_scenario

    all_results = []
    outputs = OutputAttempts()  # a recording that fails (disk full) does not stop the others or the JSON
    for name in SCENARIOS:
        rec = None
        if save_dir is not None:
            from zdpin.recording import Recorder, open_recording, recorded_runs

            rec = open_recording(
                application_id="zdpin", recording_name=f"paper {name}", save=str(save_dir / f"{name}.rrd")
            )

            def sinks(spec: Any, rec: Any = rec) -> list[Any]:  # the layout at the first run and at the end
                first = not recorded_runs(rec)
                prefix = f"{spec.solver}_tau{spec.tau:g}"
                return [Recorder(rec, prefix=prefix, blueprint=first, precision=args.record_precision)]

        try:
            results = run_scenario(
                name, sinks=sinks if rec is not None else None, progress=not args.no_progress, engine=args.engine
            )
        finally:
            if rec is not None:
                from zdpin.recording import close_recording, send_default_blueprint

                with outputs.attempt("--save", save_dir / f"{name}.rrd" if save_dir else None):
                    send_default_blueprint(rec)  # every run's views, unless the first run's layout has them
                    close_recording(rec)
        all_results.extend(results)
        if plot_dir is not None:
            _paper_plots(name, results, plot_dir)
    records = [r.record() for r in all_results]
    print(results_table(records, markdown=args.markdown))
    beyond = beyond_records()
    print(f"\n{BEYOND_TITLE}" + ("\n" if args.markdown else ""))  # Markdown: the table is its own block
    print(results_table(beyond, markdown=args.markdown, compare=records))
    records = records + beyond
    if args.explain:
        from zdpin.scenarios import explain

        studies = [r.record() for name in SCENARIOS for r in explain(name, progress=not args.no_progress)]
        print("\nwhere the error comes from (studies with changed settings; no chapter figure applies):")
        print(results_table(studies, markdown=args.markdown))
        records = records + [{**r, "study": True} for r in studies]
    if args.json:
        with outputs.attempt("--json", args.json):
            write_json(args.json, records)
    if save_dir is not None:
        print(f"recordings: {', '.join(str(save_dir / f'{n}.rrd') for n in SCENARIOS)}")
    if plot_dir is not None:
        print(f"figures: {plot_dir}/")
    return outputs.report(0)


def _paper_plots(name: str, results: Sequence[Any], out: Path) -> None:
    from zdpin import plots

    if name == "S1":
        main = next(r for r in results if r.spec.solver == "tdtzd-u")
        plots.save(
            plots.joint_figure(main.result, "S1, tdtzd-u: joint angles and velocities (Fig. 1.3)"),
            out / PLOTS["S1"][0],
        )
        plots.save(
            plots.motion_figure(main.result, main.robot, title="S1, tdtzd-u: motion and error (Fig. 1.4)"),
            out / PLOTS["S1"][1],
        )
        runs = [(r.spec.solver, r.result) for r in results if r.spec.solver != "tdtzd-u"]
        plots.save(
            plots.error_figure(runs, "S1: Euler-type models and Newton iteration (Fig. 1.5)"),
            out / PLOTS["S1"][2],
        )
    else:
        runs = [(f"{r.spec.solver}, tau={r.spec.tau:g} s", r.result) for r in results]
        plots.save(plots.error_figure(runs, "S2: three-link arm, h = 1 (Fig. 1.6)"), out / PLOTS["S2"][0])
        main = results[-1]
        plots.save(
            plots.motion_figure(main.result, main.robot, title=f"S2, {main.spec.solver}: motion and error"),
            out / PLOTS["S2"][1],
        )

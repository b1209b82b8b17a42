"""The chapter's two reference scenarios (docs/theory.md#scenarios) as presets, and the measured-vs-stated table.

S1: five-link arm, square of side 2.4 m in T = 20 s, τ = 1 ms, h = 0.3, κ = 0; models
``tdtzd-u`` (main), ``edtzd-u``, ``edtzd-k``, ``newton``.
S2: three-link arm, square of side 0.5 m in T = 40 s, κ = 0; ``edtzd-k`` and ``edtzd-u`` with h = 1
at τ = 10 ms and 1 ms.

The chapter integrates the joints by forward Euler, θ_{k+1} = θ_k ⊕ τθ̇_k (``joint_update="euler"``,
the default). Beyond the chapter, the same runs go with the second-order joint update
(``joint_update="second-order"``, docs/theory.md#second-order-update): same τ, h and κ, so the models'
own differences show instead of the update's O(τ) error.

The settings are the chapter's; nothing here is tuned to make a figure match.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from zdpin.control import RunOptions, RunResult, Sink, run
from zdpin.control.options import Engine
from zdpin.errors import UnknownNameError
from zdpin.paths import Square
from zdpin.robot import Robot, load_robot
from zdpin.solvers import solver_class

JointUpdate = Literal["euler", "second-order"]
#: The joint updates a scenario runs under: the chapter's, then the one beyond it.
JOINT_UPDATES: tuple[JointUpdate, ...] = ("euler", "second-order")


@dataclass(frozen=True)
class ScenarioRun:
    """One model run of a scenario, with what the chapter states for it.

    Attributes:
        solver: Solver name.
        tau: Sampling period τ [s].
        h: Step size h = τγ.
        chapter_max_error: The chapter's stated max ‖ε‖ [m] (``None`` where it states none).
        chapter_relation: ``<`` (an upper bound), ``~`` (about) or ``order`` (order of magnitude).
        chapter_note: Where the figure comes from.
    """

    solver: str
    tau: float
    h: float
    chapter_max_error: float | None = None
    chapter_relation: str = ""
    chapter_note: str = ""


@dataclass(frozen=True)
class Scenario:
    """A reference scenario: arm, start, square path, and the model runs."""

    name: str
    title: str
    robot: str
    q0: tuple[float, ...]
    side: float
    period: float
    kappa: float
    runs: tuple[ScenarioRun, ...]

    @property
    def duration(self) -> float:
        """Run duration T [s]: one lap of the square."""
        return self.period

    def path(self, robot: Robot) -> Square:
        """The square from the arm's initial tip position (its top-right corner, docs/theory.md#paths)."""
        return Square(robot.fk(np.array(self.q0)), self.side, self.period)


_PI = math.pi
SCENARIOS: dict[str, Scenario] = {
    "S1": Scenario(
        name="S1",
        title="five-link planar arm, square of side 2.4 m (chapter §1.3, Figs. 1.3-1.5)",
        robot="planar5",
        q0=(_PI / 4, _PI / 12, _PI / 4, _PI / 12, _PI / 4),
        side=2.4,
        period=20.0,
        kappa=0.0,
        runs=(
            ScenarioRun("tdtzd-u", 1e-3, 0.3, 2.0e-5, "<", "Fig. 1.4: max error below 2.0e-5 m"),
            ScenarioRun("edtzd-u", 1e-3, 0.3, 6e-5, "~", "Fig. 1.5: 'the Euler model' about 6e-5 m"),
            ScenarioRun("edtzd-k", 1e-3, 0.3, 6e-5, "~", "Fig. 1.5: 'the Euler model' about 6e-5 m"),
            ScenarioRun("newton", 1e-3, 1.0, 3e-4, "~", "Fig. 1.5: Newton iteration about 3e-4 m"),
        ),
    ),
    "S2": Scenario(
        name="S2",
        title="three-link planar arm, square of side 0.5 m (chapter §1.3, Fig. 1.6)",
        robot="planar3",
        q0=(_PI / 6, _PI / 6, _PI / 6),
        side=0.5,
        period=40.0,
        kappa=0.0,
        runs=(
            ScenarioRun("edtzd-k", 1e-2, 1.0, 1e-4, "order", "Fig. 1.6: order 1e-4 m at tau = 10 ms"),
            ScenarioRun("edtzd-u", 1e-2, 1.0, 1e-4, "order", "Fig. 1.6: order 1e-4 m at tau = 10 ms"),
            ScenarioRun("edtzd-k", 1e-3, 1.0, 1e-5, "order", "Fig. 1.6: order 1e-5 m at tau = 1 ms"),
            ScenarioRun("edtzd-u", 1e-3, 1.0, 1e-5, "order", "Fig. 1.6: order 1e-5 m at tau = 1 ms"),
        ),
    ),
}


def get_scenario(name: str) -> Scenario:
    """A scenario by name (``S1``, ``S2``)."""
    key = name.upper()
    if key not in SCENARIOS:
        raise UnknownNameError(f"unknown scenario {name!r}; available: {', '.join(SCENARIOS)}")
    return SCENARIOS[key]


@dataclass
class ScenarioResult:
    """One model run of a scenario and its result."""

    scenario: Scenario
    spec: ScenarioRun
    result: RunResult
    robot: Robot
    joint_update: JointUpdate = "euler"

    def record(self) -> dict[str, Any]:
        """The JSON record: scenario, solver, τ, h, κ, joint update, duration, steps, errors, chapter's figure, engine.

        ``joint_update`` is ``euler`` (the chapter's) or ``second-order`` (beyond the chapter; the
        chapter's figure is kept for comparison).
        """
        r = self.result
        return {
            "scenario": self.scenario.name,
            "solver": self.spec.solver,
            "tau": self.spec.tau,
            "h": self.spec.h,
            "kappa": self.scenario.kappa,
            "joint_update": self.joint_update,
            "duration": self.scenario.duration,
            "steps": r.steps,
            "max_error": r.max_error,
            "final_error": r.final_error,
            "chapter_max_error": self.spec.chapter_max_error,
            "chapter_relation": self.spec.chapter_relation,
            "chapter_note": self.spec.chapter_note,
            "wall_time_s": r.wall_time_s,
            "status": r.status,
            "engine": r.settings.get("engine", "numpy"),
            "max_right_inverse_residual": float(np.nanmax(r.residuals["right_inverse"]))
            if r.residuals["right_inverse"].size
            else None,
        }


def run_scenario(
    name: str,
    solvers: Sequence[str] | None = None,
    taus: Sequence[float] | None = None,
    sinks: Callable[[ScenarioRun], Sequence[Sink]] | None = None,
    progress: bool | None = False,
    joint_update: JointUpdate = "euler",
    engine: Engine = "numpy",
    **overrides: Any,
) -> list[ScenarioResult]:
    """Run every model of a scenario as the chapter sets it.

    Args:
        name: ``S1`` or ``S2``.
        solvers: Run only these models of the scenario.
        taus: Run only the runs at these sampling periods (as the chapter sets them).
        sinks: Gives the sinks of each model run (e.g. a recorder with one entity prefix per model).
        progress: Progress bar per run.
        joint_update: ``euler`` (the chapter's) or ``second-order`` (beyond the chapter: every other
            setting as the chapter's; the chapter's figure stays in the records for comparison).
        engine: The tick's engine (:class:`~zdpin.control.RunOptions`); the same results to 1e-12.
        **overrides: Change a setting of every run (``tau``, ``kappa``, ``h``) — for the studies that
            explain a difference (docs/theory.md#s1), never to make a figure match.

    Returns:
        One :class:`ScenarioResult` per model run.
    """
    sc = get_scenario(name)
    robot = load_robot(sc.robot)
    path = sc.path(robot)
    kappa = float(overrides.pop("kappa", sc.kappa))
    out = []
    for spec in sc.runs:
        if solvers is not None and spec.solver not in solvers:
            continue
        if taus is not None and not any(math.isclose(spec.tau, t) for t in taus):
            continue
        spec_run = replace(spec, **{k: v for k, v in overrides.items() if k in ("tau", "h")})
        if overrides or kappa != sc.kappa:
            changed = ", ".join(
                f"{k} = {v:g}" for k, v in {**overrides, "kappa": kappa}.items() if k != "kappa" or kappa != sc.kappa
            )
            spec_run = replace(spec_run, chapter_max_error=None, chapter_relation="", chapter_note=f"study: {changed}")
        opts = RunOptions(
            tau=spec_run.tau,
            duration=sc.duration,
            kappa=kappa,
            joint_update=joint_update,
            progress=progress,
            engine=engine,
        )
        kw: dict[str, Any] = {"h": spec_run.h} if solver_class(spec_run.solver).traits.has_gain else {}
        res = run(robot, path, spec_run.solver, q0=sc.q0, options=opts, sinks=sinks(spec_run) if sinks else (), **kw)
        scen = replace(sc, kappa=kappa) if kappa != sc.kappa else sc
        out.append(ScenarioResult(scen, spec_run, res, robot, joint_update))
    return out


def paper(
    sinks: Callable[[Scenario, ScenarioRun], Sequence[Sink]] | None = None,
    progress: bool | None = False,
    joint_update: JointUpdate = "euler",
    engine: Engine = "numpy",
) -> list[ScenarioResult]:
    """Run S1 and S2 with every model, as the chapter sets them (or under the second-order joint update)."""
    results: list[ScenarioResult] = []
    for name, sc in SCENARIOS.items():
        per_run = (lambda spec, sc=sc: sinks(sc, spec)) if sinks else None
        results.extend(run_scenario(name, sinks=per_run, progress=progress, joint_update=joint_update, engine=engine))
    return results


def _fmt(x: float | None) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"


def _key(r: dict[str, Any]) -> tuple[str, str, float]:
    return (r["scenario"], r["solver"], round(r["tau"], 12))


def results_table(
    records: Sequence[dict[str, Any]], markdown: bool = False, compare: Sequence[dict[str, Any]] = ()
) -> str:
    """The measured-vs-chapter table of scenario records.

    Args:
        records: Scenario records (:meth:`ScenarioResult.record`).
        markdown: A Markdown table instead of aligned text.
        compare: Records of the same runs under another joint update: their max ‖ε‖ goes in a column
            beside (matched by scenario, model and τ). Records not under the chapter's joint update
            get a ``joint update`` column.
    """
    head = ["scenario", "model", "tau [s]", "h", "kappa", "max ||e|| [m]", "chapter", "final ||e|| [m]", "wall [s]"]
    updates = any(r.get("joint_update", "euler") != "euler" for r in records)
    if updates:
        head.insert(5, "joint update")
    other = {_key(r): r for r in compare}
    if other:
        label = next(iter(other.values())).get("joint_update", "euler")
        head.insert(head.index("chapter") + 1, f"max ||e|| {label} [m]")
    studies = any(r.get("chapter_max_error") is None and r.get("chapter_note") for r in records)
    if studies:
        head.append("note")
    rows = []
    for r in records:
        rel = {"<": "< ", "~": "≈ ", "order": "~ "}.get(r.get("chapter_relation", ""), "")
        chapter = "—" if r.get("chapter_max_error") is None else rel + _fmt(r["chapter_max_error"])
        beside = other.get(_key(r))
        rows.append(
            [
                r["scenario"],
                r["solver"],
                f"{r['tau']:g}",
                _fmt(r["h"]) if r["h"] is None or math.isnan(r["h"]) else f"{r['h']:g}",
                f"{r['kappa']:g}",
                *([r.get("joint_update", "euler")] if updates else []),
                _fmt(r["max_error"]),
                chapter,
                *([_fmt(beside["max_error"]) if beside else "—"] if other else []),
                _fmt(r["final_error"]),
                f"{r['wall_time_s']:.2f}",
                *([r.get("chapter_note", "") if r.get("chapter_max_error") is None else ""] if studies else []),
            ]
        )
    if markdown:  # a "|" inside a cell (the "||e||" of the head) is escaped, or it would split the cell

        def line(cells: Sequence[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        return "\n".join([line(head), "|" + "---|" * len(head), *(line(row) for row in rows)])
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)), *(fmt.format(*row) for row in rows)])


#: The studies that explain where a scenario's error comes from (docs/theory.md#s1): the same runs with the
#: exact pseudoinverse (what the forward-Euler joint update alone costs), with τ/10 (an O(τ) share
#: shrinks tenfold), and with position feedback κ > 0.
EXPLAIN_KAPPA = 10.0


def explain(name: str, progress: bool | None = False) -> list[ScenarioResult]:
    """Rerun a scenario's models with the settings changed to show where its error comes from.

    For every distinct τ of the scenario: ``pinv`` (exact J⁺ at every step: the share of the
    forward-Euler joint update θ_{k+1} = θ_k + τθ̇_k), each model at τ/10, and each model with
    κ = :data:`EXPLAIN_KAPPA`. These are studies, not reproductions: their records carry no chapter
    figure.
    """
    sc = get_scenario(name)
    out: list[ScenarioResult] = []
    for tau in sorted({r.tau for r in sc.runs}, reverse=True):
        spec = ScenarioRun("pinv", tau, math.nan, chapter_note="study: exact J+ every step (joint-update floor)")
        robot = load_robot(sc.robot)
        opts = RunOptions(tau=tau, duration=sc.duration, kappa=sc.kappa, progress=progress)
        out.append(ScenarioResult(sc, spec, run(robot, sc.path(robot), "pinv", q0=sc.q0, options=opts), robot))
    models = list(dict.fromkeys(r.solver for r in sc.runs))
    for solver in models:
        taus = sorted({r.tau for r in sc.runs if r.solver == solver}, reverse=True)
        for tau in taus:
            out.extend(run_scenario(name, solvers=[solver], taus=[tau], tau=tau / 10, progress=progress))
            out.extend(run_scenario(name, solvers=[solver], taus=[tau], kappa=EXPLAIN_KAPPA, progress=progress))
    return out

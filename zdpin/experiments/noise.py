"""The ZNN literature's noise experiment on robot arms: plain vs integration-enhanced ZD under noise.

Each arm (the chapter's S1 and S2 and a Panda circle) runs its ZD model twice under each noise
kind in the model's dynamics (see ``docs/theory.md#noise-and-activations``): plain, and with the
integral term h₂ (λ = h₂/τ²). With γ = h/τ and R = J X − I (m × m):

- constant noise c: plain R → c/γ in every entry (‖R‖_F → m|c|/γ); enhanced R → 0;
- linear noise a + b t: plain R grows as (a + b t)/γ; enhanced R → b/λ per entry;
- bounded uniform random noise: both stay bounded;
- harmonic noise A sin ωt: plain about A/γ per entry, enhanced about Aω/λ.

:func:`run_noise_experiment` runs it (into one Rerun recording if given), :func:`noise_table`
tabulates it, :func:`residual_figure` and :func:`tracking_figure` draw it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from zdpin.control import RunOptions, RunResult, Sink, run
from zdpin.errors import DivergenceError, SingularityError, UnknownNameError
from zdpin.experiments.kinds import CASE_NAMES, NOISES
from zdpin.paths import Circle, DesiredPath, Square
from zdpin.plots import pyplot
from zdpin.robot import Robot, load_robot
from zdpin.scenarios import SCENARIOS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "CASES",
    "NOISES",
    "NoiseCase",
    "NoiseRun",
    "noise_table",
    "residual_figure",
    "run_noise_experiment",
    "tracking_figure",
]

#: Duration [s] of every run in quick mode (tests, notebooks in CI).
QUICK_DURATION = 1.0


@dataclass(frozen=True)
class NoiseCase:
    """One arm and path of the experiment, with its ZD model and integral gain.

    Attributes:
        name: Short name (``S1``, ``S2``, ``panda``), also the runs' entity prefix.
        title: What it is, for figures and tables.
        robot: A named arm (:func:`zdpin.load_robot`).
        q0: Start configuration (None: the robot's reference).
        path: ``square`` (side ``size``, from the start as its top-right corner) or ``circle``
            (radius ``size``, in the ``xz`` plane for 3-D tasks).
        size: Side or radius [m].
        period: Time of one lap [s] (also the duration).
        tau: Sampling period τ [s].
        kappa: Position-feedback gain κ [1/s].
        solver: The ZD model.
        h: Its step size h = γτ.
        integral: h₂ = λτ² of the integration-enhanced runs.
    """

    name: str
    title: str
    robot: str
    q0: tuple[float, ...] | None
    path: str
    size: float
    period: float
    tau: float
    kappa: float
    solver: str
    h: float
    integral: float

    @property
    def gamma(self) -> float:
        """γ = h/τ [1/s]."""
        return self.h / self.tau

    @property
    def lam(self) -> float:
        """λ = h₂/τ² [1/s²] of the integral term."""
        return self.integral / self.tau**2

    def load(self) -> tuple[Robot, DesiredPath, np.ndarray]:
        """The arm, the path and q0."""
        robot = load_robot(self.robot)
        q0 = np.asarray(robot.q_reference if self.q0 is None else self.q0, dtype=float)
        start = np.asarray(robot.fk(q0))
        if self.path == "square":
            return robot, Square(start, self.size, self.period), q0
        return robot, Circle(start, self.size, self.period, plane="xy" if robot.task == "planar" else "xz"), q0


_S1, _S2 = SCENARIOS["S1"], SCENARIOS["S2"]
#: The arms of the experiment: the chapter's S1 and S2 (their settings: κ = 0, τ, h) and the Panda.
# fmt: off
CASES: dict[str, NoiseCase] = {
    "S1": NoiseCase(
        "S1", "S1: planar5, square 2.4 m, tdtzd-u", "planar5", _S1.q0, "square", _S1.side, _S1.period,
        tau=1e-3, kappa=_S1.kappa, solver="tdtzd-u", h=0.3, integral=0.05,
    ),
    "S2": NoiseCase(
        "S2", "S2: planar3, square 0.5 m, edtzd-u", "planar3", _S2.q0, "square", _S2.side, _S2.period,
        tau=1e-2, kappa=_S2.kappa, solver="edtzd-u", h=1.0, integral=0.5,
    ),
    "panda": NoiseCase(
        "panda", "Panda: circle r = 0.1 m in xz, tdtzd-u, kappa = 10", "panda", None, "circle", 0.1, 10.0,
        tau=1e-3, kappa=10.0, solver="tdtzd-u", h=0.3, integral=0.05,
    ),
}
# fmt: on
if tuple(CASES) != CASE_NAMES:  # the parser lists CASE_NAMES without importing this module
    raise RuntimeError(f"CASES {tuple(CASES)} and kinds.CASE_NAMES {CASE_NAMES} must name the same arms")


@dataclass
class NoiseRun:
    """One run of the experiment and the figures it is judged by."""

    case: NoiseCase
    noise: str  #: the key of :data:`NOISES`
    spec: str | None  #: the noise spec
    enhanced: bool  #: with the integral term
    result: RunResult

    @property
    def label(self) -> str:
        """``S1-constant-plain``: also the last part of its entity prefix."""
        return f"{self.case.name}-{self.noise}-{'enhanced' if self.enhanced else 'plain'}"

    @property
    def model(self) -> str:
        """The model as a table shows it."""
        return f"{self.case.solver} + integral h2 = {self.case.integral:g}" if self.enhanced else self.case.solver

    def residual(self) -> np.ndarray:
        """‖J X − I‖_F per step."""
        return np.asarray(self.result.residuals["right_inverse"])

    def steady_residual(self) -> float:
        """The largest ‖J X − I‖_F over the second half of the run."""
        r = self.residual()
        return float(np.max(r[r.size // 2 :])) if r.size else math.nan

    def final_residual(self) -> float:
        """‖J X − I‖_F at the last step."""
        r = self.residual()
        return float(r[-1]) if r.size else math.nan

    def predicted(self) -> float | None:
        """The theory's ‖R‖_F at the end of the run (m × the per-entry value), or None (random noise).

        Plain: |c|/γ (constant), |a + bT|/γ (linear), A/√(γ² + ω²) (harmonic amplitude); enhanced:
        0 (constant), b/λ (linear), Aω/√((λ − ω²)² + γ²ω²) (harmonic amplitude); every entry of R alike.
        """
        if self.spec is None:
            return None
        kind, _, rest = self.spec.partition(":")
        p = [float(x) for x in rest.split(",")]
        if self.result.eps.ndim != 2 or not self.result.t.size:  # a streamed run: no arrays
            return None
        m, g, lam, T = self.result.eps.shape[1], self.case.gamma, self.case.lam, float(self.result.t[-1])
        if kind == "constant":
            per_entry = 0.0 if self.enhanced else abs(p[0]) / g
        elif kind == "linear":
            per_entry = abs(p[1]) / lam if self.enhanced else abs(p[0] + p[1] * T) / g
        elif kind == "harmonic":
            w = p[1]
            per_entry = p[0] * w / math.hypot(lam - w * w, g * w) if self.enhanced else p[0] / math.hypot(g, w)
        else:
            return None
        return m * per_entry

    def record(self) -> dict[str, Any]:
        """The run's row of the table (JSON-ready)."""
        s = self.result.summary()
        predicted = self.predicted()
        return {
            "arm": self.case.name,
            "noise": self.noise,
            "spec": self.spec,
            "model": self.model,
            "enhanced": self.enhanced,
            "gamma": self.case.gamma,
            "lambda": self.case.lam if self.enhanced else None,
            "status": s["status"],
            "steady_residual": self.steady_residual(),
            "final_residual": self.final_residual(),
            "predicted_final_residual": predicted,
            "max_error": s["max_error"],
            "final_error": s["final_error"],
            "duration": self.result.settings["duration"],
        }


def run_noise_experiment(
    cases: Iterable[str | NoiseCase] = tuple(CASES),
    noises: Iterable[str] = tuple(NOISES),
    *,
    quick: bool = False,
    sinks: Callable[[NoiseRun], Sequence[Sink]] | None = None,
    progress: bool | None = None,
) -> list[NoiseRun]:
    """Run every case plain and integration-enhanced under every noise.

    Args:
        cases: Names of :data:`CASES` or cases.
        noises: Keys of :data:`NOISES`.
        quick: Runs of :data:`QUICK_DURATION` instead of one lap (tests, CI).
        sinks: Gives the sinks of each run (given the run without its result yet), e.g. a recorder.
        progress: A progress bar over the runs (``None``: only on a terminal).

    Returns:
        The runs, case by case, noise by noise, plain before enhanced.

    Raises:
        UnknownNameError: An unknown case or noise (the message lists them).
    """
    chosen = [_case(c) for c in cases]
    kinds = list(noises)
    for k in kinds:
        if k not in NOISES:
            raise UnknownNameError(f"unknown noise {k!r}; the experiment has: {', '.join(NOISES)}")
    from tqdm.auto import tqdm

    bar = tqdm(total=2 * len(chosen) * len(kinds), unit="run", disable=progress is False, leave=False)
    out: list[NoiseRun] = []
    try:
        for case in chosen:
            robot, path, q0 = case.load()
            duration = min(QUICK_DURATION, case.period) if quick else case.period
            opts = RunOptions(tau=case.tau, duration=duration, kappa=case.kappa, progress=False)
            for kind in kinds:
                for enhanced in (False, True):
                    job = NoiseRun(case, kind, NOISES[kind], enhanced, None)  # type: ignore[arg-type]
                    bar.set_description(job.label)
                    kw: dict[str, Any] = {"h": case.h, "noise": job.spec}
                    if enhanced:
                        kw["integral"] = case.integral
                    try:
                        job.result = run(
                            robot, path, case.solver, q0=q0, options=opts, sinks=sinks(job) if sinks else (), **kw
                        )
                    except (DivergenceError, SingularityError) as exc:  # its status says so; the others go on
                        job.result = exc.result  # type: ignore[union-attr]
                    out.append(job)
                    bar.update()
    finally:
        bar.close()
    return out


def _case(case: str | NoiseCase) -> NoiseCase:
    if isinstance(case, NoiseCase):
        return case
    if case not in CASES:
        raise UnknownNameError(f"unknown case {case!r}; the experiment has: {', '.join(CASES)}")
    return CASES[case]


def _fmt(x: float | None) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"


def noise_table(runs: Sequence[NoiseRun]) -> str:
    """A Markdown table: per arm and noise, plain and enhanced residuals (measured and predicted), errors."""
    head = (
        "| arm | noise | model | status | steady max ‖JX−I‖_F | final ‖JX−I‖_F | "
        "predicted (final; harmonic: amplitude) | max ‖ε‖ [m] | final ‖ε‖ [m] |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in runs:
        d = r.record()
        lines.append(
            f"| {d['arm']} | {d['spec'] or 'none'} | {d['model']} | {d['status']} | {_fmt(d['steady_residual'])} | "
            f"{_fmt(d['final_residual'])} | {_fmt(d['predicted_final_residual'])} | {_fmt(d['max_error'])} | "
            f"{_fmt(d['final_error'])} |"
        )
    return "\n".join(lines)


def _grid(runs: Sequence[NoiseRun], case: str, title: str, draw: Callable[[Any, NoiseRun], None]) -> Figure:
    """One log panel per noise of ``case`` (plain and enhanced), and one of the noise applied."""
    plt = pyplot()
    mine = [r for r in runs if r.case.name == case]
    kinds = list(dict.fromkeys(r.noise for r in mine))
    panels = len(kinds) + 1
    cols = min(3, panels)
    rows = math.ceil(panels / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.4 * rows), constrained_layout=True, squeeze=False)
    flat = list(axes.flat)
    for ax, kind in zip(flat, kinds, strict=False):
        for r in (r for r in mine if r.noise == kind):
            draw(ax, r)
        values = np.concatenate([np.ravel(line.get_ydata()) for line in ax.get_lines()] or [np.ones(1)])
        values = values[np.isfinite(values) & (values > 1e-16)]
        if values.size:  # the first samples (an exact start) would squash the axis
            ax.set_ylim(bottom=0.3 * float(np.percentile(values, 0.5)))
        ax.set_title(NOISES.get(kind) or "no noise", fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    ax = flat[len(kinds)]
    for r in mine:  # the recorded series: what the solver actually applied
        if not r.enhanced and r.spec is not None and r.result.noise.size:
            ax.plot(r.result.t, r.result.noise[:, 0], lw=0.8, label=r.spec)
    ax.set(xlabel="t [s]", ylabel="N_k[0, 0]", title="noise applied (recorded series, plain runs)")
    ax.title.set_fontsize(10)
    ax.grid(alpha=0.3)
    if ax.get_lines():
        ax.legend(fontsize=7)
    for ax in flat[panels:]:
        ax.axis("off")
    fig.suptitle(title)
    return fig


def _style(r: NoiseRun) -> dict[str, Any]:
    return {"color": "tab:red" if not r.enhanced else "tab:blue", "lw": 1.1}


def residual_figure(runs: Sequence[NoiseRun], case: str) -> Figure:
    """‖J X − I‖_F(t) of ``case`` under each noise, plain vs enhanced, with the predicted level (dashed)."""

    def draw(ax: Any, r: NoiseRun) -> None:
        res = r.residual()
        ax.semilogy(r.result.t, np.maximum(res, 1e-17), label=f"{'enhanced' if r.enhanced else 'plain'}", **_style(r))
        p = r.predicted()
        if p:
            ax.axhline(p, ls="--", color=_style(r)["color"], lw=0.8, label=f"predicted {p:.2g}")
        ax.set(xlabel="t [s]", ylabel="‖J X − I‖_F")

    title = f"{CASES[case].title if case in CASES else case}: residual under noise in the model's dynamics"
    return _grid(runs, case, title, draw)


def tracking_figure(runs: Sequence[NoiseRun], case: str) -> Figure:
    """‖ε‖(t) of ``case`` under each noise, plain vs enhanced."""

    def draw(ax: Any, r: NoiseRun) -> None:
        err = np.maximum(r.result.error_norm, 1e-17)
        label = f"{'enhanced' if r.enhanced else 'plain'}: max {r.result.max_error:.2e} m"
        ax.semilogy(r.result.t, err, label=label, **_style(r))
        ax.set(xlabel="t [s]", ylabel="‖ε‖ [m]")

    title = f"{CASES[case].title if case in CASES else case}: tracking error under noise"
    return _grid(runs, case, title, draw)

"""Convergence of each activation function from a large initial error (X_0 far from J_0⁺).

The arm stands still (J fixed: the planar five-link arm at the chapter's S1 start by default) and the
model starts from X_0 = J⁺(I + e₀P), so that the right-inverse residual R_0 = J X_0 − I = e₀P. At
equal γ = h/τ each activation φ then drives R to 0 at its own pace (see
``docs/theory.md#noise-and-activations``): :func:`activation_convergence` measures the time to
max|R| < ``tol``; :func:`settling_times` the sign-bi-power's as e₀ grows (fixed-time: bounded).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from zdpin.errors import ZdpinWarning
from zdpin.solvers import make_solver

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "ACTIVATIONS",
    "Convergence",
    "activation_convergence",
    "convergence_figure",
    "convergence_table",
    "s1_jacobian",
    "settling_times",
]

#: The activations compared, with the literature's usual parameters.
ACTIVATIONS: tuple[str, ...] = (
    "linear",
    "power:3",
    "sigmoid:4",
    "power-sigmoid:3,4",
    "sinh:1",
    "sign-bi-power:0.5",
)

#: The direction of the initial error R_0 = e₀P (m = 2).
P_DEFAULT = np.array([[1.0, 0.5], [-0.3, 0.8]])
#: Above this max|R| a run counts as diverged.
DIVERGED = 1e6


def s1_jacobian() -> np.ndarray:
    """J of the planar five-link arm at the chapter's S1 start (2 × 5)."""
    from zdpin.robot import load_robot
    from zdpin.scenarios import SCENARIOS

    robot = load_robot("planar5")
    return np.asarray(robot.kinematics(np.array(SCENARIOS["S1"].q0))[1], dtype=float)


@dataclass
class Convergence:
    """One model started from R_0 = e₀P with one activation.

    Attributes:
        activation: The activation spec.
        e0: The initial error scale e₀.
        t: Times [s] of the samples.
        residual: max|J X − I| at each sample.
        tol: The residual it must reach.
        time_to_tol: First time [s] with max|R| < tol (NaN when never).
        status: ``converged``, ``not reached`` (within the duration) or ``diverged``.
        warning: What the solver warned about (e.g. φ'(0) = 0 or ∞), else "".
    """

    activation: str
    e0: float
    t: np.ndarray
    residual: np.ndarray
    tol: float
    time_to_tol: float
    status: str
    warning: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        """The time to tol, or why there is none."""
        if self.status == "converged":
            return f"{self.time_to_tol:.3f}"
        if self.status == "diverged":
            return "diverges"
        return f"not in {self.t[-1]:g} s ({self.residual[-1]:.2g} left)"


def activation_convergence(
    activations: Iterable[str] = ACTIVATIONS,
    e0: float | Sequence[float] = 10.0,
    *,
    gamma: float = 10.0,
    tau: float = 1e-4,
    duration: float = 4.0,
    solver: str = "edtzd-u",
    J: np.ndarray | None = None,
    P: np.ndarray | None = None,
    tol: float = 1e-6,
) -> list[Convergence]:
    """Each activation at equal γ from R_0 = e₀P, J fixed; the time to max|R| < ``tol``.

    Args:
        activations: Activation specs (``"power:3"`` …).
        e0: Initial error scale(s).
        gamma: γ [1/s]; h = γτ.
        tau: τ [s].
        duration: How long each run may take [s].
        solver: A ZD model that takes an activation (``edtzd-u``: the chapter's Euler rule, for which
            R follows Ṙ = −γ(I + R)φ(R); ``zd-mp-u``: E = XJJᵀ − Jᵀ follows Ė = −γφ(E) exactly).
        J: The fixed Jacobian (m × n; default :func:`s1_jacobian`).
        P: Direction of the initial error (m × m; default :data:`P_DEFAULT` for m = 2, else I).
        tol: The residual to reach.

    Returns:
        One :class:`Convergence` per activation and e₀ (activation-major).
    """
    J = s1_jacobian() if J is None else np.asarray(J, dtype=float)
    m = J.shape[0]
    P = (P_DEFAULT if m == 2 else np.eye(m)) if P is None else np.asarray(P, dtype=float)
    Jp = np.linalg.pinv(J)
    steps = max(1, round(duration / tau))
    every = max(1, steps // 4000)  # keep about 4000 samples per run
    out = []
    for act in activations:
        for e in np.atleast_1d(np.asarray(e0, dtype=float)):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ZdpinWarning)
                model = make_solver(solver, tau=tau, h=gamma * tau, activation=act)
            model.reset(J, X0=Jp @ (np.eye(m) + float(e) * P))
            out.append(_converge(model, J, act, float(e), steps, every, tau, tol, caught))
    return out


def _converge(
    model: Any, J: np.ndarray, act: str, e0: float, steps: int, every: int, tau: float, tol: float, caught: Any
) -> Convergence:
    eye = np.eye(J.shape[0])
    jdot = np.zeros_like(J) if model.needs_jdot else None
    ts, rs = [], []
    hit, status = math.nan, "not reached"
    r = float(np.max(np.abs(J @ model.X - eye)))
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is caught below, not warned about
        for k in range(steps + 1):
            if k % every == 0 or r < tol:
                ts.append(k * tau)
                rs.append(r)
            if r < tol:
                hit, status = k * tau, "converged"
                break
            if not (r < DIVERGED):
                status = "diverged"
                break
            model.step(J, jdot)
            r = float(np.max(np.abs(J @ model.X - eye)))
    message = "; ".join(str(w.message) for w in caught if issubclass(w.category, ZdpinWarning))
    return Convergence(act, e0, np.array(ts), np.array(rs), tol, hit, status, message)


def settling_times(
    e0s: Sequence[float] = (1.0, 10.0, 100.0, 1e3),
    *,
    activation: str = "sign-bi-power:0.5",
    gamma: float = 10.0,
    tau: float = 1e-4,
    duration: float = 2.0,
    solver: str = "zd-mp-u",
    tol: float = 1e-6,
    J: np.ndarray | None = None,
) -> list[Convergence]:
    """The settling time of one activation as the initial error grows (fixed-time: it stays bounded).

    For r = 1/2 the continuous sign-bi-power design settles within about 4.84/γ whatever e₀.
    """
    return activation_convergence(
        [activation], list(e0s), gamma=gamma, tau=tau, duration=duration, solver=solver, J=J, tol=tol
    )


def convergence_table(runs: Sequence[Convergence]) -> str:
    """A Markdown table: time [s] to max|R| < tol, one row per activation, one column per e₀."""
    e0s = list(dict.fromkeys(r.e0 for r in runs))
    acts = list(dict.fromkeys(r.activation for r in runs))
    by = {(r.activation, r.e0): r for r in runs}
    lines = ["| activation | " + " | ".join(f"e0 = {e:g}" for e in e0s) + " |", "|---|" + "---|" * len(e0s)]
    for a in acts:
        lines.append(f"| {a} | " + " | ".join(by[a, e].describe() if (a, e) in by else "" for e in e0s) + " |")
    return "\n".join(lines)


def convergence_figure(runs: Sequence[Convergence], title: str = "") -> Figure:
    """max|J X − I|(t) of each run on a log axis, the tolerance dashed."""
    from zdpin.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    for r in runs:
        label = f"{r.activation}, e0 = {r.e0:g}: {r.describe()}" + (" s" if r.status == "converged" else "")
        ax.semilogy(r.t, np.clip(r.residual, 1e-17, DIVERGED), lw=1.2, label=label)
    if runs:
        ax.axhline(runs[0].tol, ls="--", color="k", lw=0.8)
    ax.set(xlabel="t [s]", ylabel="max |J X − I|", title=title or "convergence from a large initial error")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig

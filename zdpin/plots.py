"""Matplotlib figures in the style of the chapter's Figs. 1.3–1.6.

Imported only where figures are drawn (matplotlib is a heavy import); uses the Agg backend
unless a backend is already chosen (e.g. in a notebook).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from zdpin.control import RunResult
from zdpin.robot import Robot

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def pyplot() -> Any:
    """``matplotlib.pyplot``, on the Agg backend unless the process chose one before."""
    import matplotlib

    if "matplotlib.pyplot" not in __import__("sys").modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def joint_figure(result: RunResult, title: str = "", robot: Robot | None = None) -> Figure:
    """Joint angles θ(t) and joint velocities θ̇(t) (chapter Fig. 1.3), one curve per joint.

    In joint terms: a continuous joint is drawn as one angle, never as Pinocchio's (cos, sin). With
    ``robot`` (or a run whose settings name its joints) the curves are labelled with the joint names;
    otherwise θ1, θ2, … as in the chapter.
    """
    from zdpin.io import timeseries

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    cols = timeseries(result, robot)
    names = robot.joint_names if robot is not None else result.settings.get("joint_names")
    if names and f"q_{_safe(names)[0]}" in cols:
        safe = _safe(names)
        angles = np.column_stack([cols[f"q_{n}"] for n in safe])
        speeds = np.column_stack([cols[f"qdot_{n}"] for n in safe])
        labels = [(str(n), str(n)) for n in names]
    else:  # q and θ̇ as the run holds them (an arm without continuous joints: the same values)
        angles, speeds = result.q, result.qdot
        labels = [(f"θ{j + 1}", f"θ̇{j + 1}") for j in range(result.qdot.shape[1])]
    for j, (angle_label, speed_label) in enumerate(labels):
        ax1.plot(result.t, angles[:, j], label=angle_label)
        ax2.plot(result.t, speeds[:, j], label=speed_label)
    ax1.set(xlabel="t [s]", ylabel="joint angle [rad]", title="joint angles")
    ax2.set(xlabel="t [s]", ylabel="joint velocity [rad/s]", title="joint velocities")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(ncol=2, fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def _safe(names: Sequence[str]) -> list[str]:
    from zdpin.io import joint_column_names

    return joint_column_names(names)


def _chain_points(robot: Robot, q: np.ndarray) -> np.ndarray:
    """World positions of every joint of the chain and of the task frame (x, y, z)."""
    import pinocchio as pin

    pin.framesForwardKinematics(robot.model, robot.data, q)
    pts = [robot.data.oMi[j].translation.copy() for j in range(1, robot.model.njoints)]
    pts.append(robot.data.oMf[robot.frame_id].translation.copy())
    return np.vstack([np.zeros(3), *pts])


def motion_figure(result: RunResult, robot: Robot, frames: int = 40, title: str = "") -> Figure:
    """The arm's motion drawn over the desired and actual paths, and ‖ε‖(t) (chapter Fig. 1.4)."""
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    idx = np.linspace(0, result.q.shape[0] - 1, frames).astype(int)
    for k in idx:
        p = _chain_points(robot, result.q[k])
        ax1.plot(p[:, 0], p[:, 1], color="0.6", lw=0.7)
    ax1.plot(result.r_d[:, 0], result.r_d[:, 1], "r--", lw=1.5, label="desired path")
    ax1.plot(result.f[:, 0], result.f[:, 1], "b-", lw=1.0, label="actual trajectory")
    ax1.set(xlabel="x [m]", ylabel="y [m]", title="motion trajectories", aspect="equal")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    error_axes(ax2, [(result.settings["solver"], result)])
    if title:
        fig.suptitle(title)
    return fig


def error_axes(ax: Any, runs: Sequence[tuple[str, RunResult]]) -> None:
    """‖ε‖(t) of several runs on a log axis."""
    styles = ["-", "--", ":", "-."]  # runs that coincide stay visible
    for i, (label, res) in enumerate(runs):
        err = np.where(res.error_norm > 0, res.error_norm, np.nan)
        ax.semilogy(
            res.t, err, styles[i % len(styles)], lw=1.2, label=f"{label}: max {np.nanmax(res.error_norm):.2e} m"
        )
    ax.set(xlabel="t [s]", ylabel="‖ε‖ [m]", title="position error")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)


def error_figure(runs: Sequence[tuple[str, RunResult]], title: str = "") -> Figure:
    """‖ε‖(t) of several runs on one log axis (chapter Figs. 1.5 and 1.6)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    error_axes(ax, runs)
    if title:
        ax.set_title(title)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Save a figure as PNG and close it."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    pyplot().close(fig)
    return out

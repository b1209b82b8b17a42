"""What a compiled run reports besides the kernels' numbers: events, settings, the empty result."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from zdpin.control import Event, RunOptions, RunResult
from zdpin.errors import ZdpinWarning
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver


class EventTracker:
    """The run's events from block to block: near-singularity, velocity scaling, joint limits.

    Args:
        robot: The arm (its limits and coordinate names).
        threshold: The σ_min threshold of the singularity events.
        policy: The singularity policy (for the warning's text).
    """

    def __init__(self, robot: Robot, threshold: float, policy: str) -> None:
        self.threshold, self.policy = threshold, policy
        self.lower, self.upper = robot.lower, robot.upper
        self.names = coordinate_names(robot)
        self.outside = np.zeros(robot.nq, dtype=bool)
        self.worst = np.zeros(robot.nq)
        self.count = np.zeros(robot.nq, dtype=int)
        self.singular = self.scaling = self.warned_limits = False
        self.events: list[Event] = []

    def block(self, k0: int, t: np.ndarray, Q: np.ndarray, sig: np.ndarray, scale: np.ndarray) -> list[Event]:
        """The events of one block (k0: its first step), added to :attr:`events` and returned."""
        events: list[Event] = []
        thr = self.threshold
        below = sig < thr
        for i in transitions(self.singular, below):
            entering = bool(below[i])
            kind = "singular-enter" if entering else "singular-exit"
            events.append(
                Event(k0 + i, float(t[i]), kind, f"sigma_min(J) = {sig[i]:.3g} {'<' if entering else '>='} {thr:g}")
            )
        self.singular = bool(below[-1])
        scaled = scale < 1.0
        for i in transitions(self.scaling, scaled):
            kind = "velocity-scaled" if scaled[i] else "velocity-unscaled"
            events.append(Event(k0 + i, float(t[i]), kind, f"joint velocity command scaled by {scale[i]:.3g}"))
        self.scaling = bool(scaled[-1])
        excess = np.maximum(self.lower - Q, 0.0) + np.maximum(Q - self.upper, 0.0)
        out = excess > 0
        if np.any(out) or np.any(self.outside):
            names = self.names
            self.count += np.count_nonzero(out, axis=0)
            self.worst = np.maximum(self.worst, excess.max(axis=0))
            for j in np.flatnonzero(np.any(out, axis=0) | self.outside):
                for i in transitions(bool(self.outside[j]), out[:, j]):
                    kind = "limit-exit" if out[i, j] else "limit-enter"
                    verb = "left" if out[i, j] else "returned within"
                    events.append(Event(k0 + i, float(t[i]), kind, f"joint {names[j]} {verb} its limits"))
                    if out[i, j] and not self.warned_limits:
                        self.warned_limits = True
                        warnings.warn(
                            f"joint {names[j]} left its URDF limits [{self.lower[j]:.4g}, {self.upper[j]:.4g}] "
                            f"at t = {t[i]:g} s",
                            ZdpinWarning,
                            stacklevel=5,
                        )
            self.outside = out[-1].copy()
        entered = [e for e in events if e.kind == "singular-enter"]
        if entered and not any(e.kind == "singular-enter" for e in self.events):
            warnings.warn(
                f"near singularity: sigma_min(J) fell below {thr:g} at t = {entered[0].t:g} s ({self.policy})",
                ZdpinWarning,
                stacklevel=5,
            )
        self.events.extend(events)
        return events

    def limit_violations(self) -> dict[str, dict[str, float]]:
        """Per coordinate that left its limits: steps outside and the worst excess."""
        return {
            self.names[j]: {"count": int(self.count[j]), "worst_excess": float(self.worst[j])}
            for j in np.flatnonzero(self.count)
        }


def transitions(previous: bool, flags: np.ndarray) -> np.ndarray:
    """Indices where a boolean series changes value, given its value before the series."""
    padded = np.concatenate([[previous], flags])
    return np.flatnonzero(padded[1:] != padded[:-1])


def coordinate_names(robot: Robot) -> list[str]:
    """One name per coordinate of q (a continuous joint's two as ``name[0]``, ``name[1]``)."""
    names = [""] * robot.nq
    for j in range(1, robot.model.njoints):
        joint = robot.model.joints[j]
        for c in range(joint.nq):
            names[joint.idx_q + c] = robot.model.names[j] + (f"[{c}]" if joint.nq > 1 else "")
    return names


def settings_of(robot: Robot, path: DesiredPath, solver: Solver, opts: RunOptions, q0: np.ndarray) -> dict[str, Any]:
    """The run's settings record: :func:`zdpin.control.loop.run_settings`, plus ``engine``."""
    from zdpin.control.loop import run_settings

    return {**run_settings(robot, path, solver, opts, q0), "engine": "numba"}


def empty_result(settings: dict[str, Any], n: int, robot: Robot, names: tuple[str, ...]) -> RunResult:
    """A result with n rows of NaN (scale 1, damped False, null-space norm 0) to fill block by block."""
    nq, nv, m = robot.nq, robot.nv, robot.m

    def z(*shape: int) -> np.ndarray:
        return np.full(shape, np.nan)

    return RunResult(
        settings=settings,
        t=z(n),
        q=z(n, nq),
        qdot=z(n, nv),
        f=z(n, m),
        r_d=z(n, m),
        rdot_d=z(n, m),
        eps=z(n, m),
        error_norm=z(n),
        residuals={k: z(n) for k in names},
        sigma_min=z(n),
        manipulability=z(n),
        scale=np.ones(n),
        damped=np.zeros(n, dtype=bool),
        nullspace_norm=np.zeros(n),
    )

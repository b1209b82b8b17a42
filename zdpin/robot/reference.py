"""A reference configuration that works: one where J has full rank with margin.

Where no known entry names a start, :func:`choose_reference` tries, in order:

0. an SRDF state beside a plain URDF, if it passes the test below;
1. the zero configuration (every joint angle 0), if it lies inside the limits and
   σ_min(J) ≥ :data:`MARGIN` · σ_max(J) there;
2. the middle of the joint limits (0 for joints without limits), under the same test;
3. a deterministic search: the best-conditioned (largest σ_min/σ_max) of :data:`SAMPLES` seeded samples
   in the inner 60 % of every joint's range (±π/2 around the middle where a joint has none).

The choice and σ_min(J) there are reported (``Robot.reference_source``, ``zdpin inspect``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from zdpin.robot.model import Robot

MARGIN = 0.2  # σ_min/σ_max at least this (a condition number of at most 5)
SAMPLES = 512
SEED = 0


def _ratio(robot: Robot, angles: np.ndarray) -> tuple[float, float]:
    s = np.linalg.svd(robot.jacobian(robot.q_from_angles(angles)), compute_uv=False)
    smin = float(s[-1]) if s.size >= robot.m else 0.0
    return smin, smin / float(s[0]) if s[0] > 0 else 0.0


def _inside(robot: Robot, angles: np.ndarray) -> bool:
    lo, hi = robot.angle_limits()
    return bool(np.all(angles >= lo - 1e-12) and np.all(angles <= hi + 1e-12))


def choose_reference(robot: Robot, first: tuple[str, np.ndarray] | None = None) -> tuple[np.ndarray, str, float]:
    """The reference configuration (nq), how it was chosen, and σ_min(J) there (module docstring).

    Args:
        robot: The robot (its task frame and task kind decide J).
        first: ``(label, q)`` to try before the zero configuration, under the same test (an SRDF state
            of a plain URDF).
    """
    lo, hi = robot.angle_limits()
    bounded = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(bounded, 0.5 * (np.where(bounded, lo, 0) + np.where(bounded, hi, 0)), 0.0)
    tried: list[str] = []
    candidates = [("zero configuration", np.zeros(robot.nv)), ("middle of the joint limits", mid)]
    if first is not None:
        candidates.insert(0, (first[0], robot.angles(robot.check_q(first[1]))))
    for label, angles in candidates:
        if not _inside(robot, angles):
            tried.append(f"{label}: outside the limits")
            continue
        smin, ratio = _ratio(robot, angles)
        if ratio >= MARGIN:
            note = f"; {', '.join(tried)}" if tried else ""
            return robot.q_from_angles(angles), f"{label} (σ_min(J) = {smin:.3g}{note})", smin
        tried.append(f"{label}: σ_min(J) = {smin:.2g}, σ_min/σ_max = {ratio:.2g} < {MARGIN}")
    half = np.where(bounded, 0.5 * (np.where(bounded, hi, 0) - np.where(bounded, lo, 0)), np.pi / 2 / 0.6)
    rng = np.random.default_rng(SEED)
    best, best_ratio, best_smin = mid, -1.0, 0.0
    for _ in range(SAMPLES):
        angles = mid + 0.6 * half * rng.uniform(-1.0, 1.0, robot.nv)
        smin, ratio = _ratio(robot, angles)
        if ratio > best_ratio:
            best, best_ratio, best_smin = angles, ratio, smin
    how = (
        f"search: the best-conditioned of {SAMPLES} seeded samples (σ_min(J) = {best_smin:.3g}, "
        f"σ_min/σ_max = {best_ratio:.2g}; {', '.join(tried)})"
    )
    return robot.q_from_angles(best), how, best_smin

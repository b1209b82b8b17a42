"""Item 11: the ZeaD models' residual orders on a smooth J(t), measured with the library's solvers."""

from __future__ import annotations

import numpy as np

from zdpin_bench.harness import Bench
from zdpin_bench.table import Row

NUMBER = 11
TITLE = "ZeaD models: log-log slope of the steady-state ‖J X − I‖ against τ on a smooth 2×5 J(t)."

#: Expected residual order of each family member (docs/theory.md#zead).
ORDERS = {"zead4": 3, "zead5": 4, "zead6": 4, "zead7": 5}
TAUS = (1e-2, 5e-3, 2.5e-3)


def _names() -> list[str]:
    from zdpin.solvers import solver_names

    return [n for n in solver_names() if n.split("-")[0] in ORDERS]


def available() -> str | None:
    """Needs the zead* models (issue 15)."""
    return None if _names() else "no zead* solver registered in this installation"


def max_residual(name: str, tau: float, duration: float = 8.0, settle: float = 4.0) -> float:
    """Max ‖J_k X_k − I‖_F after ``settle`` s on J(t) = A + B sin 4t + C cos 4t (J̇ exact), default h."""
    from zdpin.solvers import make_solver

    rng = np.random.default_rng(7)
    A, B, C = (rng.standard_normal((2, 5)) for _ in range(3))
    A *= 2.0
    B *= 0.3
    C *= 0.3
    solver = make_solver(name, tau=tau)
    t = np.arange(round(duration / tau)) * tau
    s, c = np.sin(4 * t), np.cos(4 * t)
    solver.reset(A + C)
    eye = np.eye(2)
    worst = 0.0
    for k in range(t.size):
        J = A + B * s[k] + C * c[k]
        X = solver.estimate(J)
        if t[k] >= settle:
            worst = max(worst, float(np.linalg.norm(J @ X - eye)))
        solver.step(J, 4 * (B * c[k] - C * s[k]) if solver.needs_jdot else None)
    return worst


def run(bench: Bench, quick: bool) -> list[Row]:
    """One row per ZeaD model: the fitted slope over τ = 1e-2 … 2.5e-3 against its order (± 0.4)."""
    rows = []
    taus = TAUS[:2] if quick else TAUS
    for name in _names():
        res = [max_residual(name, tau) for tau in taus]  # 4 s of start-up transient left out
        slope = float(np.polyfit(np.log(taus), np.log(res), 1)[0])
        order = ORDERS[name.split("-")[0]]
        rows.append(
            Row(
                "11 ZeaD",
                f"{name}: slope of max ‖JX − I‖ over τ = {', '.join(f'{t:g}' for t in taus)}",
                slope,
                float(order),
                "",
                None,
                f"{order} ± 0.4",
                abs(slope - order) <= 0.4,
                raw={"residuals": res, "taus": list(taus)},
            )
        )
    return rows

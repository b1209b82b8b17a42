"""Item 12: the Panda circle with the second-order update and displacement feed-forward vs a look-ahead Pink."""

from __future__ import annotations

from zdpin_bench import cases
from zdpin_bench.cases import Loop
from zdpin_bench.harness import Bench
from zdpin_bench.table import Row, ratio_row

NUMBER = 12
TITLE = "Panda circle κ=10, second-order update + displacement feed-forward, every model vs Pink given r_d(t_k+1)."

#: The models and step sizes compared (those registered here), h stated in the rows.
MODELS = (("pinv", None), ("edtzd-k", 1.0), ("edtzd-u", 1.0), ("tdtzd-k", 0.3), ("tdtzd-u", 0.3), ("zead4-u", 0.3))


def available() -> str | None:
    """Needs Pink and ``RunOptions(joint_update=..., feedforward=...)`` (issue 15)."""
    from zdpin.control import RunOptions

    fields = getattr(RunOptions, "__dataclass_fields__", {})
    if not {"joint_update", "feedforward"} <= set(fields):
        return "RunOptions has no joint_update/feedforward in this installation"
    return cases.have_pink()


def run(bench: Bench, quick: bool) -> list[Row]:
    """Every model's max error against Pink's look-ahead error; the best model's time per step against Pink's."""
    from zdpin.solvers import solver_names

    duration, repeats = (2.0, 2) if quick else (10.0, 5)
    steps = round(duration / cases.TAU)
    robot, path = cases.panda_circle()
    q0 = robot.q_reference
    names = set(solver_names())
    fns: dict[str, Loop] = {
        f"{name} h={h:g}" if h else name: cases.zdpin_run(
            bench,
            robot,
            path,
            q0,
            duration,
            10.0,
            solver=name,
            h=h or 0.3,
            joint_update="second-order",
            feedforward="displacement",
        )
        for name, h in MODELS
        if name in names
    }
    pink = cases.pink_loop(bench, robot, path, steps, lookahead=True)
    times = bench.interleaved({**fns, "pink+1": pink}, repeats)
    pk_err = pink.max_error  # type: ignore[attr-defined]
    errors = {k: f.last.max_error for k, f in fns.items()}  # type: ignore[attr-defined]
    case = f"Panda circle {steps} steps, second-order + displacement"
    rows = [
        Row(
            "12 look-ahead",
            f"{case}: max error {k} vs Pink r_d(t_k+1)",
            e,
            pk_err,
            "m",
            e / pk_err,
            "≤ Pink's",
            e <= pk_err,
        )
        for k, e in errors.items()
    ]
    zd = [k for k in errors if not k.startswith("pinv")]
    best = min(zd, key=errors.__getitem__)
    label = f"{case}: time per step, best ZD model ({best}) vs Pink r_d(t_k+1)"
    rows.append(ratio_row("12 look-ahead", label, times[best], times["pink+1"], "≤ 0.15× Pink", 0.15))
    return rows

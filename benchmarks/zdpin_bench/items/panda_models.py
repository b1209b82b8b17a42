"""Item 14: every model on the Panda circle (second-order update, displacement feed-forward) vs a look-ahead Pink.

Beside each model's max error: when it occurs and the max after the first second. Then the rows that
say why the Taylor rules lag the Euler rule with J̇ known: their start (two Newton steps, which carry
no J̇, against the same formula started by Euler steps), the J̇ difference of the ``-u`` models (which
starts from J₋₁ = J₀), h, and κ.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from zdpin_bench import cases
from zdpin_bench.cases import Loop
from zdpin_bench.harness import Bench, no_gc
from zdpin_bench.table import Row, ratio_row

NUMBER = 14
TITLE = "Panda circle κ=10, second-order + displacement: every model vs Pink given r_d(t_k+1); why Taylor lags."

KAPPA = 10.0
#: (model, h) in the table; None: the model's default h (zead5 0.14, zead7 0.067) or no gain.
MODELS: tuple[tuple[str, float | None], ...] = (
    ("pinv", None),
    ("newton", None),
    ("edtzd-k", 0.3),
    ("edtzd-k", 1.0),
    ("edtzd-u", 0.3),
    ("edtzd-u", 1.0),
    ("tdtzd-k", 0.3),
    ("tdtzd-u", 0.3),
    ("tdtzd-k", 0.9),
    ("tdtzd-u", 0.9),
    ("zead4-k", 0.3),
    ("zead4-u", 0.3),
    ("zead4-k", 1.0),
    ("zead4-u", 1.0),
    ("zead5-k", None),
    ("zead5-u", None),
    ("zead6-k", 0.3),
    ("zead6-u", 0.3),
    ("zead7-k", None),
    ("zead7-u", None),
)


def available() -> str | None:
    """Needs Pink, ``RunOptions(joint_update=..., feedforward=...)`` and the ZeaD models (issue 15)."""
    from zdpin.control import RunOptions
    from zdpin.solvers import solver_names

    if not {"joint_update", "feedforward"} <= set(getattr(RunOptions, "__dataclass_fields__", {})):
        return "RunOptions has no joint_update/feedforward in this installation"
    if "zead4-k" not in solver_names():
        return "no ZeaD models in this installation"
    return cases.have_pink()


def _label(name: str, h: float | None) -> str:
    return name if h is None else f"{name} h={h:g}"


def _solver(name: str, h: float | None) -> Any:
    from zdpin.solvers import make_solver

    return make_solver(name, tau=cases.TAU, **({} if h is None else {"h": h}))


def _taylor(jdot: str, start: str) -> Any:
    """The chapter's Taylor formula (a = 1/2 of the 4-instant family) on the ZeaD engine, h = 0.3."""
    from zdpin.solvers.formulas import TAYLOR
    from zdpin.solvers.zead import ZeaDKnown, ZeaDUnknown

    if jdot == "known":
        return ZeaDKnown(tau=cases.TAU, h=0.3, coefficients=TAYLOR, start=start)
    return ZeaDUnknown(tau=cases.TAU, h=0.3, coefficients=TAYLOR, start=start, difference_order=3)


def _centred_jdot_errors(path: Any, duration: float) -> tuple[float, float, float]:
    """The Taylor formula, J̇ known, Euler start, given J̇ at the mean of this tick's and the last tick's command.

    A study, on its own robot: the model's J̇ (the second ``jacobian_dot`` call of a tick; the first
    is the second-order correction's, left as it is) is taken along ½(θ̇_k + θ̇_{k−1}), close to the
    derivative of the sampled J_k, instead of along θ̇_k, the one-sided derivative of the step.
    """
    robot, _ = cases.panda_circle()
    along = robot.jacobian_dot
    calls = {"n": 0, "last": None}

    def jacobian_dot(q: Any, v: Any) -> Any:
        calls["n"] += 1
        if calls["n"] % 2:
            return along(q, v)
        last, calls["last"] = calls["last"], v.copy()
        return along(q, v if last is None else 0.5 * (v + last))

    robot.jacobian_dot = jacobian_dot
    return _errors(robot, path, _taylor("known", "euler"), duration)


def _errors(robot: Any, path: Any, solver: Any, duration: float, kappa: float = KAPPA) -> tuple[float, float, float]:
    """Max ‖ε‖ [m], its time [s] and the max ‖ε‖ after t = 1 s [m] of one run."""
    from zdpin.control import run

    opts = cases.options(duration, kappa, solver, joint_update="second-order", feedforward="displacement")
    res = run(robot, path, solver, q0=robot.q_reference, options=opts)
    assert res.status == "ok", res.error
    late = float(res.error_norm[res.t > 1.0].max())
    return res.max_error, res.max_error_t, late


def _compiled_run(bench: Bench, robot: Any, path: Any, duration: float, solver: str, h: float | None) -> Loop | None:
    """The same run on the numba engine (``RunOptions(engine="numba")``), compiled before it is timed.

    None where this zdpin has no kernels (or numba is missing).
    """
    from zdpin import kernels
    from zdpin.control import run

    if not kernels.available():
        return None
    opts = cases.options(duration, KAPPA, joint_update="second-order", feedforward="displacement", engine="numba")
    kw: dict[str, Any] = {} if h is None else {"h": h}
    run(robot, path, solver, q0=robot.q_reference, options=dataclasses.replace(opts, duration=0.01), **kw)
    now = bench.now

    def go() -> float:
        with no_gc():
            t0 = now()
            res = run(robot, path, solver, q0=robot.q_reference, options=opts, **kw)
            elapsed = now() - t0
        assert res.status == "ok", res.error
        go.last = res  # type: ignore[attr-defined]
        return elapsed / res.steps_done

    return go


def run(bench: Bench, quick: bool) -> list[Row]:
    """Each model's error against Pink's (look-ahead), the Taylor-lag studies, the best model's step time vs Pink's."""
    duration, repeats = (2.0, 2) if quick else (10.0, 5)
    steps = round(duration / cases.TAU)
    robot, path = cases.panda_circle()
    case = f"Panda circle {steps} steps"
    found = {_label(n, h): _errors(robot, path, _solver(n, h), duration) for n, h in MODELS}
    best = min((k for k in found if not k.startswith("pinv")), key=lambda k: found[k][0])
    name, _, h = best.partition(" h=")
    fns = {
        best: cases.zdpin_run(
            bench,
            robot,
            path,
            robot.q_reference,
            duration,
            KAPPA,
            solver=name,
            h=float(h or 0.3),
            joint_update="second-order",
            feedforward="displacement",
        ),
        "pink+1": cases.pink_loop(bench, robot, path, steps, lookahead=True),
    }
    compiled = _compiled_run(bench, robot, path, duration, name, float(h) if h else None)
    if compiled is not None:
        fns["compiled"] = compiled
    times = bench.interleaved(fns, repeats)
    pink = fns["pink+1"].max_error  # type: ignore[attr-defined]
    rows = [
        Row(
            "14 models",
            f"{case}: max error {k} (at t = {t:.3f} s; after 1 s {late:.2e} m) vs Pink r_d(t_k+1)",
            e,
            pink,
            "m",
            e / pink,
            "≤ Pink's",
            e <= pink,
        )
        for k, (e, t, late) in found.items()
    ]

    def study(what: str, a: float, b: float) -> Row:
        return Row("14 why Taylor lags", f"{case}: {what}", a, b, "m", a / b)

    newton_k, euler_k = (_errors(robot, path, _taylor("known", s), duration) for s in ("newton", "euler"))
    euler_u = _errors(robot, path, _taylor("difference", "euler"), duration)[0]
    tdtzd = found["tdtzd-u h=0.3"]
    k100 = _errors(robot, path, _solver("tdtzd-u", 0.3), duration, kappa=100.0)
    centred = _centred_jdot_errors(path, duration)[2]
    rows += [
        study("Taylor J̇ known h=0.3, Euler start vs the chapter's Newton start (max error)", euler_k[0], newton_k[0]),
        study("Taylor J̇ known h=0.3 Euler start, J̇ along ½(θ̇_k+θ̇_k−1) vs along θ̇_k (after 1 s)", centred, euler_k[2]),
        study("Taylor J̇ by difference h=0.3, Euler start vs Newton start (max error)", euler_u, tdtzd[0]),
        study("tdtzd-u h=0.3, max after 1 s vs max of the run (the start transient)", tdtzd[2], tdtzd[0]),
        study("tdtzd-u, h=0.9 vs h=0.3 (max error)", found["tdtzd-u h=0.9"][0], tdtzd[0]),
        study("tdtzd-u h=0.3, κ=100 vs κ=10 (max error)", k100[0], tdtzd[0]),
        study("tdtzd-u h=0.3, κ=100 vs κ=10 (max after 1 s)", k100[2], tdtzd[2]),
        study("after 1 s, tdtzd-k vs tdtzd-u h=0.3 (J̇ known vs by difference)", found["tdtzd-k h=0.3"][2], tdtzd[2]),
        study("after 1 s, edtzd-k h=1 vs tdtzd-u h=0.3", found["edtzd-k h=1"][2], tdtzd[2]),
    ]
    engines = {best: "zdpin.run", "compiled": "zdpin.run engine=numba"}
    for key in [k for k in (best, "compiled") if k in times]:
        err = fns[key].last.max_error  # type: ignore[attr-defined]
        label = f"{case}: time per step, best ZD model ({best}, {engines[key]}, max error {err:.2e} m) vs Pink"
        rows.append(ratio_row("14 models", label, times[key], times["pink+1"], "≤ 0.15× Pink", 0.15))
    return rows

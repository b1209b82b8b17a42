"""Measurements behind the README's solver tables: orders, stable ranges, activations, noise.

Run from the tree root:  python benchmarks/measure_solvers.py [SECTION ...], sections orders, ranges,
activations, activation-orders, sbp, noise, loop (no argument: everything, about two minutes on two
cores). Prints Markdown tables.
"""

from __future__ import annotations

import math
import sys
import time
import warnings

import numpy as np

from zdpin.errors import ZdpinWarning
from zdpin.solvers import FORMULAS, make_solver, solver_class, solver_names
from zdpin.solvers.formulas import EULER, TAYLOR

warnings.simplefilter("ignore", ZdpinWarning)


def smooth(m: int, n: int, tau: float, span: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """J(t) = A + B sin 4t + C cos 4t (the test suite's), sampled at kτ, and J̇."""
    rng = np.random.default_rng(seed)
    A, B, C = rng.standard_normal((m, n)), 0.1 * rng.standard_normal((m, n)), 0.1 * rng.standard_normal((m, n))
    t = np.arange(round(span / tau) + 1)[:, None, None] * tau
    return A + B * np.sin(4 * t) + C * np.cos(4 * t), 4 * (B * np.cos(4 * t) - C * np.sin(4 * t))


def steady_residual(name: str, tau: float, span: float, **kw: object) -> float:
    """Max ||J X - I|| over the second half of a run on the smooth J(t)."""
    Js, Jds = smooth(2, 5, tau, span)
    s = make_solver(name, tau=tau, **kw)
    s.reset(Js[0])
    r = np.empty(len(Js))
    eye = np.eye(2)
    for k in range(len(Js)):
        X = s.estimate(Js[k])
        r[k] = np.linalg.norm(Js[k] @ X - eye)
        s.step(Js[k], Jds[k] if s.needs_jdot else None)
    return float(r[len(r) // 2 :].max())


def slope(taus: list[float], values: list[float]) -> float:
    """Least-squares log-log slope of values against taus."""
    return float(np.polyfit(np.log10(taus), np.log10(values), 1)[0])


def orders() -> None:
    """The residual orders table."""
    print("### Residual orders: max steady-state ||J X - I|| on the smooth 2x5 J(t), default h\n")
    taus = [1e-2, 5e-3, 2.5e-3, 1e-3, 1e-4]
    print(
        "| model | h | order | " + " | ".join(f"tau={t:g}" for t in taus) + " | slope 1e-2..1e-4 (1 s) |"
        " slope 5e-3..1e-3 (2 s) | slope 1e-2..2.5e-3 (4 s) |"
    )
    print("|---" * (len(taus) + 6) + "|")
    for name in solver_names():
        t = solver_class(name).traits
        if t.order is None and name != "gd":
            continue
        r1 = [steady_residual(name, tau, 1.0) for tau in taus]
        r2 = [steady_residual(name, tau, 2.0) for tau in (5e-3, 2.5e-3, 1e-3)]
        r4 = [steady_residual(name, tau, 4.0) for tau in (1e-2, 5e-3, 2.5e-3)]
        s1 = slope([1e-2, 1e-3, 1e-4], [r1[0], r1[3], r1[4]])
        h = make_solver(name, tau=1e-3).h
        print(
            f"| {name} | {h:g} | {'-' if t.order is None else f'{t.order:g}'} | "
            + " | ".join(f"{x:.2e}" for x in r1)
            + f" | {s1:.2f} | {slope([5e-3, 2.5e-3, 1e-3], r2):.2f} | {slope([1e-2, 5e-3, 2.5e-3], r4):.2f} |"
        )
    print()


def ranges() -> None:
    """The stable intervals of h and h2."""
    print("### Stable intervals, computed from the characteristic polynomials\n")
    print("| formula | c (newest first) | q | residual order | stable h | h2 range at h = 0.1 | at h = 0.3 |")
    print("|---|---|---|---|---|---|---|")
    for label, f in [("Euler (edtzd, zd-mp)", EULER), ("Taylor (tdtzd)", TAYLOR), *FORMULAS.items()]:

        def h2(h: float, f: object = f) -> str:
            try:
                return f"(0, {f.integral_range(h)[1]:.4g})"  # type: ignore[attr-defined]
            except Exception:
                return "h unstable"

        c = ", ".join(f"{x:.4g}" for x in f.coefficients)
        print(f"| {label} | [{c}] | {f.order} | tau^{f.order + 1} | (0, {f.stable_h[1]:.6g}) | {h2(0.1)} | {h2(0.3)} |")
    print()


def large_error_run(
    name: str, spec: str, e0: float, gamma: float, tau: float, T: float, tols: tuple[float, ...] = (1e-6,)
) -> tuple[str, list[float]]:
    """Times for max |E| to fall below each of ``tols`` from E_0 = e0 * P (fixed J), or why not."""
    rng = np.random.default_rng(3)
    J = rng.standard_normal((2, 5))
    P = np.array([[1.0, 0.5], [-0.3, 0.8]])
    A = J @ J.T
    mp = name.startswith("zd-mp")
    if mp:  # E = X J Jᵀ − Jᵀ, n×m: X_0 = (Jᵀ + E_0) (J Jᵀ)⁻¹
        E0 = e0 * np.vstack([P, P, P[:1]])
        X0 = (J.T + E0) @ np.linalg.inv(A)
    else:  # R = J X − I: X_0 = J⁺ (I + R_0)
        X0 = np.linalg.pinv(J) @ (np.eye(2) + e0 * P)
    s = make_solver(name, tau=tau, gamma=gamma, activation=spec)
    s.reset(J, X0=X0)
    times = [math.nan] * len(tols)
    Z = np.zeros_like(J)
    eye = np.eye(2)
    err = math.nan
    with np.errstate(all="ignore"):
        for k in range(round(T / tau)):
            X = s.step(J, Z)
            E = X.dot(A) - J.T if mp else J.dot(X) - eye
            err = float(np.abs(E).max())
            if not math.isfinite(err) or err > 1e8:
                return f"diverges at {(k + 1) * tau:.4f} s", times
            for i, tol in enumerate(tols):
                if math.isnan(times[i]) and err < tol:
                    times[i] = (k + 1) * tau
            if not math.isnan(times[-1]):
                return "ok", times
    return f"not in {T:g} s (max|E| = {err:.1e})", times


def activations() -> None:
    """Time to a residual of 1e-6 from a large initial error, per activation."""
    gamma, tau = 10.0, 1e-4
    specs = ["linear", "power:3", "sigmoid:4", "power-sigmoid:3,4", "sinh:1", "sign-bi-power:0.5"]
    for name in ("zd-mp-u", "edtzd-u"):
        print(
            f"### {name}: time [s] to max|E| < 1e-6 from E_0 = e0 * P, gamma = {gamma:g}/s, tau = {tau:g} s "
            f"(h = {gamma * tau:g})\n"
        )
        e0s = [1.0, 10.0, 100.0]
        print("| activation | " + " | ".join(f"e0 = {e:g}" for e in e0s) + " |")
        print("|---" * (len(e0s) + 1) + "|")
        for spec in specs:
            cells = []
            for e0 in e0s:
                why, t = large_error_run(name, spec, e0, gamma, tau, 4.0)
                cells.append(f"{t[0]:.3f}" if why == "ok" else why)
            print(f"| {spec} | " + " | ".join(cells) + " |")
        print()


def sbp() -> None:
    """The sign-bi-power settling time as the initial error grows."""
    gamma = 10.0
    print(
        "### sign-bi-power r = 0.5 (zd-mp-u): settling time [s] to max|E| < 1e-3 / < 1e-6 as e0 grows, "
        f"gamma = {gamma:g}/s; the continuous bound is 4.84/gamma = {4.837 / gamma:.3f} s\n"
    )
    e0s = (1, 10, 100, 1e3, 1e4, 1e5)
    print("| tau (h) | " + " | ".join(f"e0 = {e:g}" for e in e0s) + " |")
    print("|---" * (len(e0s) + 1) + "|")
    for tau in (1e-4, 1e-5):
        cells = []
        for e0 in e0s:
            why, (t3, t6) = large_error_run("zd-mp-u", "sign-bi-power:0.5", e0, gamma, tau, 1.0, (1e-3, 1e-6))
            cells.append(f"{t3:.3f} / {t6:.3f}" if why == "ok" else f"{t3:.3f} / {why}")
        print(f"| {tau:g} ({gamma * tau:g}) | " + " | ".join(cells) + " |")
    print()


def noise() -> None:
    """Plain vs integration-enhanced residuals under each noise kind (fixed J)."""
    rng = np.random.default_rng(0)
    J = rng.standard_normal((2, 5))
    tau = 1e-3
    print("### Noise in the dynamics (fixed 2x5 J, tau = 1 ms, 20 s): max |E| per entry over the last half\n")
    print("| model | h (gamma) | h2 | noise | plain | integration-enhanced | predicted / for comparison |")
    print("|---|---|---|---|---|---|---|")
    for name, h, h2 in [("edtzd-u", 0.3, 0.05), ("tdtzd-u", 0.1, 0.2), ("zead5-k", 0.1, 0.05), ("zd-mp-u", 0.3, 0.05)]:
        for spec, pred in [
            ("constant:0.5", lambda h, h2: f"plain c/gamma = {0.5 * tau / h:.3g}; enhanced 0"),
            (
                "linear:0,1",
                lambda h, h2: (
                    f"plain b t/gamma = {1 * 20 * tau / h:.3g} at 20 s; enhanced b/lambda = {tau**2 / h2:.3g}"
                ),
            ),
            ("uniform:0.5,1", lambda h, h2: f"bound/gamma = {0.5 * tau / h:.3g}"),
            ("harmonic:0.5,3", lambda h, h2: f"plain amp/gamma = {0.5 * tau / h:.3g}"),
        ]:
            out = []
            for integ in (None, h2):
                s = make_solver(name, tau=tau, h=h, noise=spec, integral=integ)
                s.reset(J)
                worst = 0.0
                for k in range(20000):
                    X = s.step(J, np.zeros_like(J))
                    if k >= 10000:
                        E = X @ J @ J.T - J.T if name.startswith("zd-mp") else J @ X - np.eye(2)
                        worst = max(worst, float(np.abs(E).max()))
                out.append(worst)
            print(f"| {name} | {h:g} ({h / tau:g}/s) | {h2:g} | {spec} | {out[0]:.3g} | {out[1]:.3g} | {pred(h, h2)} |")
    print()


def activation_orders() -> None:
    """Where an activation keeps or loses the model's order."""
    print("### Orders with activations (edtzd-k, h = 0.3, smooth J(t), 1 s): steady ||J X - I||\n")
    print("| activation | tau = 1e-2 | 1e-3 | 1e-4 | slope |")
    print("|---|---|---|---|---|")
    for spec in ["linear", "sigmoid:2", "power-sigmoid:3,2", "sinh:0.5", "power:3", "sign-bi-power:0.5"]:
        r = [steady_residual("edtzd-k", tau, 1.0, h=0.3, activation=spec) for tau in (1e-2, 1e-3, 1e-4)]
        print(f"| {spec} | " + " | ".join(f"{x:.2e}" for x in r) + f" | {slope([1e-2, 1e-3, 1e-4], r):.2f} |")
    print()


def loop() -> None:
    """The tracking error in the MVN loop under each noise kind, plain vs enhanced."""
    from zdpin.control import RunOptions, run
    from zdpin.paths import make_path
    from zdpin.robot import load_robot

    print(
        "### Tracking under noise in the model's dynamics: max ||e|| [m], tau = 1 ms, kappa = 10/s, tdtzd-u h = 0.1\n"
    )
    print("| arm, path | noise | plain | integral h2 = 0.2 |")
    print("|---|---|---|---|")
    for robot_name, size, T in [("planar5", 0.3, 5.0), ("panda", 0.1, 10.0)]:
        robot = load_robot(robot_name)
        q = robot.q_reference
        path = make_path("circle", np.asarray(robot.fk(q)), T, size=size, period=T)
        opts = RunOptions(tau=1e-3, duration=T, kappa=10.0, progress=False)
        for spec in [None, "constant:0.5", "linear:0,0.1", "uniform:0.5,1", "harmonic:0.5,3"]:
            errs = []
            for integ in (None, 0.2):
                res = run(robot, path, "tdtzd-u", q0=q, options=opts, h=0.1, noise=spec, integral=integ)
                errs.append(f"{res.max_error:.3e}" if res.status == "ok" else res.status)
            print(f"| {robot_name}, circle r = {size:g} m, T = {T:g} s | {spec or 'none'} | {errs[0]} | {errs[1]} |")
    print()


SECTIONS = {
    "orders": orders,
    "ranges": ranges,
    "activations": activations,
    "sbp": sbp,
    "noise": noise,
    "activation-orders": activation_orders,
    "loop": loop,
}

if __name__ == "__main__":
    chosen = sys.argv[1:] or list(SECTIONS)
    for key in chosen:
        t0 = time.perf_counter()
        SECTIONS[key]()
        print(f"<!-- {key}: {time.perf_counter() - t0:.1f} s -->\n")

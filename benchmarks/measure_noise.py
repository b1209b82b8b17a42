"""Measurements behind the README's noise and activation tables.

Run from the tree root:  python benchmarks/measure_noise.py [SECTION ...], sections activations, sbp,
measurement (no argument: everything, about half a minute on two cores). Prints Markdown tables. The
noise experiment's table comes from ``zdpin noise --out noise-out``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from zdpin.experiments import activations as act


def activations() -> None:
    """Time to a residual of 1e-6 from a large initial error, per activation (edtzd-u, zd-mp-u)."""
    for solver in ("edtzd-u", "zd-mp-u"):
        print(f"### {solver}: time [s] to max|JX - I| < 1e-6 from R0 = e0 P, gamma = 10/s, tau = 1e-4 s (h = 1e-3)\n")
        runs = act.activation_convergence(act.ACTIVATIONS, [1.0, 10.0, 100.0], solver=solver, duration=4.0)
        print(act.convergence_table(runs) + "\n")


def sbp() -> None:
    """The sign-bi-power's settling time as the initial error grows, at two step sizes."""
    e0s = [1.0, 10.0, 100.0, 300.0, 1e3, 3e3, 1e4]
    for tau in (1e-4, 1e-5):
        head = f"### sign-bi-power:0.5, zd-mp-u, gamma = 10/s, tau = {tau:g} s (h = {10 * tau:g})"
        print(head + ": settling to 1e-6 [s]\n")
        print(act.convergence_table(act.settling_times(e0s, tau=tau, duration=0.7)) + "\n")


def measurement() -> None:
    """Tracking on the Panda circle under measurement noise on q and on J."""
    from zdpin.control import MeasurementNoise, RunOptions, run
    from zdpin.errors import DivergenceError
    from zdpin.experiments.noise import CASES

    case = CASES["panda"]
    robot, path, q0 = case.load()
    print("### Panda circle under measurement noise: max ||e|| [m] (tdtzd-u h = 0.3, kappa = 10, 10 s)\n")
    print("| q noise | J noise | plain | integral h2 = 0.05 |")
    print("|---|---|---|---|")
    for q, J in [(None, None), ("uniform:1e-4,1", None), ("constant:1e-4", None), (None, "uniform:1e-3,2"),
                 (None, "uniform:1e-2,2"), (None, "constant:1e-2"), ("uniform:1e-4,1", "uniform:1e-3,2")]:  # fmt: skip
        noise = MeasurementNoise(q=q, J=J) if q or J else None
        opts = RunOptions(tau=case.tau, duration=case.period, kappa=case.kappa, progress=False, measurement_noise=noise)
        cells = []
        for integral in (None, case.integral):
            kw = {"integral": integral} if integral else {}
            try:
                res = run(robot, path, case.solver, q0=q0, options=opts, h=case.h, **kw)
            except DivergenceError as exc:
                res = exc.result  # type: ignore[attr-defined]
            note = "" if res.status == "ok" else f" ({res.status} at t = {res.t[res.steps_done - 1]:.2f} s)"
            cells.append(f"{res.max_error:.3e}" + note)
        print(f"| {q or '–'} | {J or '–'} | {cells[0]} | {cells[1]} |")
    print()


SECTIONS = {"activations": activations, "sbp": sbp, "measurement": measurement}

if __name__ == "__main__":
    np.set_printoptions(precision=4)
    for key in sys.argv[1:] or list(SECTIONS):
        t0 = time.perf_counter()
        SECTIONS[key]()
        print(f"<!-- {key}: {time.perf_counter() - t0:.1f} s -->\n")

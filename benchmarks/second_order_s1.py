"""S1 and S2 (the chapter's settings) under the second-order joint update, beside the Euler update.

Usage: python benchmarks/second_order_s1.py   (prints a Markdown table; nothing is tuned)
"""

from __future__ import annotations

import warnings

from zdpin.control import RunOptions, run
from zdpin.robot import load_robot
from zdpin.scenarios import SCENARIOS


def main() -> None:
    print("| scenario | model | τ [s] | h | max ‖ε‖ Euler [m] | max ‖ε‖ second-order [m] | chapter |")
    print("|---|---|---:|---:|---:|---:|---|")
    for name in ("S1", "S2"):
        sc = SCENARIOS[name]
        robot = load_robot(sc.robot)
        path = sc.path(robot)
        for spec in sc.runs:
            kw = {} if spec.solver == "newton" else {"h": spec.h}
            errors = []
            for update in ("euler", "second-order"):
                opts = RunOptions(
                    tau=spec.tau, duration=sc.duration, kappa=sc.kappa, joint_update=update, progress=False
                )
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    errors.append(run(robot, path, spec.solver, q0=sc.q0, options=opts, **kw).max_error)
            stated = "" if spec.chapter_max_error is None else f"{spec.chapter_relation} {spec.chapter_max_error:.1e}"
            h = "1 (fixed)" if spec.solver == "newton" else f"{spec.h:g}"
            print(f"| {name} | {spec.solver} | {spec.tau:g} | {h} | {errors[0]:.3e} | {errors[1]:.3e} | {stated} |")


if __name__ == "__main__":
    main()

"""Item 4: the peers on the Panda's tool point circle: zdpin, a numpy ``pinv`` loop, Pink."""

from __future__ import annotations

from zdpin_bench import cases
from zdpin_bench.cases import Loop
from zdpin_bench.harness import Bench, median, median_ratio, ratio_spread
from zdpin_bench.table import Row

NUMBER = 4
TITLE = "The Panda's tool point on a 3-D circle (r 0.1 m, 10 s, τ 1 ms): zdpin, pinv loop, Pink."


def available() -> str | None:
    """Always available (the Pink rows say so when Pink is missing)."""
    return None


def run(bench: Bench, quick: bool) -> list[Row]:
    """The zdpin loop (tdtzd-u, κ = 10), the pinv loop (κ = 10) and Pink given r_d(t_k) and r_d(t_{k+1})."""
    duration, repeats = (2.0, 3) if quick else (10.0, 5)
    steps = round(duration / cases.TAU)
    robot, path = cases.panda_circle()
    q0 = robot.q_reference
    fns: dict[str, Loop] = {
        "zdpin": cases.zdpin_run(bench, robot, path, q0, duration, 10.0),
        "pinv": cases.pinv_loop(bench, robot, path, q0, steps, 10.0),
    }
    no_pink = cases.have_pink()
    if no_pink is None:
        fns["pink"] = cases.pink_loop(bench, robot, path, steps, lookahead=False)
        fns["pink+1"] = cases.pink_loop(bench, robot, path, steps, lookahead=True)
    times = bench.interleaved(fns, repeats)
    zd_err = fns["zdpin"].last.max_error  # type: ignore[attr-defined]
    pinv_err = fns["pinv"].max_error  # type: ignore[attr-defined]
    us = {k: 1e6 * median(v) for k, v in times.items()}
    case = f"Panda circle {steps} steps"
    rows = [
        Row(
            "4 peers",
            f"{case}: zdpin tdtzd-u κ=10 vs numpy pinv loop κ=10",
            us["zdpin"],
            us["pinv"],
            "µs",
            median_ratio(times["zdpin"], times["pinv"]),
            spread=ratio_spread(times["zdpin"], times["pinv"]),
        ),
        Row("4 peers", f"{case}: max error zdpin vs pinv loop", zd_err, pinv_err, "m", zd_err / pinv_err),
    ]
    if no_pink is not None:
        rows.append(Row("4 peers", "Pink", "pin-pink not installed (pip install zdpin[bench])", None, ""))
        return rows
    pk_err = fns["pink"].max_error  # type: ignore[attr-defined]
    pk1_err = fns["pink+1"].max_error  # type: ignore[attr-defined]
    ratio = median_ratio(times["zdpin"], times["pink"])
    ratio1 = median_ratio(times["zdpin"], times["pink+1"])
    rows += [
        Row(
            "4 peers",
            f"{case}: zdpin vs Pink (daqp), target r_d(t_k)",
            us["zdpin"],
            us["pink"],
            "µs",
            ratio,
            "≤ 0.15× Pink",
            ratio <= 0.15,
            ratio_spread(times["zdpin"], times["pink"]),
        ),
        Row(
            "4 peers",
            f"{case}: max error zdpin vs Pink, target r_d(t_k)",
            zd_err,
            pk_err,
            "m",
            zd_err / pk_err,
            "≤ Pink's",
            zd_err <= pk_err,
        ),
        Row(
            "4 peers",
            f"{case}: zdpin vs Pink, target r_d(t_k+1) (look-ahead)",
            us["zdpin"],
            us["pink+1"],
            "µs",
            ratio1,
            "≤ 0.15× Pink",
            ratio1 <= 0.15,
            ratio_spread(times["zdpin"], times["pink+1"]),
        ),
        Row(
            "4 peers",
            f"{case}: max error zdpin vs Pink, target r_d(t_k+1)",
            zd_err,
            pk1_err,
            "m",
            zd_err / pk1_err,
            "≤ Pink's",
            zd_err <= pk1_err,
        ),
    ]
    return rows

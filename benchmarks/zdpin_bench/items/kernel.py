"""Item 13: both engines (``RunOptions(engine="numpy"|"numba")``) vs the floor, Pink, pinv; the recorder's cost."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from zdpin_bench import cases
from zdpin_bench.cases import Loop
from zdpin_bench.harness import Bench, median, no_gc, spread
from zdpin_bench.table import Row, ratio_row

NUMBER = 13
TITLE = (
    "The two engines of zdpin.run (numpy, numba) vs the floor, Pink and pinv; "
    "a recorded numba run vs an unrecorded one."
)


def available() -> str | None:
    """Needs ``zdpin.kernels`` (issue 16) and numba."""
    try:
        from zdpin import kernels
    except ImportError:
        return "zdpin has no kernels package in this installation"
    return None if kernels.available() else "numba not installed (the kernels' dependency)"


def numba_run(bench: Bench, robot: Any, path: Any, q0: np.ndarray | None, duration: float, kappa: float) -> Loop:
    """``zdpin.run`` with engine="numba" (compiled or loaded before the first timing)."""
    from zdpin.control import run

    run(robot, path, "tdtzd-u", q0=q0, options=cases.options(0.01, kappa, engine="numba"), h=0.3)
    return cases.zdpin_run(bench, robot, path, q0, duration, kappa, engine="numba")


def per_step(bench: Bench, quick: bool) -> list[Row]:
    """Whole default steps of both engines vs the floor, planar5 S1 and Panda circle."""
    duration, repeats = (2.0, 3) if quick else (10.0, 9)
    steps = round(duration / cases.TAU)
    rows = []
    for label, robot, path, q0, kappa in cases.two_arms():
        t = bench.interleaved(
            {
                "numba": numba_run(bench, robot, path, q0, duration, kappa),
                "numpy": cases.zdpin_run(bench, robot, path, q0, duration, kappa),
                "floor": cases.floor(bench, robot, q0, steps),
            },
            repeats,
        )
        rows += [
            ratio_row(
                "13 engines",
                f"{label}: run engine=numba vs FK + J + integrate",
                t["numba"],
                t["floor"],
                "≤ 4× floor",
                4.0,
            ),
            ratio_row(
                "13 engines",
                f"{label}: run engine=numpy vs FK + J + integrate",
                t["numpy"],
                t["floor"],
                "≤ 4× floor",
                4.0,
            ),
            ratio_row("13 engines", f"{label}: run engine=numba vs engine=numpy", t["numba"], t["numpy"]),
        ]
    return rows


def controller_loop(bench: Bench, robot: Any, path: Any, steps: int, engine: str, sample: bool = False) -> Loop:
    """A user loop over ``Controller.step`` (tdtzd-u, κ = 10) and ``robot.integrate``: time per tick [s].

    With ``sample`` the loop also asks the path for r_d(t_k), ṙ_d(t_k) every tick (``path(t)``), as
    the README's loop does; else they are evaluated before, for all ticks at once.
    """
    from zdpin.control import Controller

    R, V = path.evaluate(cases.TAU * np.arange(steps))
    now = bench.now

    def go() -> float:
        ctrl = Controller(robot, "tdtzd-u", tau=cases.TAU, kappa=10.0, h=0.3, engine=engine)
        q = robot.q_reference.copy()
        ctrl.reset(q)
        step, integrate = ctrl.step, robot.integrate
        with no_gc():
            t0 = now()
            for k in range(steps):
                r_d, rdot_d = path(k * cases.TAU) if sample else (R[k], V[k])
                q = integrate(q, step(q, r_d, rdot_d, k * cases.TAU).qdot, cases.TAU)
            return (now() - t0) / steps

    return go


def controller(bench: Bench, quick: bool) -> list[Row]:
    """The controller in a user loop, both engines, vs the floor (Panda circle)."""
    steps, repeats = (2000, 3) if quick else (10000, 7)
    robot, path = cases.panda_circle()
    controller_loop(bench, robot, path, 10, "numba")()  # compile or load
    t = bench.interleaved(
        {
            "numba": controller_loop(bench, robot, path, steps, "numba"),
            "numpy": controller_loop(bench, robot, path, steps, "numpy"),
            "numba, path(t)": controller_loop(bench, robot, path, steps, "numba", sample=True),
            "floor": cases.floor(bench, robot, robot.q_reference, steps),
        },
        repeats,
    )
    return [
        ratio_row(
            "13 engines", "Panda: Controller.step + integrate, engine=numba vs the floor", t["numba"], t["floor"]
        ),
        ratio_row("13 engines", "Panda: Controller.step + integrate, engine=numba vs numpy", t["numba"], t["numpy"]),
        ratio_row(
            "13 engines",
            "Panda: the same with path(t) each tick (the README's loop) vs without",
            t["numba, path(t)"],
            t["numba"],
        ),
    ]


def versus_pink(bench: Bench, quick: bool) -> list[Row]:
    """Both engines vs Pink (daqp) on the Panda circle (target r_d(t_k)), time and max error."""
    no_pink = cases.have_pink()
    if no_pink is not None:
        return [Row("13 engines", "Pink", f"{no_pink} (pip install zdpin[bench])", None, "")]
    duration, repeats = (2.0, 3) if quick else (10.0, 5)
    steps = round(duration / cases.TAU)
    robot, path = cases.panda_circle()
    q0 = robot.q_reference
    fns: dict[str, Loop] = {
        "numba": numba_run(bench, robot, path, q0, duration, 10.0),
        "numpy": cases.zdpin_run(bench, robot, path, q0, duration, 10.0),
        "pink": cases.pink_loop(bench, robot, path, steps, lookahead=False),
    }
    t = bench.interleaved(fns, repeats)
    pink_err = fns["pink"].max_error  # type: ignore[attr-defined]
    rows = []
    for engine in ("numba", "numpy"):
        err = fns[engine].last.max_error  # type: ignore[attr-defined]
        rows += [
            ratio_row(
                "13 engines",
                f"Panda circle {steps} steps: engine={engine} vs Pink (daqp)",
                t[engine],
                t["pink"],
                "≤ 0.06× Pink",
                0.06,
            ),
            Row(
                "13 engines",
                f"Panda circle: max error engine={engine} vs Pink",
                err,
                pink_err,
                "m",
                err / pink_err,
                "≤ Pink's",
                err <= pink_err,
            ),
        ]
    return rows


def update_alone(bench: Bench, quick: bool) -> list[Row]:
    """The ZD update (tdtzd-u) alone on a 3×7 J: the kernel (one Python call), the numpy solver, numpy's pinv."""
    from zdpin.kernels import layout as L  # noqa: N812
    from zdpin.kernels.models import model_for
    from zdpin.kernels.tick import TickSettings, allocate, start, view
    from zdpin.kernels.update import update
    from zdpin.solvers import make_solver

    rng = np.random.default_rng(7)
    m, n = 3, 7
    J = rng.normal(size=(m, n)) + 2 * np.eye(m, n)
    J6 = np.zeros((6, n))
    J6[:m] = J
    solver = make_solver("tdtzd-u", tau=cases.TAU, h=0.3)
    solver.reset(J)
    S = allocate(model_for(solver), L.BufferLayout(n, n, m), TickSettings(tau=cases.TAU, steps=10**9))
    start(S, np.linalg.pinv(J), J)
    view(S, L.O_JK, m * n)[:] = J.ravel()
    update(S, J6)  # compile or load
    N = 4000 if quick else 20000
    now = bench.now

    def timed(fn: Any, *args: Any) -> Loop:
        def go() -> float:
            with no_gc():
                t0 = now()
                for _ in range(N):
                    fn(*args)
                return (now() - t0) / N

        return go

    t = bench.interleaved(
        {
            "pinv": timed(np.linalg.pinv, J),
            "solver": timed(solver.step, J, None),
            "kernel": timed(update, S, J6),
        },
        5 if quick else 11,
    )
    return [
        ratio_row(
            "13 engines",
            "ZD update alone 3×7 (tdtzd-u): kernel call vs numpy SVD pinv",
            t["kernel"],
            t["pinv"],
            "≤ 0.05× pinv",
            0.05,
        ),
        ratio_row(
            "13 engines",
            "ZD update alone 3×7 (tdtzd-u): numpy solver .step vs numpy SVD pinv",
            t["solver"],
            t["pinv"],
            "≤ 0.05× pinv",
            0.05,
        ),
    ]


def recording(bench: Bench, quick: bool) -> list[Row]:
    """A recorded numba run vs the same run unrecorded (CPU), 10 s and 60 s; the recorder's fixed cost; bytes per step.

    The fixed cost is a 2-step run recorded minus unrecorded, in this process (the recorder keeps
    the robot it read and the meshes it checked), under a new prefix each run (several runs of the arm
    in one recording) and with those caches cleared before each run (what a new process's first run
    pays); the cost per step is what remains of the 10 s run's difference. The 60 s run is also
    recorded into memory (Rerun's memory sink: the same recorder and ``send_columns`` calls, no
    encoding, compression or file), which parts the recorder's cost from Rerun's file writer's.
    """
    from zdpin.control import run
    from zdpin.recording import Recorder, clear_caches, close_recording, open_recording
    from zdpin.recording._recorder import FLOAT32_RERUN, rerun_version

    tmp = Path(tempfile.mkdtemp(prefix="zdpin-bench-"))
    robot, path = cases.panda_circle()
    q0 = robot.q_reference
    duration, repeats = (2.0, 3) if quick else (10.0, 5)
    long = 6 * duration  # a run long enough for the fixed cost to matter little
    steps = round(duration / cases.TAU)
    now = bench.now
    sizes: list[int] = []

    def recorded_run(duration: float, engine: str = "numba", robot: Any = robot, path: Any = path,
                     q0: Any = q0, kappa: float = 10.0, cold: bool = False,
                     new_prefix: bool = False, precision: str = "float64",
                     memory: bool = False) -> Loop:  # fmt: skip
        opts = cases.options(duration, kappa, engine=engine)

        def go() -> float:
            file = tmp / f"r{len(sizes)}.rrd"
            prefix = f"run{len(sizes)}" if new_prefix else "run"
            if cold:
                clear_caches()
            with no_gc():
                t0 = now()
                rec = open_recording(recording_name="bench", save=None if memory else str(file))
                kept = rec.memory_recording() if memory else None  # what the run sends stays in it
                try:
                    sinks = [Recorder(rec, prefix=prefix, precision=precision)]
                    res = run(robot, path, "tdtzd-u", q0=q0, options=opts, sinks=sinks, h=0.3)
                finally:
                    close_recording(rec)
                elapsed = now() - t0
            del kept
            if not memory:
                sizes.append(file.stat().st_size)
                go.bytes_per_step = file.stat().st_size / res.steps_done  # type: ignore[attr-defined]
                file.unlink()
            return elapsed

        return go

    def plain_run(duration: float) -> Loop:
        opts = cases.options(duration, 10.0, engine="numba")

        def go() -> float:
            with no_gc():
                t0 = now()
                run(robot, path, "tdtzd-u", q0=q0, options=opts, h=0.3)
                return now() - t0

        return go

    def meshes_alone(converted: bool) -> Loop:
        """A recording holding only the robot's visual meshes, static.

        The files as ``Asset3D``, or with ``converted`` as the recorder writes them (COLLADA as
        triangles, read from the mesh cache before).
        """
        import xml.etree.ElementTree as ET

        import rerun as rr

        from zdpin.recording import collada_triangles, mesh3d

        media = {".dae": "model/vnd.collada+xml", ".stl": "model/stl", ".obj": "model/obj", ".glb": "model/gltf-binary"}
        root = ET.fromstring(robot.urdf.text)
        found = [robot.resolve_uri(m.get("filename", "")) for v in root.iter("visual") for m in v.iter("mesh")]
        files = [f for f in found if f is not None]
        archetypes: list[Any] = []
        payload = 0
        for f in files:
            tri = collada_triangles(f) if converted else None
            if tri is None:
                archetypes.append(rr.Asset3D(contents=f.read_bytes(), media_type=media[f.suffix.lower()]))
                payload += f.stat().st_size
            else:
                archetypes.append(mesh3d(tri))
                payload += tri.nbytes

        def go() -> float:
            file = tmp / "meshes.rrd"
            with no_gc():
                t0 = now()
                rec = open_recording(recording_name="meshes", save=str(file))
                for i, archetype in enumerate(archetypes):
                    rec.log(f"mesh{i}", archetype, static=True)
                close_recording(rec)
                elapsed = now() - t0
            file.unlink()
            return elapsed

        go.bytes = payload  # type: ignore[attr-defined]
        return go

    files_alone, triangles_alone = meshes_alone(False), meshes_alone(True)
    numba_run(bench, robot, path, q0, 0.01, 10.0)  # compile or load
    # float32 series where this Rerun's viewer draws them right (Recorder refuses them otherwise)
    float32 = rerun_version() >= FLOAT32_RERUN
    t = bench.interleaved(
        {
            "meshes alone": files_alone,
            "triangles alone": triangles_alone,
            "recorded": recorded_run(duration),
            "plain": plain_run(duration),
            "recorded long": recorded_run(long),
            **({"recorded long, float32": recorded_run(long, precision="float32")} if float32 else {}),
            "recorded long, into memory": recorded_run(long, memory=True),
            "plain long": plain_run(long),
            "recorded short": recorded_run(0.002),
            "recorded short, new prefix": recorded_run(0.002, new_prefix=True),  # before the cold one
            "recorded short, cold": recorded_run(0.002, cold=True),
            "plain short": plain_run(0.002),
        },
        repeats,
    )
    first = []  # a new process's first recording, each in its own process (children/first_recording.py)
    for i in range(2 if quick else repeats):
        out = subprocess.run(
            bench.child("first_recording", str(tmp / f"first{i}.rrd")),
            capture_output=True,
            text=True,
            env=bench.child_env(),
            check=True,
        )
        first.append(float(out.stdout.strip().splitlines()[-1]))
        (tmp / f"first{i}.rrd").unlink()
    fixed = [a - b for a, b in zip(t["recorded short"], t["plain short"], strict=True)]
    cold = [a - b for a, b in zip(t["recorded short, cold"], t["plain short"], strict=True)]
    renamed = [a - b for a, b in zip(t["recorded short, new prefix"], t["plain short"], strict=True)]
    per_step = [(a - b - median(fixed)) / steps for a, b in zip(t["recorded"], t["plain"], strict=True)]
    plain_step = [b / steps for b in t["plain"]]
    recorded_step = [a + b for a, b in zip(per_step, plain_step, strict=True)]
    r5, p5, q05 = cases.s1()
    s1 = recorded_run(20.0, robot=r5, path=p5, q0=q05, kappa=0.0)
    s1()
    bps = s1.bytes_per_step  # type: ignore[attr-defined]
    bps32 = 0.0
    if float32:
        s1_32 = recorded_run(20.0, robot=r5, path=p5, q0=q05, kappa=0.0, precision="float32")
        s1_32()
        bps32 = s1_32.bytes_per_step  # type: ignore[attr-defined]
    tmp.rmdir()
    mb = files_alone.bytes / 1e6  # type: ignore[attr-defined]
    mb_tri = triangles_alone.bytes / 1e6  # type: ignore[attr-defined]
    rows = [
        ratio_row(
            "13 recording",
            f"Panda circle {steps} steps, engine=numba: recorded vs unrecorded (CPU)",
            t["recorded"],
            t["plain"],
            "≤ 2×",
            2.0,
            unit="s",
            scale=1.0,
        ),
        ratio_row(
            "13 recording",
            f"Panda circle {round(long / cases.TAU)} steps, engine=numba: recorded vs unrecorded (CPU)",
            t["recorded long"],
            t["plain long"],
            "≤ 2×",
            2.0,
            unit="s",
            scale=1.0,
        ),
        ratio_row(
            "13 recording",
            f"Panda circle {round(long / cases.TAU)} steps: the same into memory (no Rerun file writer: "
            "the recorder's own part)",
            t["recorded long, into memory"],
            t["plain long"],
            unit="s",
            scale=1.0,
        ),
        Row(
            "13 recording",
            "Panda: the recorder's fixed cost per run (2-step run recorded − unrecorded)",
            1e3 * median(fixed),
            None,
            "ms",
            None,
            "≤ 50 ms",
            median(fixed) <= 0.05,
            spread(fixed),
        ),
        Row(
            "13 recording",
            "Panda: the same under a new prefix each run (several runs of the arm in one recording)",
            1e3 * median(renamed),
            None,
            "ms",
            None,
            "≤ 50 ms",
            median(renamed) <= 0.05,
            spread(renamed),
        ),
        Row(
            "13 recording",
            "Panda: the same, caches cleared before each run (a new process's first run)",
            1e3 * median(cold),
            None,
            "ms",
            None,
            "—",
            None,
            spread(cold),
        ),
        Row(
            "13 recording",
            "Panda: the fixed cost of a new process's first recording (a process each, Rerun's import left out)",
            1e3 * median(first),
            None,
            "ms",
            None,
            "≤ 50 ms",
            median(first) <= 0.05,
            spread(first),
        ),
        Row(
            "13 recording",
            f"Panda: a recording of its visual mesh files alone ({mb:.1f} MB of COLLADA, as Asset3D)",
            1e3 * median(t["meshes alone"]),
            None,
            "ms",
            None,
            "—",
            None,
            spread(t["meshes alone"]),
        ),
        Row(
            "13 recording",
            f"Panda: the same as the recorder writes them ({mb_tri:.1f} MB of triangles), the fixed cost's floor",
            1e3 * median(t["triangles alone"]),
            None,
            "ms",
            None,
            "—",
            None,
            spread(t["triangles alone"]),
        ),
        ratio_row(
            "13 recording",
            "Panda: the recorder's cost per step (recorded − unrecorded − fixed) vs an unrecorded step",
            per_step,
            plain_step,
        ),
        ratio_row(
            "13 recording",
            "Panda: a recorded step vs an unrecorded one (the fixed cost left out: the ratio of a long run)",
            recorded_step,
            plain_step,
        ),
        Row(
            "13 recording",
            "planar5 S1 tdtzd-u 20 s at 1 ms: bytes per step of the .rrd",
            bps,
            690.0,
            "B",
            bps / 690.0,
            "≤ 345 B (half of 690)",
            bps <= 345.0,
        ),
    ]
    if float32:  # beside the float64 60 s row, and planar5's bytes at the end
        rows.insert(
            2,
            ratio_row(
                "13 recording",
                f"Panda circle {round(long / cases.TAU)} steps: the same, the series as float32 (not the default)",
                t["recorded long, float32"],
                t["plain long"],
                "≤ 2×",
                2.0,
                unit="s",
                scale=1.0,
            ),
        )
        rows.append(
            Row(
                "13 recording",
                "planar5 S1: the same, the series as float32 (precision='float32', not the default)",
                bps32,
                690.0,
                "B",
                bps32 / 690.0,
                "—",
                None,
            )
        )
    return rows


def run(bench: Bench, quick: bool) -> list[Row]:
    """Every row of item 13."""
    return (
        per_step(bench, quick)
        + controller(bench, quick)
        + versus_pink(bench, quick)
        + update_alone(bench, quick)
        + recording(bench, quick)
    )

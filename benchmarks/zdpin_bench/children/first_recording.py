"""Child of item 13: the recorder's fixed cost in a new process's first recording of the Panda.

    python first_recording.py FILE.rrd

The kernels are loaded and the arm run first (unrecorded, 2 steps, the best of three: what the run
costs without a recorder); then the first recorded 2-step run of the process. Prints, on stdout, the
difference of the two in CPU time of the process (all threads) [s]. Importing ``zdpin.recording``
(Rerun) is a cost of the process, not of a run, and is left out.
"""

from __future__ import annotations

import gc
import sys
import time

import numpy as np


def main(argv: list[str]) -> None:
    """Time the first recorded run of this process against the same run unrecorded."""
    from zdpin.control import RunOptions, run
    from zdpin.paths import Circle
    from zdpin.robot import load_robot

    robot = load_robot("panda")
    circle = Circle(robot.placement(np.asarray(robot.q_reference)).translation, 0.1, 10.0, plane="xy")
    opts = RunOptions(tau=1e-3, duration=0.002, kappa=10.0, progress=False, engine="numba")

    def once(sinks: list[object]) -> float:
        t0 = time.process_time()
        run(robot, circle, "tdtzd-u", options=opts, sinks=sinks, h=0.3)  # type: ignore[arg-type]
        return time.process_time() - t0

    plain = min(once([]) for _ in range(3))
    from zdpin.recording import Recorder, close_recording, open_recording

    gc.disable()
    t0 = time.process_time()
    rec = open_recording(recording_name="first", save=argv[0])
    try:
        once([Recorder(rec, prefix="run")])
    finally:
        close_recording(rec)
    print(time.process_time() - t0 - plain)


if __name__ == "__main__":
    main(sys.argv[1:])

"""Child of item 7: one S1-style run of N steps; prints its RSS before and its peak as JSON.

    python rss.py STEPS full|streaming

Peak RSS is ``VmHWM`` of /proc/self/status (per address space; ``ru_maxrss`` is kept across exec,
so a child of a large parent would report the parent's peak).
"""

from __future__ import annotations

import json
import resource
import sys
import warnings


def status(key: str) -> int:
    """VmRSS / VmHWM [kB]; off Linux the peak so far (bytes on macOS, kB elsewhere)."""
    try:
        with open("/proc/self/status") as f:
            return int(next(line for line in f if line.startswith(key)).split()[1])
    except OSError:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak // 1024 if sys.platform == "darwin" else peak


def main(argv: list[str]) -> None:
    """Run S1 for ``argv[0]`` steps, keeping arrays (``full``) or not (``streaming``)."""
    from zdpin.control import RunOptions, run
    from zdpin.robot import load_robot
    from zdpin.scenarios import get_scenario

    warnings.simplefilter("ignore")
    steps, keep = int(argv[0]), argv[1] == "full"
    sc = get_scenario("S1")
    robot = load_robot(sc.robot)
    path = sc.path(robot)
    opts = RunOptions(tau=1e-3, duration=steps * 1e-3, kappa=0.0, keep_arrays=keep, progress=False)
    before = status("VmRSS")
    res = run(robot, path, "tdtzd-u", q0=sc.q0, options=opts, h=0.3)
    peak = status("VmHWM")
    out = {"before_kb": before, "peak_kb": peak, "steps": res.steps, "status": res.status}
    out.update({"max_error": res.max_error, "wall": res.wall_time_s})
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])

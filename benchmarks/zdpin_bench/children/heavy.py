"""Child of item 8: which heavy modules an entry point of zdpin loads.

    python heavy.py import|run|help HEAVY1,HEAVY2,...

Prints, on stderr, the comma-separated heavy modules found in ``sys.modules`` afterwards (or
``none``).
"""

from __future__ import annotations

import contextlib
import sys


def main(argv: list[str]) -> None:
    """Do the entry point ``argv[0]``, then report the modules of ``argv[1]`` that it imported."""
    what, heavy = argv[0], argv[1].split(",")
    if what == "import":
        import zdpin  # noqa: F401
    elif what == "run":
        from zdpin.control import RunOptions, run
        from zdpin.paths import Circle
        from zdpin.robot import load_robot

        robot = load_robot("panda")
        run(
            robot,
            Circle(robot.fk(robot.q_reference), 0.1, 10.0),
            "tdtzd-u",
            options=RunOptions(duration=0.01, progress=False),
        )
    elif what == "help":
        from zdpin.cli import main as cli

        with contextlib.suppress(SystemExit):
            cli(["--help"])
    else:
        raise SystemExit(f"unknown entry point {what!r}; choose import, run or help")
    print(",".join(m for m in heavy if m in sys.modules) or "none", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])

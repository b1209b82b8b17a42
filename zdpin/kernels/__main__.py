"""``python -m zdpin.kernels``: compile the kernels now (or load them from numba's cache) and say how long it took.

Useful where the cache is empty (an editable install, a new ``NUMBA_CACHE_DIR``: 20–50 s of one core; later
processes load the machine code from the cache in well under a second). ``--background`` is
what ``engine="auto"`` starts: the lowest priority, one at a time, no output.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    """Compile (or load) every kernel entry point (:func:`zdpin.kernels.warmup.fill`)."""
    parser = argparse.ArgumentParser(prog="python -m zdpin.kernels", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--background", action="store_true", help="lowest priority, one at a time, silent")
    parser.add_argument(
        "--after-parent", action="store_true", help="with --background: start once stdin closes (at most 60 s)"
    )
    args = parser.parse_args(argv)
    from zdpin.kernels import warmup

    if args.background:
        return warmup.run_background(after_parent=args.after_parent)
    seconds = warmup.fill(progress=None)  # a bar on a terminal while it compiles
    warmup.clear_failure()
    print(f"zdpin kernels ready: compile or cache load {seconds:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

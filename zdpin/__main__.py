"""``python -m zdpin``: the command line (see :mod:`zdpin.cli`)."""

from __future__ import annotations

import sys

from zdpin.cli import main

if __name__ == "__main__":
    sys.exit(main())

"""The wheel's build hook: the numba kernels compiled into the wheel, so that a first run compiles nothing.

``pip install .`` builds a wheel on the machine it installs on. Before the wheel is packed, this
hook compiles the kernels (``zdpin.kernels.warmup.compile_entry_points``: numpy and numba only, no
robot; 20–50 s of one core) into a temporary numba cache and puts its files into the wheel as
``zdpin/kernels/__pycache__/``, the folder where numba looks for the cache of an installed package.
Numba's key for a cached function is the source file's content hash, the signature, the CPU
(target and features), numba's version and Python's: the first run of the fresh install loads the
machine code (well under a second) instead of compiling it (20–50 s). A wheel taken to another CPU,
Python or numba finds no entry of its own there and compiles on first use, as without the hook.

This hook never fails the build: any error is shown and the wheel is built without the cache.
``ZDPIN_PREBUILD_KERNELS=0`` skips it, and so do editable installs (numba caches beside the
sources there).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

#: Set to ``0`` to build the wheel without the compiled kernels.
VARIABLE = "ZDPIN_PREBUILD_KERNELS"
#: The longest the compilation may take [s] (it takes 20–50 s of one core).
TIMEOUT = 900.0
COMPILE = "from zdpin.kernels.warmup import compile_entry_points; compile_entry_points()"


class KernelCacheHook(BuildHookInterface):  # type: ignore[type-arg]
    """Compiles the kernels into a temporary numba cache and force-includes its files in the wheel."""

    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        """Compile and add the cache files (``version`` is "standard" or "editable")."""
        self._folder: str | None = None
        if version != "standard" or os.environ.get(VARIABLE, "1") == "0":
            return
        self._folder = tempfile.mkdtemp(prefix="zdpin-kernels-")
        files = compile_kernels(Path(self.root), Path(self._folder), self.app.display_warning)
        for path in files:
            build_data["force_include"][str(path)] = f"zdpin/kernels/__pycache__/{path.name}"
        if files:
            self.app.display_info(f"zdpin: {len(files)} numba cache files of the compiled kernels in the wheel")

    def finalize(self, version: str, build_data: dict[str, Any], artifact_path: str) -> None:
        """Remove the temporary cache once the wheel is written."""
        if getattr(self, "_folder", None):
            shutil.rmtree(self._folder, ignore_errors=True)


def compile_kernels(root: Path, cache: Path, warn: Any = print) -> list[Path]:
    """Compile the kernels of the source tree ``root`` into the numba cache ``cache``; its files.

    Returns no files (after ``warn(message)``) when the compilation fails or times out.
    """
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-c", COMPILE],
            env=env,
            cwd=root,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        warn(f"zdpin: the kernels were not compiled into the wheel ({exc}); the first run will compile them")
        return []
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        warn(f"zdpin: the kernels were not compiled into the wheel ({tail[0]}); the first run will compile them")
        return []
    files = sorted(cache.glob("*/*.nb[ic]"))
    if not files:
        warn("zdpin: compiling the kernels left no numba cache files; the first run will compile them")
    else:
        print(f"zdpin: kernels compiled into the wheel in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return files

"""The machine line of the table: CPU model, cores, load, Python, numpy and its BLAS, the peers."""

from __future__ import annotations

import contextlib
import os
import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    """CPU, cores, Python, numpy and its BLAS kernel, Pinocchio; the OpenBLAS variables; peers' versions."""
    info: dict[str, Any] = {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "not set"),
        "OPENBLAS_L2_SIZE": os.environ.get("OPENBLAS_L2_SIZE", "not set"),
    }
    try:
        import pinocchio as pin

        info["pinocchio"] = pin.__version__
    except ImportError:
        pass
    try:
        from threadpoolctl import threadpool_info

        blas = [p for p in threadpool_info() if p.get("user_api") == "blas"]
        info["blas"] = ", ".join(
            f"{p.get('internal_api')} {p.get('version')} ({p.get('architecture')}, {p.get('num_threads')} threads)"
            for p in blas
        )
    except ImportError:
        info["blas"] = "unknown (pip install threadpoolctl to see the kernel)"
    for name in ("pin-pink", "daqp", "rerun-sdk"):
        with contextlib.suppress(PackageNotFoundError):
            info[name] = version(name)
    return info


def load_average() -> str:
    """The 1, 5 and 15 min load averages, or ``?``."""
    return " ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"

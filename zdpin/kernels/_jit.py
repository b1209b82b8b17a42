"""The one place that imports numba: a ``njit`` with the kernels' settings, and availability.

The kernels are compiled with ``cache=True`` (machine code kept on disk beside the sources, or
in ``NUMBA_CACHE_DIR``), ``fastmath=False`` (so that they round as numpy does, operation by
operation) and ``error_model="numpy"`` (a division by zero gives inf/NaN, which the divergence
screen then sees, instead of raising inside the kernel).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from typing import Any, TypeVar

from zdpin.errors import ConfigError

F = TypeVar("F", bound=Callable[..., Any])


def available() -> bool:
    """Whether numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


def require() -> None:
    """Raise a clear error when numba is missing.

    Raises:
        ConfigError: numba is not installed.
    """
    if not available():
        raise ConfigError("the compiled engine needs numba (pip install 'numba>=0.59'); engine='numpy' works without")


def njit(fn: F) -> F:
    """Compile ``fn`` with the kernels' numba settings (see the module docstring)."""
    require()
    import numba

    compiled: F = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)(fn)  # type: ignore[assignment]
    return compiled


def inner(fn: F) -> F:
    """Like :func:`njit` for functions called only from other kernels (no Python wrapper, no cache files).

    The kernels that Python calls are cached with their callees compiled in, so these need
    neither; leaving them out shortens the first compilation.
    """
    require()
    import numba

    options: dict[str, Any] = {"fastmath": False, "error_model": "numpy", "no_cpython_wrapper": True}
    compiled: F = numba.njit(**options)(fn)
    return compiled

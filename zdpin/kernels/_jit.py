"""The one place that imports numba: a ``njit`` with the kernels' settings, and availability.

The kernels are compiled with ``cache=True`` (machine code kept on disk beside the sources, or
in ``NUMBA_CACHE_DIR``), ``fastmath=False`` (so that they round as numpy does, operation by
operation) and ``error_model="numpy"`` (a division by zero gives inf/NaN, which the divergence
screen then sees, instead of raising inside the kernel).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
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
    numba = _numba()
    compiled: F = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)(fn)
    if not _seeded:
        seed_user_cache(compiled)
    return compiled


_seeded = False  # whether seed_user_cache has run in this process

#: SciPy's BLAS bindings, which numba looks for when its CPU target starts.
CYTHON_BLAS = "scipy.linalg.cython_blas"


def _numba() -> Any:
    """``import numba``, and numba's check for a BLAS done without importing all of ``scipy.linalg``.

    When its CPU target starts (the first kernel loaded), numba imports ``numba.np.arraymath``, which
    imports ``scipy.linalg.cython_blas`` to see whether ``np.dot`` can work; that import runs
    ``scipy.linalg``'s ``__init__`` first, 0.16-0.19 s, though the kernels call no BLAS. Here the
    extension module alone (about 15 ms) stands in ``sys.modules`` while ``numba.np.arraymath``
    is imported, and is taken out after: numba's check finds a BLAS as it would, and anything that
    imports ``scipy.linalg`` later (numba code calling ``np.dot`` included) imports it as usual and
    gets the same module. Any failure leaves numba to import SciPy itself.
    """
    import numba

    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules or CYTHON_BLAS in sys.modules:
        return numba
    blas = _cython_blas_alone()
    if blas is not None:
        sys.modules[CYTHON_BLAS] = blas
        try:
            import numba.np.arraymath  # its module-level BLAS check
        finally:
            if sys.modules.get(CYTHON_BLAS) is blas and "scipy.linalg" not in sys.modules:
                del sys.modules[CYTHON_BLAS]
    return numba


def _cython_blas_alone() -> Any:
    """SciPy's ``cython_blas`` extension module loaded by itself, or None (no SciPy, another layout, an error)."""
    try:
        spec = importlib.util.find_spec("scipy")
        if spec is None or not spec.submodule_search_locations:
            return None
        folder = Path(next(iter(spec.submodule_search_locations))) / "linalg"
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            file = folder / f"cython_blas{suffix}"
            if file.is_file():
                found = importlib.util.spec_from_file_location(CYTHON_BLAS, file)
                if found is None or found.loader is None:
                    return None
                module = importlib.util.module_from_spec(found)
                found.loader.exec_module(module)
                return module
    except Exception:  # numba imports SciPy as it would
        return None
    return None


def seed_user_cache(dispatcher: Any) -> None:
    """Copy the cache files the wheel ships into numba's user-wide cache, once, where numba uses that.

    ``pip install .`` puts the compiled kernels in the package's ``__pycache__`` (``hatch_build.py``).
    Where the user cannot write that folder (a system or shared install), numba caches in the
    user's folder instead and would not see them: the shipped files missing there are copied there
    (data files first, then the index), before any kernel is loaded. Nothing is copied with
    ``NUMBA_CACHE_DIR`` set (a cache of the user's own) nor where numba caches beside the sources.
    Numba's key still decides what is used (this CPU, numba and Python); any error leaves the
    kernels to compile on first use. It reads the cache folder through a private attribute.
    """
    global _seeded
    _seeded = True
    try:
        shipped = Path(dispatcher.py_func.__code__.co_filename).parent / "__pycache__"
        target = Path(dispatcher._cache._cache_path)
        if os.environ.get("NUMBA_CACHE_DIR") or target == shipped or not shipped.is_dir():
            return
        for index in shipped.glob("*.nbi"):
            if (target / index.name).exists():
                continue
            for source in [*shipped.glob(f"{index.name[: -len('.nbi')]}.*.nbc"), index]:
                partial = target / f"{source.name}.zdpin-{os.getpid()}"
                shutil.copyfile(source, partial)
                os.replace(partial, target / source.name)
    except Exception:  # numba compiles as it would without the shipped files
        return


def inner(fn: F) -> F:
    """Like :func:`njit` for functions called only from other kernels (no Python wrapper, no cache files).

    The kernels that Python calls are cached with their callees compiled in, so these need
    neither; leaving them out shortens the first compilation.
    """
    require()
    numba = _numba()
    options: dict[str, Any] = {"fastmath": False, "error_model": "numpy", "no_cpython_wrapper": True}
    compiled: F = numba.njit(**options)(fn)
    return compiled

"""Compiled kernels (numba) for everything in the MVN tick that is not Pinocchio.

Pinocchio computes f, J, J̇ and ``integrate``; one compiled call per step does the rest: the
estimate of every model (``docs/theory.md#models``), the command θ̇ = X(ṙ_d + κε) + (I − XJ)z,
velocity scaling, the divergence and singularity screens, the damped fallback, the buffer row
and the model's update; one call per block computes the diagnostics. For a position task on a
chain of revolute and prismatic joints without a null-space objective, the kernels compute f, J
and J̇ as well (:mod:`zdpin.kernels.chain`) and q + τθ̇, and a block of ticks is one call.

Runs use them through ``zdpin.run(..., options=RunOptions(engine="numba"))`` (or ``"auto"``), a
controller through ``Controller(..., engine="numba")``; this package is their implementation:

- :class:`CompiledTick`: the tick and its state for a controller (``reset(q)``, ``step(q, r_d, ṙ_d)``).
- :func:`model_for`, :class:`KernelModel`: a solver as coefficient tables for the kernels.
- :mod:`zdpin.kernels.tick`: the state vector (:func:`~zdpin.kernels.tick.allocate`,
  :func:`~zdpin.kernels.tick.start`) and the per-step calls (``tick``, ``advance``).
- :func:`available`: whether numba is installed; :func:`ready`: whether the kernels are compiled
  in numba's on-disk cache (so a first run costs no compilation; ``python -m zdpin.kernels`` fills it).
- :mod:`zdpin.kernels.warmup`: filling that cache now (``fill``) or in a detached low-priority
  process (``fill_in_background``, what ``engine="auto"`` starts when the cache is empty).

Nothing here imports numba until a kernel is used: ``import zdpin`` and ``zdpin --help`` never do.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from zdpin.kernels._jit import available

_EXPORTS = {
    "CompiledTick": "zdpin.kernels.engine",
    "model_for": "zdpin.kernels.models",
    "KernelModel": "zdpin.kernels.models",
    "Row": "zdpin.kernels.models",
    "TickSettings": "zdpin.kernels.tick",
}

__all__ = ["CompiledTick", "KernelModel", "Row", "TickSettings", "available", "model_for", "ready"]

if TYPE_CHECKING:
    from zdpin.kernels.engine import CompiledTick
    from zdpin.kernels.models import KernelModel, Row, model_for
    from zdpin.kernels.tick import TickSettings


def ready() -> bool:
    """Whether every kernel entry point has machine code in numba's cache for this source and CPU.

    Imports numba (~0.3 s) but compiles nothing. A caller can use the numpy engine while this is
    False (the first compilation takes 20–50 s) and fill the cache with ``python -m zdpin.kernels``.
    A wheel built by ``pip install .`` ships the cache filled for the machine that built it. It
    reads numba's cache index through private attributes: any surprise there gives False.
    """
    if not available():
        return False
    from zdpin.kernels.warmup import cached

    return cached()


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'zdpin.kernels' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value

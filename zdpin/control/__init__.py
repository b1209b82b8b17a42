"""The MVN loop with position feedback (see ``docs/theory.md#mvn-loop``).

    θ̇ = X (ṙ_d + κ (r_d − f(θ))) + (I − X J) z,     X ≈ J⁺(θ)

At t_k = kτ the loop reads θ_k, computes J_k (and J̇_k when the solver needs it), uses the
solver's X_k, commands θ̇_k, steps θ_{k+1} = θ_k ⊕ τθ̇_k and lets the solver produce X_{k+1}.

:class:`Controller` is one tick of it at a measured configuration (for your own loop);
:func:`run` (a :class:`Run`) is the loop over a controller along a known path. The loop gathers
the ticks in blocks; at the end of each block it computes the diagnostics of the whole block at
once (batched residuals, σ_min, manipulability, events) and hands the block to its sinks
(recording, progress, early stopping), which it never imports.

The package, one module per kind of thing:

- :mod:`~zdpin.control.controller`: :class:`Controller`, :class:`Command`, :class:`ControlSettings` and
  the pure :func:`mvn_step`;
- :mod:`~zdpin.control.options`: :class:`RunOptions` and the singularity policies;
- :mod:`~zdpin.control.records`: what a run produces and hands on (:data:`SERIES`, :class:`Step`,
  :class:`Event`, :class:`StepBlock`, :class:`RunInfo`, :class:`Sink`, :class:`RunResult`);
- :mod:`~zdpin.control.loop`: :class:`Run` and :func:`run`;
- :mod:`~zdpin.control.blocks`: the per-block diagnostics and events, and the end of a run;
- :mod:`~zdpin.control.interrupts`: signals as interrupts between blocks.
"""

from __future__ import annotations

from zdpin.control import records
from zdpin.control.controller import Command, Controller, ControlSettings, NullspaceFunction, SafetyPolicy, mvn_step
from zdpin.control.interrupts import Interrupted, deferred_signals
from zdpin.control.loop import Run, run
from zdpin.control.options import MeasurementNoise, RunOptions, SingularPolicy
from zdpin.control.records import (
    RESIDUAL_NAMES,
    SERIES,
    STATUSES,
    Array,
    Event,
    RunInfo,
    RunResult,
    RunStatus,
    Series,
    Sink,
    Step,
    StepBlock,
    residual_names,
)

__all__ = [
    "RESIDUAL_NAMES",
    "SERIES",
    "STATUSES",
    "Array",
    "Command",
    "ControlSettings",
    "Controller",
    "Event",
    "Interrupted",
    "MeasurementNoise",
    "NullspaceFunction",
    "Run",
    "RunInfo",
    "RunOptions",
    "RunResult",
    "RunStatus",
    "SafetyPolicy",
    "Series",
    "SingularPolicy",
    "Sink",
    "Step",
    "StepBlock",
    "deferred_signals",
    "mvn_step",
    "records",
    "residual_names",
    "run",
]

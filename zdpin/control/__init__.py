"""The pseudoinverse-based minimum-velocity-norm (MVN) loop with position feedback (docs/theory.md#mvn-loop).

    θ̇ = X (ṙ_d + κ (r_d − f(θ))) + (I − X J) z,     X ≈ J⁺(θ)

At t_k = kτ the loop reads θ_k, computes J_k (and J̇_k when the solver needs it), uses the
solver's X_k, commands θ̇_k, steps θ_{k+1} = θ_k ⊕ τθ̇_k and lets the solver produce X_{k+1}.

:func:`mvn_step` is the pure step; :func:`run` is the loop over it. The loop buffers steps in
blocks; at the end of each block it computes the diagnostics of the whole block at once
(batched residuals, σ_min, manipulability, events) and hands the block to its sinks (recording,
progress, early stopping), which it never imports.

The package, one module per kind of thing:

- :mod:`~zdpin.control.options`: :class:`RunOptions` and the singularity policies;
- :mod:`~zdpin.control.records`: what a run produces and hands on (:class:`Step`, :class:`Event`,
  :class:`StepBlock`, :class:`RunInfo`, :class:`Sink`, :class:`RunResult`);
- :mod:`~zdpin.control.loop`: :func:`mvn_step` and :func:`run`;
- :mod:`~zdpin.control._flush`: the per-block diagnostics and events, and the end of a run.
"""

from __future__ import annotations

from zdpin.control.loop import NullspaceFunction, mvn_step, run
from zdpin.control.options import RunOptions, SingularPolicy
from zdpin.control.records import (
    RESIDUAL_NAMES,
    Array,
    Event,
    RunInfo,
    RunResult,
    Sink,
    Step,
    StepBlock,
    residual_names,
)

__all__ = [
    "RESIDUAL_NAMES",
    "Array",
    "Event",
    "NullspaceFunction",
    "RunInfo",
    "RunOptions",
    "RunResult",
    "SingularPolicy",
    "Sink",
    "Step",
    "StepBlock",
    "mvn_step",
    "residual_names",
    "run",
]

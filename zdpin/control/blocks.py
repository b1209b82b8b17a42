"""Block diagnostics and the end of a run: residuals, σ_min, events, running summary, result.

:class:`BlockDiagnostics` turns the commands of a block of ticks into a :class:`StepBlock` (batched
residuals, σ_min, manipulability, events), keeps the running summary, fills the result when it keeps
arrays, and hands the block to the sinks; :meth:`BlockDiagnostics.finish` ends a run.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from zdpin import diagnostics
from zdpin.control import records
from zdpin.control.controller import Command
from zdpin.control.options import RunOptions
from zdpin.control.records import Array, Event, RunResult, Sink, make_block, residual_names
from zdpin.errors import DivergenceError, ZdpinWarning
from zdpin.robot import Robot


class BlockDiagnostics:
    """What the loop carries from block to block: event state, running summary."""

    def __init__(self, robot: Robot, opts: RunOptions, solver: str) -> None:
        self.robot = robot
        self.opts = opts
        self.solver = solver
        self.lower, self.upper = robot.lower, robot.upper
        self.coord_names = _coordinate_names(robot)
        self.shapes = records.series_shapes(robot.nq, robot.nv, robot.m)
        self.unused: set[str] = set()  #: optional series the run does not produce (rows are their fill)
        self.outside = np.zeros(robot.nq, dtype=bool)
        self.worst = np.zeros(robot.nq)
        self.count = np.zeros(robot.nq, dtype=int)
        self.singular = False
        self.scaling = False
        self.events: list[Event] = []
        self.done = 0
        self.max_error = -math.inf
        self.max_error_t = math.nan
        self.final_error = math.nan
        self.singular_steps = 0
        self.damped_steps = 0
        self.scaled_steps = 0
        self.min_sigma = math.inf
        self.names = residual_names(opts.pinv_error)
        self.max_residual = dict.fromkeys(self.names, -math.inf)
        self.warned_limits = False
        self.damped_solver = False

    def flush(
        self,
        result: RunResult,
        qs: list[Array],
        cmds: list[Command],
        k0: int,
        t: Array,
        R: Array,
        V: Array,
        sinks: Sequence[Sink],
    ) -> None:
        """Diagnose the ticks k0 … k0 + len(cmds) − 1, keep them in the result, hand them to the sinks.

        Raises:
            DivergenceError: A step (not damped) whose estimate is no longer a right inverse; the
                block is kept up to the step before.
        """
        if not cmds:
            return
        cols: dict[str, Array] = {"q": np.array(qs[: len(cmds)])}
        for series in records.SERIES:
            if series.name in self.unused:  # e.g. a noise this run does not apply
                cols[series.name] = np.full((len(cmds), *self.shapes[series.width]), series.fill, dtype=series.dtype)
            elif series.source and series.source != "q":
                rows = [getattr(c, series.source) for c in cmds]
                cols[series.name] = records.series_column(series, rows, self.shapes[series.width])
        ticked = [(i, e) for i, c in enumerate(cmds) if c.events for e in c.events]
        J, X = np.array([c.J for c in cmds]), np.array([c.X for c in cmds])
        self.flush_columns(result, cols, J, X, ticked, k0, t, R, V, sinks)

    def flush_columns(
        self,
        result: RunResult,
        cols: dict[str, Array],
        J: Array | None,
        X: Array | None,
        ticked: list[tuple[int, Event]],
        k0: int,
        t: Array,
        R: Array,
        V: Array,
        sinks: Sequence[Sink],
        computed: dict[str, Array] | None = None,
    ) -> None:
        """:meth:`flush` from the block's columns (the series with a source, J, X) and the ticks' events.

        ``ticked`` pairs each controller event with the index of the tick in the block that made it.
        ``computed``: the residuals, ``sigma_min`` and ``manipulability`` already computed (by the
        compiled engine's block diagnostics; J and X are then not read).
        """
        if computed is None:
            assert J is not None and X is not None
            res = diagnostics.residuals(J, X, pinv_error=self.opts.pinv_error)
            residuals = {name: np.asarray(getattr(res, name)) for name in self.names}
        else:
            residuals = {name: computed[name] for name in self.names}
        failure = self._lost(k0, t, residuals["right_inverse"], cols["damped"])
        count = len(cols["q"])
        n = count if failure is None else failure.step - k0
        if n < count:  # keep only the steps before the estimate was lost
            J, ticked = None if J is None else J[:n], [(i, e) for i, e in ticked if i < n]
            residuals = {name: v[:n] for name, v in residuals.items()}
            cols = {name: v[:n] for name, v in cols.items()}
        if computed is None:
            assert J is not None
            cond = diagnostics.gram_conditioning(J)
            sigma_min, manipulability = cond.sigma_min, cond.manipulability
        else:
            sigma_min, manipulability = computed["sigma_min"][:n], computed["manipulability"][:n]
        err = np.linalg.norm(cols["eps"], axis=1)
        cols.update(t=t[:n], r_d=R[:n], rdot_d=V[:n], error_norm=err)
        cols.update(sigma_min=sigma_min, manipulability=manipulability)
        block = make_block(k0, residuals, self._block_events(k0, cols, [e for _, e in ticked]), cols)
        if self.opts.keep_arrays:
            sl = slice(k0, k0 + n)
            for name in (series.name for series in records.SERIES):
                getattr(result, name)[sl] = cols[name]
            for name, values in residuals.items():
                result.residuals[name][sl] = values
        self._summarise(k0, cols, residuals)
        for s in sinks:
            s.on_block(block)
        if failure is not None:
            raise failure

    def _lost(self, k0: int, t: Array, right_inverse: Array, damped: Array) -> DivergenceError | None:
        """The first undamped step whose estimate is no longer a right inverse (raised if it is the first)."""
        if self.damped_solver:  # a damped solver is no right inverse near a singularity, by design
            return None
        lost = ~(right_inverse <= self.opts.residual_limit) & ~damped
        if not np.any(lost):
            return None
        i = int(np.flatnonzero(lost)[0])
        failure = DivergenceError(
            f"solver {self.solver!r} diverged at step {k0 + i} (t = {t[i]:g} s): it lost the pseudoinverse, "
            f"||J X - I||_F = {right_inverse[i]:.3g} > {self.opts.residual_limit:g}",
            step=k0 + i,
            solver=self.solver,
        )
        if i == 0:
            raise failure
        return failure

    def _block_events(self, k0: int, cols: dict[str, Array], ticked: list[Event]) -> list[Event]:
        """The block's events: transitions found in its series, and the controller's own (first at a step)."""
        events = self._events(k0, cols["t"], cols["q"], cols["sigma_min"], cols["scale"])
        if not ticked:
            return events
        merged = sorted(ticked + events, key=lambda e: e.step)
        del self.events[len(self.events) - len(events) :]  # _events appended the block's own
        self.events.extend(merged)
        return merged

    def _summarise(self, k0: int, cols: dict[str, Array], residuals: dict[str, Array]) -> None:
        """Fold the block into the running summary."""
        err, sig = cols["error_norm"], cols["sigma_min"]
        self.done = k0 + err.size
        worst = int(np.argmax(err))
        if err[worst] > self.max_error:
            self.max_error, self.max_error_t = float(err[worst]), float(cols["t"][worst])
        self.final_error = float(err[-1])
        self.singular_steps += int(np.count_nonzero(sig < self.opts.singular_threshold))
        self.damped_steps += int(np.count_nonzero(cols["damped"]))
        self.scaled_steps += int(np.count_nonzero(cols["scale"] < 1.0))
        self.min_sigma = min(self.min_sigma, float(np.min(sig)))
        for name, values in residuals.items():
            self.max_residual[name] = max(self.max_residual[name], float(np.max(values)))

    def _events(self, k0: int, t: Array, Q: Array, sig: Array, scale: Array) -> list[Event]:
        events: list[Event] = []
        thr = self.opts.singular_threshold
        # near-singularity entered / left
        below = sig < thr
        for i in _transitions(self.singular, below):
            entering = bool(below[i])
            events.append(
                Event(
                    k0 + i,
                    float(t[i]),
                    "singular-enter" if entering else "singular-exit",
                    f"sigma_min(J) = {sig[i]:.3g} {'<' if entering else '>='} {thr:g}",
                )
            )
        self.singular = bool(below[-1])
        # velocity scaling started / stopped
        scaled = scale < 1.0
        for i in _transitions(self.scaling, scaled):
            kind = "velocity-scaled" if scaled[i] else "velocity-unscaled"
            events.append(Event(k0 + i, float(t[i]), kind, f"joint velocity command scaled by {scale[i]:.3g}"))
        self.scaling = bool(scaled[-1])
        # joint limits left / re-entered (the common case, every joint inside before and now, in 3 passes)
        if np.any(self.outside) or not np.all((self.lower <= Q) & (self.upper >= Q)):
            excess = self.robot.limit_violations(Q)
            out = excess > 0
            self.count += np.count_nonzero(out, axis=0)
            self.worst = np.maximum(self.worst, excess.max(axis=0))
            for j in np.flatnonzero(np.any(out, axis=0) | self.outside):
                name = self.coord_names[j]
                for i in _transitions(bool(self.outside[j]), out[:, j]):
                    kind = "limit-exit" if out[i, j] else "limit-enter"
                    verb = "left" if out[i, j] else "returned within"
                    events.append(Event(k0 + i, float(t[i]), kind, f"joint {name} {verb} its limits"))
                    if out[i, j] and not self.warned_limits:
                        self.warned_limits = True
                        warnings.warn(
                            f"joint {name} left its URDF limits [{self.lower[j]:.4g}, {self.upper[j]:.4g}] "
                            f"at t = {t[i]:g} s",
                            ZdpinWarning,
                            stacklevel=4,
                        )
            self.outside = out[-1].copy()
        if any(e.kind == "singular-enter" for e in events) and not any(e.kind == "singular-enter" for e in self.events):
            warnings.warn(
                f"near singularity: sigma_min(J) fell below {thr:g} at t = "
                f"{next(e.t for e in events if e.kind == 'singular-enter'):g} s ({self.opts.on_singular})",
                ZdpinWarning,
                stacklevel=4,
            )
        self.events.extend(events)
        return events


def _transitions(previous: bool, flags: Array) -> Array:
    """Indices where a boolean series changes value, given its value before the series."""
    padded = np.concatenate([[previous], flags])
    return np.flatnonzero(padded[1:] != padded[:-1])


def _coordinate_names(robot: Robot) -> list[str]:
    names = [""] * robot.nq
    for j in range(1, robot.model.njoints):
        joint = robot.model.joints[j]
        for c in range(joint.nq):
            names[joint.idx_q + c] = robot.model.names[j] + (f"[{c}]" if joint.nq > 1 else "")
    return names


def finish(result: RunResult, state: BlockDiagnostics, wall: float, start: float, sinks: Sequence[Sink]) -> None:
    """Fill the result's summary from the running state and end every sink (each gets to close).

    ``wall`` is the run's time so far [s] and ``start`` its start-up (before the first step).

    Raises:
        The first exception a sink raised in ``on_end``, when the run was otherwise ``ok``.
    """
    n = state.done
    if result.t.size and n < result.t.size:  # a run that stopped: keep only the steps done
        for name in (series.name for series in records.SERIES):
            setattr(result, name, getattr(result, name)[:n])
        result.residuals = {k: v[:n] for k, v in result.residuals.items()}
    result.steps_done = n
    result.events = state.events
    result.max_error = state.max_error if n else math.nan
    result.max_error_t = state.max_error_t if n else math.nan
    result.final_error = state.final_error
    result.wall_time_s = wall
    result.start_time_s = min(start, wall)
    result.singular_steps = state.singular_steps
    result.damped_steps = state.damped_steps
    result.scaled_steps = state.scaled_steps
    result.min_sigma = state.min_sigma if n else math.nan
    result.max_residual = {k: (v if n else math.nan) for k, v in state.max_residual.items()}
    result.limit_violations = {
        state.coord_names[j]: {"count": int(state.count[j]), "worst_excess": float(state.worst[j])}
        for j in np.flatnonzero(state.count)
    }
    first_error: BaseException | None = None
    for s in sinks:
        try:
            s.on_end(result)
        except Exception as exc:  # every sink gets to close; the first failure is raised after
            first_error = first_error or exc
    if first_error is not None and result.status in ("ok", "tracking-lost"):
        raise first_error

""":class:`CompiledTick`: the kernel's tick with its state, one call per control period (or per block).

This is what a controller holds for ``engine="numba"``: built from a robot, a solver and the
tick's settings, with ``reset(q)`` and ``step(q, r_d, rdot_d)`` at a measured configuration. It
hides the state vector, Pinocchio's calls and the J̇ hand-offs of :mod:`zdpin.kernels.tick`; the
command is :attr:`qdot` (a view, valid until the next step) and each step's row of the block
buffer holds the rest (``row()``); :meth:`diagnostics` gives the block's residuals and σ.
:meth:`run_ticks` runs a block of a run, in one call where the kernels compute the Jacobian
(:mod:`zdpin.kernels.chain`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError
from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels.chain import pack, run_block
from zdpin.kernels.diagnostics import COLUMNS, block_diagnostics
from zdpin.kernels.models import model_for
from zdpin.kernels.tick import TickSettings, advance, allocate, buffer, correct, start, tick, tick_at, view
from zdpin.robot import Robot
from zdpin.solvers import Solver

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Joints for which Pinocchio's q ⊕ v is q + v (one coordinate each, the same floating-point sum).
_ADDITIVE = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
}


def entry_point(kernel: Any, *args: np.ndarray) -> Callable[..., Any]:
    """The machine code of a kernel for these arguments' types, callable without numba's type dispatch.

    A numba dispatcher types every argument on every call (``typeof``, ~0.04 µs an array) to pick the
    compiled version; the version for the types of ``args`` (compiled, or loaded from the cache, now)
    skips that. It must only be called with arguments of exactly these types (dtype, dimensions,
    layout): it does not check them. ``kernel`` itself where any argument is not C-contiguous.
    """
    if not all(a.flags.c_contiguous for a in args):
        return kernel
    entry: Callable[..., Any] = kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))
    return entry


def additive_chain(robot: Robot) -> bool:
    """Whether every joint of the robot integrates as q + v (revolute about an axis, prismatic)."""
    return all(robot.model.joints[j].shortname() in _ADDITIVE for j in range(1, robot.model.njoints))


class CompiledTick:
    """One MVN tick per call on the kernels (``docs/theory.md#mvn-loop``).

    Args:
        robot: The arm (its own Pinocchio data is used).
        solver: The pseudoinverse model (its kernel model from :func:`~zdpin.kernels.model_for`;
            ``reset`` uses its ``reset`` for X_0).
        settings: The tick's settings (``steps``: the last sample; a controller without an end
            gives a large number).
        block: Rows of the block buffer: :meth:`step` refuses to go past it until :meth:`diagnostics`
            (or :meth:`new_block`) starts a new block.
        integrate: Whether :meth:`run_ticks` lets the tick step q ← q + τθ̇ itself instead of calling
            Pinocchio's ``integrate`` (the same sums, bit for bit, ~0.3 µs less per step; revolute
            and prismatic chains only). ``None``: whenever the chain allows it.

    Raises:
        ConfigError: A solver without a kernel, settings that do not fit the robot, or
            ``integrate=True`` on a chain with other joints (e.g. continuous ones).
    """

    def __init__(
        self, robot: Robot, solver: Solver, settings: TickSettings, block: int = 1000, integrate: bool | None = None
    ) -> None:
        if settings.eps_given != (robot.task == "pose"):
            raise ConfigError(f"settings.eps_given must be {robot.task == 'pose'} for the {robot.task} task")
        if settings.integrate:
            raise ConfigError("settings.integrate: a CompiledTick integrates in run_ticks only (integrate=True)")
        additive = additive_chain(robot)
        if integrate and not additive:
            raise ConfigError(
                "integrate=True needs a chain of revolute/prismatic joints (q + v); "
                f"{robot.name or robot.urdf_path.name} has others: use integrate=None or False"
            )
        #: Whether :meth:`run_ticks` integrates in the tick (else by Pinocchio).
        self.integrates = additive if integrate is None else integrate
        self.robot, self.solver, self.settings, self.block = robot, solver, settings, block
        self.layout = L.BufferLayout(robot.nq, robot.nv, robot.m)
        self.S = allocate(model_for(solver), self.layout, settings, block)
        self.buf = buffer(self.S)
        nv = robot.nv
        self.qdot = view(self.S, L.O_V, nv)  #: θ̇_k after :meth:`step` (a view into the state)
        self._dq = view(self.S, L.O_DQ, nv)
        self.dq = self._dq  #: τθ̇_k after :meth:`step` (a view: q ⊕ dq is the next configuration)
        self._z = view(self.S, L.O_Z, nv)
        self._q = view(self.S, L.O_Q, robot.nq)  # q for run_ticks' in-kernel integrate
        self._row_q = self.layout.columns["q"][0]
        self._r0 = self.layout.columns["r_d"][0]
        self._v0 = self.layout.columns["rdot_d"][0]
        self._diag = np.zeros((block, len(COLUMNS)))
        self._model, self._data, self._fid = robot.model, robot.data, robot.frame_id
        self._pose = robot.task == "pose"
        self._position = self._data.oMf[self._fid].translation  # live views, refreshed by every Jacobian
        self._rotation = self._data.oMf[self._fid].rotation
        self._tick: Callable[..., int] | None = None  # tick's entry point for run_ticks' argument types
        # the chain for the in-kernel frame Jacobian (kernels.chain): position tasks without a
        # null-space objective run whole blocks in one call where q + v is Pinocchio's integrate
        self._chain = pack(robot.model, robot.frame_id) if self.integrates and not self._pose else None
        self._J6 = np.zeros((6, nv))
        self._Jd6 = np.zeros((6, nv))
        self._fe = np.zeros(12)
        self._block: Callable[..., tuple[int, int]] | None = None  # run_block's entry point

    def load(self, progress: bool | None = False, *, stepping: bool = False) -> None:
        """Load now the kernels a run calls, or with ``stepping`` those :meth:`step` calls.

        A run's: ``tick``, ``block_diagnostics`` and ``run_block`` (else ``correct`` and ``advance``
        where its update needs them); :meth:`step`'s: ``tick_at``, and those two where needed.

        Numba loads their machine code from its cache on the first call (about 0.5 s in a new
        process: numba's own set-up, then each kernel) or compiles it (20–50 s) where the cache has
        none, with a progress bar unless ``progress`` is False. A run calls this before its first
        step so that the start-up is not counted in its steps, a controller at its first reset so
        that its first tick is on time: numba's first typing of an array also imports ``numpy.ma``
        (it checks for masked arrays), 50 ms of a controller's first tick until it was done here.
        """
        import numpy.ma  # noqa: F401 (see above)

        from zdpin.kernels.warmup import compile_entry_points

        hand_offs = (("correct",) if self.settings.second_order else ()) + (
            ("advance",) if self.solver.needs_jdot else ()
        )  # what a tick's codes call for (run_block computes J̇ itself)
        if stepping:
            names = ("tick_at", *hand_offs)
        else:
            names = ("tick", "block_diagnostics", *(("run_block",) if self._chain is not None else hand_offs))
        compile_entry_points(names, progress=progress)

    @property
    def rows(self) -> int:
        """Steps written in the current block."""
        return int(self.S[L.ROW])

    @property
    def reanchored(self) -> bool:
        """Whether the last step restarted the model from J_k⁺ (``settings.reanchor_every``)."""
        return bool(self.S[L.REANCHORED])

    @property
    def residual(self) -> float:
        """‖J X − I‖_F of the last residual check (``settings.residual_every``)."""
        return float(self.S[L.RES])

    @property
    def damping(self) -> bool:
        """Whether the damped fallback is in force."""
        return bool(self.S[L.DAMPING])

    def reset(self, q: np.ndarray, X0: np.ndarray | None = None) -> None:
        """Start at configuration q: X_0 = the solver's reset (J_0⁺ by default) or ``X0``."""
        robot = self.robot
        J0 = pin.computeFrameJacobian(robot.model, robot.data, q, robot.frame_id, _LWA)[: robot.m]
        start(self.S, self.solver.reset(J0) if X0 is None else X0, J0)

    def step(
        self,
        q: np.ndarray,
        r_d: np.ndarray,
        rdot_d: np.ndarray,
        z: np.ndarray | Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None = None,
        t: float = 0.0,
    ) -> int:
        """One tick at the (measured) configuration q; returns the tick's code.

        Args:
            q: θ_k (nq).
            r_d: r_d(t_k) (m).
            rdot_d: The feed-forward (m): ṙ_d(t_k), or the displacement rate.
            z: The null-space objective's vector (nv), when the settings say ``nullspace``, or the
                objective z(q, t, J) itself (called with this tick's task Jacobian).
            t: t_k [s], for a callable ``z``.

        Returns:
            ``L.OK``, ``L.LAST_STEP`` (sample N: no update), ``L.DIVERGED``, ``L.SINGULAR`` or
            ``L.LOST`` (the residual check failed: :attr:`residual`); the command is :attr:`qdot`
            (and the step's row of :attr:`buf`), and ``next_q()`` integrates it.

        Raises:
            ConfigError: The block buffer is full (call :meth:`diagnostics` or :meth:`new_block`).
        """
        S = self.S
        if S[L.ROW] >= self.block:
            raise ConfigError(f"the block buffer is full ({self.block} rows): call diagnostics() or new_block()")
        J6 = pin.computeFrameJacobian(self._model, self._data, q, self._fid, _LWA)
        if z is not None:
            self._z[:] = z(q, t, J6[: self.robot.m]) if callable(z) else z
        fe = np.concatenate((self._position, pin.log3(self._rotation))) if self._pose else self._position
        code = tick_at(S, J6, fe, q, r_d, rdot_d)
        if code:
            while code == L.NEED_CORRECTION:
                code = correct(S, self._jdot(q), q)
            if code == L.NEED_JDOT:
                advance(S, self._jdot(q), q)
                code = L.OK
        return int(code)

    def fill_block(self, r_d: np.ndarray, rdot_d: np.ndarray) -> None:
        """Start a new block with the rows' r_d and feed-forward written in (for :meth:`run_ticks`)."""
        n = len(r_d)
        if n > self.block:
            raise ConfigError(f"{n} ticks do not fit the block buffer ({self.block} rows)")
        self.S[L.ROW] = 0.0
        (r0, m), (v0, _) = self.layout.columns["r_d"], self.layout.columns["rdot_d"]
        self.buf[:n, r0 : r0 + m] = r_d
        self.buf[:n, v0 : v0 + m] = rdot_d

    def run_ticks(
        self,
        q: np.ndarray,
        i: int,
        count: int,
        t: np.ndarray,
        integrate_last: bool,
        z: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None = None,
    ) -> tuple[np.ndarray, int, int, float]:
        """Ticks i … count − 1 of a block filled by :meth:`fill_block`, q ⊕ τθ̇ between them.

        Stops after the first tick whose code is not OK, that changed the damping flag or that
        re-anchored, and returns (its q, its index, its code, the damping flag before it); q is not
        yet integrated past it. Otherwise returns (the next q, count, 0, 0.0); q is integrated past
        the block's last tick only with ``integrate_last``. The q ⊕ τθ̇ is Pinocchio's ``integrate``,
        or the tick's own q + τθ̇ when :attr:`integrates`.
        """
        if not self.integrates:
            return self._run_ticks(q, i, count, t, integrate_last, z)
        S, qk = self.S, self._q
        qk[:] = q
        S[L.INTEG] = 1.0  # the tick adds τθ̇ to qk after its update
        try:
            if z is None and self._chain is not None:
                k, code, before = self._run_block(i, count)
            else:
                _, k, code, before = self._run_ticks(qk, i, count, t, False, z)
        finally:
            S[L.INTEG] = 0.0
        if (k < count and code == L.OK) or (k == count and not integrate_last):  # undo the tick's own step
            first = self._row_q
            row = int(S[L.ROW]) - 1
            qk[:] = self.buf[row, first : first + self.robot.nq]
        return qk.copy(), k, code, before

    def _run_block(self, i: int, count: int) -> tuple[int, int, float]:
        """:meth:`run_ticks` from tick i on in one compiled call (:func:`~zdpin.kernels.chain.run_block`).

        q is S's "q" region, stepped by the tick; the kernel does the J̇ hand-offs too. Returns
        (the tick it stopped at, its code, the damping flag before it), or (count, 0, 0.0).
        """
        S, C, qk, J6, fe, Jd6 = self.S, self._chain, self._q, self._J6, self._fe, self._Jd6
        assert C is not None
        block = self._block
        if block is None:
            block = self._block = entry_point(run_block, S, C, qk, np.int64(i), np.int64(count), J6, fe, Jd6)
        damping = float(S[L.DAMPING])  # the flag before the tick it stops at: no tick before it changed it
        k, code = block(S, C, qk, i, count, J6, fe, Jd6)
        return (count, 0, 0.0) if k == count else (k, int(code), damping)

    def _run_ticks(
        self,
        q: np.ndarray,
        i: int,
        count: int,
        t: np.ndarray,
        integrate_last: bool,
        z: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None,
    ) -> tuple[np.ndarray, int, int, float]:
        """:meth:`run_ticks` with Pinocchio's integrate (none at all while ``S[INTEG]``: the tick's)."""
        S, m, dmp, rea = self.S, self.robot.m, L.DAMPING, L.REANCHORED
        jac, integ, model, data, fid, lwa = (
            pin.computeFrameJacobian,
            pin.integrate,
            self._model,
            self._data,
            self._fid,
            _LWA,
        )
        position, rotation, pose, dq, zview = self._position, self._rotation, self._pose, self._dq, self._z
        finish, last = self._finish, count - 1
        # the compiled tick called past numba's per-call type dispatch (~0.17 µs a step) where q has the
        # type it was resolved for: a writable C-contiguous float64 vector, as Pinocchio's integrate returns
        direct = q.dtype == np.float64 and q.ndim == 1 and q.flags.c_contiguous and q.flags.writeable
        tick_ = self._tick if direct else tick
        plain = z is None and not pose
        in_kernel = S[L.INTEG] != 0.0
        flags = S.data  # a memoryview: its items are Python floats, half the cost of S[i] in the loop
        damping = flags[dmp]
        for k in range(i, count):
            J6 = jac(model, data, q, fid, lwa)
            if tick_ is None:
                tick_ = self._tick = entry_point(tick, S, J6, position, q)
            if plain:  # position task, no null space: the common case
                code = tick_(S, J6, position, q)
            else:
                if z is not None:
                    zview[:] = z(q, float(t[k]), J6[:m])
                code = tick_(S, J6, np.concatenate((position, pin.log3(rotation))) if pose else position, q)
            if code:
                code = finish(code, q)
            if code or flags[dmp] != damping or flags[rea]:
                return q, k, int(code), float(damping)
            if not in_kernel and (k < last or integrate_last):
                q = integ(model, q, dq)
        return q, count, 0, 0.0

    def _finish(self, code: int, q: np.ndarray) -> int:
        """The J̇ hand-offs after a tick's code (second-order correction, J̇-known update)."""
        while code == L.NEED_CORRECTION:
            code = correct(self.S, self._jdot(q), q)
        if code == L.NEED_JDOT:
            advance(self.S, self._jdot(q), q)
            code = L.OK
        return int(code)

    def next_q(self, q: np.ndarray) -> np.ndarray:
        """θ_k ⊕ τθ̇_k by Pinocchio's ``integrate`` (after :meth:`step` at q)."""
        return np.asarray(pin.integrate(self._model, q, self._dq))

    def rows_of(self, name: str) -> list[np.ndarray]:
        """One view per buffer row of a field (J as m × nv, X as nv × m, scalars as 0-d arrays)."""
        first, size = self.layout.columns[name]
        shapes: dict[str, tuple[int, ...]] = {"J": (self.robot.m, self.robot.nv), "X": (self.robot.nv, self.robot.m)}
        shape = shapes.get(name, (size,) if size > 1 else ())
        return [self.buf[i, first : first + size].reshape(shape) for i in range(self.block)]

    def row(self, name: str) -> np.ndarray:
        """The last step's value of a buffer field (``q``, ``qdot``, ``f``, ``eps``, ``J``, ``X``, ``scale``, …)."""
        n = int(self.S[L.ROW])
        if n == 0:
            raise ConfigError("no step in this block yet")
        return self.layout.view(self.buf, name, n)[n - 1]

    def diagnostics(self, pinv_error: bool = False) -> dict[str, np.ndarray]:
        """The current block's diagnostics (names of :data:`~zdpin.kernels.diagnostics.COLUMNS`), then a new block."""
        n = int(self.S[L.ROW])
        block_diagnostics(self.S, n, pinv_error, self._diag)
        out = {name: self._diag[:n, i].copy() for i, name in enumerate(COLUMNS)}
        self.new_block()
        return out

    def new_block(self) -> None:
        """Start writing the block buffer from its first row again."""
        self.S[L.ROW] = 0.0

    def _jdot(self, q: np.ndarray) -> np.ndarray:
        model, data, fid = self._model, self._data, self._fid
        pin.computeJointJacobiansTimeVariation(model, data, q, self.qdot)
        pin.updateFramePlacement(model, data, fid)
        return np.asarray(pin.getFrameJacobianTimeVariation(model, data, fid, _LWA))

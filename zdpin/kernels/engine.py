""":class:`CompiledTick`: the kernel's tick with its state, one call per control period.

This is what a controller holds for ``engine="numba"``: built from a robot, a solver and the
tick's settings, with ``reset(q)`` and ``step(q, r_d, rdot_d)`` at a measured configuration. It
hides the state vector, Pinocchio's calls and the J̇ hand-offs of :mod:`zdpin.kernels.tick`; the
command is :attr:`qdot` (a view, valid until the next step) and each step's row of the block
buffer holds the rest (``row()``); :meth:`diagnostics` gives the block's residuals and σ.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError
from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels.diagnostics import COLUMNS, block_diagnostics
from zdpin.kernels.models import model_for
from zdpin.kernels.tick import TickSettings, advance, allocate, buffer, correct, start, tick_at, view
from zdpin.robot import Robot
from zdpin.solvers import Solver

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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

    Raises:
        ConfigError: A solver without a kernel, settings that do not fit the robot.
    """

    def __init__(self, robot: Robot, solver: Solver, settings: TickSettings, block: int = 1000) -> None:
        if settings.eps_given != (robot.task == "pose"):
            raise ConfigError(f"settings.eps_given must be {robot.task == 'pose'} for the {robot.task} task")
        self.robot, self.solver, self.settings, self.block = robot, solver, settings, block
        self.layout = L.BufferLayout(robot.nq, robot.nv, robot.m)
        self.S = allocate(model_for(solver), self.layout, settings, block)
        self.buf = buffer(self.S)
        nv = robot.nv
        self.qdot = view(self.S, L.O_V, nv)  #: θ̇_k after :meth:`step` (a view into the state)
        self._dq = view(self.S, L.O_DQ, nv)
        self._z = view(self.S, L.O_Z, nv)
        self._r0 = self.layout.columns["r_d"][0]
        self._v0 = self.layout.columns["rdot_d"][0]
        self._diag = np.zeros((block, len(COLUMNS)))
        self._model, self._data, self._fid = robot.model, robot.data, robot.frame_id
        self._pose = robot.task == "pose"
        self._position = self._data.oMf[self._fid].translation  # live views, refreshed by every Jacobian
        self._rotation = self._data.oMf[self._fid].rotation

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

    def step(self, q: np.ndarray, r_d: np.ndarray, rdot_d: np.ndarray, z: np.ndarray | None = None) -> int:
        """One tick at the (measured) configuration q; returns the tick's code.

        Args:
            q: θ_k (nq).
            r_d: r_d(t_k) (m).
            rdot_d: The feed-forward (m): ṙ_d(t_k), or the displacement rate.
            z: The null-space objective's vector (nv), when the settings say ``nullspace``.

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
        if z is not None:
            self._z[:] = z
        J6 = pin.computeFrameJacobian(self._model, self._data, q, self._fid, _LWA)
        fe = np.concatenate((self._position, pin.log3(self._rotation))) if self._pose else self._position
        code = tick_at(S, J6, fe, q, r_d, rdot_d)
        if code:
            while code == L.NEED_CORRECTION:
                code = correct(S, self._jdot(q), q)
            if code == L.NEED_JDOT:
                advance(S, self._jdot(q), q)
                code = L.OK
        return int(code)

    def next_q(self, q: np.ndarray) -> np.ndarray:
        """θ_k ⊕ τθ̇_k by Pinocchio's ``integrate`` (after :meth:`step` at q)."""
        return np.asarray(pin.integrate(self._model, q, self._dq))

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

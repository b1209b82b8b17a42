"""Pseudoinverse solvers: one interface, one class per model, a name registry.

>>> from zdpin.solvers import make_solver
>>> s = make_solver("tdtzd-u", tau=1e-3, h=0.3)      # or gamma=300.0 instead of h
>>> X0 = s.reset(J0)                                  # X_0 = J_0⁺  # doctest: +SKIP
>>> X_k = s.estimate(J_k); X_next = s.step(J_k, None)  # doctest: +SKIP

The chapter's models live in :mod:`zdpin.solvers.zd` (``ctzd``, ``edtzd-k``, ``edtzd-u``,
``tdtzd-k``, ``tdtzd-u``, ``newton``), the baselines and the library's own models in
:mod:`zdpin.solvers.baselines` (``pinv``, ``dls``, ``gd``, ``zd-mp-k``, ``zd-mp-u``), the ZeaD
family (``zead4-k`` … ``zead7-u``, and any formula given as coefficients) in
:mod:`zdpin.solvers.zead`, checked by :mod:`zdpin.solvers.formulas`.
"""

from __future__ import annotations

from zdpin.solvers.base import (
    FIXED_POINTS,
    History,
    Solver,
    SolverTraits,
    StepSize,
    format_solvers,
    make_solver,
    register,
    solver_class,
    solver_descriptions,
    solver_names,
    unregister,
)
from zdpin.solvers.baselines import DLS, GD, Pinv, ZDMPKnown, ZDMPUnknown
from zdpin.solvers.formulas import FORMULAS, ZeaDFormula, backward_difference, four_instant
from zdpin.solvers.zd import CTZD, EDTZDKnown, EDTZDUnknown, Newton, TDTZDKnown, TDTZDUnknown
from zdpin.solvers.zead import ZeaD, ZeaDKnown, ZeaDUnknown

__all__ = [
    "CTZD",
    "DLS",
    "FIXED_POINTS",
    "FORMULAS",
    "GD",
    "EDTZDKnown",
    "EDTZDUnknown",
    "History",
    "Newton",
    "Pinv",
    "Solver",
    "SolverTraits",
    "StepSize",
    "TDTZDKnown",
    "TDTZDUnknown",
    "ZDMPKnown",
    "ZDMPUnknown",
    "ZeaD",
    "ZeaDFormula",
    "ZeaDKnown",
    "ZeaDUnknown",
    "backward_difference",
    "format_solvers",
    "four_instant",
    "make_solver",
    "register",
    "solver_class",
    "solver_descriptions",
    "solver_names",
    "unregister",
]

"""The naive virtual-mass QP: a fresh ``MathematicalProgram`` every tick
(tests cross-check the fast path against it; the bench measures the
speed-up against it). Production code does not import this module.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

from exo_drake.control.blocks.qp_formulation import (QpSolution, drake_options,
                                                     solve_with_drake)
from exo_drake.control.blocks.qp_problem import NJ, NQ, QpProblem


def solve_rebuilt(problem: QpProblem, *,
                  options: SolverOptions | None = None) -> QpSolution:
    """A fresh MathematicalProgram for this one problem (eqs. 22-27 over
    x = [q̈, τ_motor]), solved with Drake's OsqpSolver."""
    prog = MathematicalProgram()
    qdd = prog.NewContinuousVariables(NQ, "qdd")
    tau = prog.NewContinuousVariables(NJ, "tau_motor")
    x = np.concatenate([qdd, tau])
    prog.AddQuadraticErrorCost(np.eye(NQ), problem.qdd_star, qdd)
    prog.AddLinearEqualityConstraint(problem.A_eq, problem.b_eq, x)
    prog.AddBoundingBoxConstraint(problem.qdd_lo, problem.qdd_hi, qdd[1:])
    prog.AddBoundingBoxConstraint(-problem.tau_lim, problem.tau_lim, tau)
    return solve_with_drake(OsqpSolver(), prog, x,
                            options if options is not None else
                            drake_options())


class RebuiltSolver:
    """:func:`solve_rebuilt` behind the solver interface of
    :class:`~exo_drake.control.blocks.qp_formulation.VirtualMassQpSolver` (give an
    instance as the controller's ``solver``): no closed-form shortcut, no
    warm start."""

    solver = "rebuilt"
    takes_closed_form = False

    def __init__(self) -> None:
        self._problem: QpProblem | None = None
        self._options = drake_options()
        self.last_path = ""

    def update(self, p: QpProblem) -> None:
        self._problem = p

    def solve(self) -> QpSolution:
        self.last_path = "rebuilt"
        return solve_rebuilt(self._problem, options=self._options)

    def reset_warm_start(self) -> None:
        """Nothing to drop: every solve starts from scratch."""

    def closed_form_tick(self) -> None:  # pragma: no cover - never called
        raise AssertionError("RebuiltSolver takes no closed-form ticks")

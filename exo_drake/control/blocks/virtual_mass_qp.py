"""Virtual-mass controller (eq. 21) and the constrained QP (eqs. 22-27):
one tick, and the LeafSystem that runs it.

:class:`VirtualMassController` owns the formulation built once
(:class:`~exo_drake.control.blocks.qp_formulation.VirtualMassQpSolver`) and
completes a tick from the compiled :func:`~exo_drake.control.blocks.qp_problem.qp_step`:
the solver only when the closed-form point is not the solution, then
:func:`~exo_drake.control.blocks.qp_problem.finish_core`. The LeafSystem and
the fused WECC tick both call :meth:`VirtualMassController.complete`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import Context, DiscreteValues

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.control.blocks.qp_formulation import (SOLVERS, QpSolution,
                                                     VirtualMassQpSolver)
from exo_drake.control.blocks.qp_problem import (INVALID, NEED_QP, NJ, NQ,
                                                 R_FAULT, R_FLAGS, R_QDD,
                                                 R_QDS, R_STATUS, R_TAU,
                                                 RESULT_SIZE, SWITCH, QpConfig,
                                                 QpStatus, qp_finish, qp_tick,
                                                 relax_speed_box, step_problem)
from exo_drake.control.blocks.stance_dynamics import TickDynamics
from exo_drake.config.params import ExoParams
from exo_drake.ports import Fault

_EYE, _Z5, _Z4 = np.eye(NQ), np.zeros(NQ), np.zeros(NJ)


class QpTickResult(NamedTuple):
    tau: np.ndarray        # 4, the command (clipped)
    qdd: np.ndarray        # 5, the QP's q̈ (0 after a failure)
    qdd_star: np.ndarray   # 5, eq. 21
    status: QpStatus
    fault: int


def make_solver(solver):
    """A solver from its name ("osqp", "drake") or the object itself."""
    if isinstance(solver, str):
        if solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {SOLVERS}, "
                             f"got {solver!r}")
        return VirtualMassQpSolver(solver=solver)
    for attr in ("update", "solve", "reset_warm_start", "closed_form_tick",
                 "takes_closed_form"):
        if not hasattr(solver, attr):
            raise ValueError(f"solver: {type(solver).__name__} has no "
                             f"{attr!r} (the VirtualMassQpSolver interface)")
    return solver


class VirtualMassController:
    """Eq. 21 + the QP of eqs. 22-27 + the safe command, one tick at a time
    (module docstring). Pure apart from the solver's warm start."""

    def __init__(self, cfg: QpConfig, *, solver="osqp") -> None:
        self.cfg = cfg
        self.qp = make_solver(solver)
        self.closed_form = bool(self.qp.takes_closed_form)
        self.last_solution: QpSolution | None = None
        self._step = qp_tick.entry()     # compile / load the kernels now
        self._finish = qp_finish.entry()

    @property
    def kind(self) -> str:
        return self.qp.solver

    def tick(self, valid: bool, state: int, prev_state: int, M, b, g,
             tau_int, tau_des, v, tau_f) -> np.ndarray:
        """One tick: the result vector (:data:`~exo_drake.control.
        qp_problem.RESULT_SIZE`: τ, q̈, q̈*, status, fault, flags)."""
        step = self._step(self.cfg, valid, state, prev_state, M, b, g,
                          tau_int, tau_des, v, tau_f, self.closed_form)
        res = self.complete(step)
        return step[:RESULT_SIZE] if res is None else res

    def complete(self, step: np.ndarray) -> np.ndarray | None:
        """Finish a tick from the compiled step's output (``qp_step``):
        the warm start dropped on invalid inputs or a gait-state switch;
        None when the step's result stands (closed-form point, safe zero
        command), else the solver's result after the safe command on
        failure and the final clip. A problem infeasible only because a
        joint is already beyond q̇_max is solved once more with that joint
        braking as hard as the torque limits allow
        (:func:`~exo_drake.control.blocks.qp_problem.relax_speed_box`,
        ``Fault.SPEED_LIMITED``) before the safe command is used."""
        flags = int(step[R_FLAGS])
        qp = self.qp
        if flags & INVALID:
            qp.reset_warm_start()
            return None
        if flags & SWITCH:
            qp.reset_warm_start()
        if not flags & NEED_QP:
            qp.closed_form_tick()
            return None
        problem = step_problem(step)
        qp.update(problem)
        sol = self.last_solution = qp.solve()
        relaxed = False
        if not sol.success:
            qp.reset_warm_start()
            braking = relax_speed_box(problem)
            if braking is not None:   # eq. 27 infeasible: brake instead
                qp.update(braking)
                sol = self.last_solution = qp.solve()
                relaxed = sol.success
                if not sol.success:
                    qp.reset_warm_start()
        res = self._finish(step, sol.success, int(sol.status), sol.x)
        if relaxed:
            res[R_FAULT] = float(int(res[R_FAULT]) | Fault.SPEED_LIMITED)
        return res

    def compute(self, dyn, tau_int, tau_des, v, tau_f,
                prev_state: int) -> QpTickResult:
        """:meth:`tick` on a :class:`TickDynamics` (anything else: invalid
        input)."""
        def f(x):
            return np.asarray(x, dtype=float)

        valid, state, M, b, g = dynamics_args(dyn)
        r = self.tick(valid, state, int(prev_state), M, b, g, f(tau_int),
                      f(tau_des), f(v), f(tau_f))
        return QpTickResult(r[R_TAU].copy(), r[R_QDD].copy(),
                            r[R_QDS].copy(), QpStatus(int(r[R_STATUS])),
                            int(r[R_FAULT]))


def dynamics_args(dyn) -> tuple:
    """(valid, gait state, M, b, g of the current model) of a
    :class:`TickDynamics`; (False, −1, I, 0, 0) for anything else."""
    if not isinstance(dyn, TickDynamics):
        return False, -1, _EYE, _Z5, _Z5
    c = dyn.current
    return dyn.valid, int(dyn.gait_state), c.M, c.b, c.g


class VirtualMassQP(ExoLeafSystem):
    """Eq. 21 and the QP of eqs. 22-27 -> motor torque (see module doc).

    .. pydrake_system::

        name: VirtualMassQP
        input_ports:
        - dynamics
        - tau_int_estimate
        - tau_int_desired
        - v
        - tau_friction
        output_ports:
        - motor_torque
        - qdd_command
        - qdd_desired
        - solver_status
        - fault

    Input ports:
        dynamics (abstract): :class:`TickDynamics` (current M, b, g, state).
        tau_int_estimate (5), tau_int_desired (5) [Nm].
        v (5): [θ̇0, LH, LK, RH, RK] rates [rad/s].
        tau_friction (4): friction compensation (eq. 11) [Nm].
    Output ports (discrete state, zero-order hold between ticks):
        motor_torque (4) [Nm], qdd_command (5) (the QP's q̈, 0 after a
        failure), qdd_desired (5) (q̈* of eq. 21), solver_status (1)
        (:class:`QpStatus`), fault (1) (Fault bits).

    Args:
        params: limits, drive, virtual masses, control period.
        solver: "osqp" (persistent warm-started workspace), "drake"
            (:mod:`exo_drake.control.blocks.qp_formulation`) or a solver object.
        include_rotor_inertia: add I_r on the joint diagonal of eq. 24.
    """

    def __init__(self, params: ExoParams, *, solver="osqp",
                 include_rotor_inertia: bool = True) -> None:
        super().__init__()
        self._cfg = QpConfig.from_params(
            params, include_rotor_inertia=include_rotor_inertia)
        self._period = float(params.control_period)
        self._ctrl = VirtualMassController(self._cfg, solver=solver)
        self._dyn = self.DeclareAbstractInputPort("dynamics",
                                                  Value[object](None))
        self._tau_int = self.DeclareVectorInputPort("tau_int_estimate", NQ)
        self._tau_des = self.DeclareVectorInputPort("tau_int_desired", NQ)
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._tau_f = self.DeclareVectorInputPort("tau_friction", NJ)
        self._i_tau = self.DeclareDiscreteState(NJ)
        self._i_qdd = self.DeclareDiscreteState(NQ)
        self._i_qdd_star = self.DeclareDiscreteState(NQ)
        self._i_status = self.DeclareDiscreteState([float(QpStatus.NOT_RUN)])
        self._i_fault = self.DeclareDiscreteState(1)
        self._i_prev = self.DeclareDiscreteState([-1.0])  # last gait state
        self.DeclareStateOutputPort("motor_torque", self._i_tau)
        self.DeclareStateOutputPort("qdd_command", self._i_qdd)
        self.DeclareStateOutputPort("qdd_desired", self._i_qdd_star)
        self.DeclareStateOutputPort("solver_status", self._i_status)
        self.DeclareStateOutputPort("fault", self._i_fault)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def config(self) -> QpConfig:
        return self._cfg

    @property
    def period(self) -> float:
        return self._period

    @property
    def qp(self):
        """The built-once program and workspace (or the given solver)."""
        return self._ctrl.qp

    @property
    def controller(self) -> VirtualMassController:
        return self._ctrl

    def compute(self, dyn, tau_int, tau_des, v, tau_f,
                prev_state: int) -> QpTickResult:
        """One tick: (τ_motor, q̈, q̈*, status, fault bits)
        (:meth:`VirtualMassController.compute`)."""
        return self._ctrl.compute(dyn, tau_int, tau_des, v, tau_f, prev_state)

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        prev = int(context.get_discrete_state(self._i_prev).get_value()[0])
        valid, state, M, b, g = dynamics_args(self._dyn.Eval(context))
        r = self._ctrl.tick(valid, state, prev, M, b, g,
                            self._tau_int.Eval(context),
                            self._tau_des.Eval(context),
                            self._v.Eval(context), self._tau_f.Eval(context))
        xd.get_mutable_vector(self._i_tau).SetFromVector(r[R_TAU])
        xd.get_mutable_vector(self._i_qdd).SetFromVector(r[R_QDD])
        xd.get_mutable_vector(self._i_qdd_star).SetFromVector(r[R_QDS])
        xd.get_mutable_vector(self._i_status).SetAtIndex(0, r[R_STATUS])
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, r[R_FAULT])
        xd.get_mutable_vector(self._i_prev).SetAtIndex(0, float(state))

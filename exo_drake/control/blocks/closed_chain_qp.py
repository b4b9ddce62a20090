"""The closed-chain QP's solve (:class:`ClosedChainSolver`: one persistent
OSQP workspace), its tick after the compiled step
(:class:`ClosedChainController`, which the fused WECC tick and the
LeafSystem call) and the LeafSystem of the multi-system WECC Diagram
(:class:`ClosedChainQP`). The problem itself, its compiled data and the
finish are :mod:`exo_drake.control.blocks.closed_chain`."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse
from pydrake.common.value import Value

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.control.blocks.closed_chain import (NC, NJ, NQ, NX,
                                                   ClosedChainConfig,
                                                   ClosedChainProblem,
                                                   closed_chain_finish,
                                                   closed_chain_problem,
                                                   unpack)
from exo_drake.control.blocks.qp_formulation import OSQP_STATUS, OsqpWorkspace
from exo_drake.control.blocks.qp_problem import (R_FAULT, R_QDD, R_QDS,
                                                 R_STATUS, R_TAU, RESULT_SIZE,
                                                 QpStatus)
from exo_drake.control.blocks.stance_dynamics import TickDynamics
from exo_drake.dynamics.kernels import ankle_terms
from exo_drake.ports import Fault


class ClosedChainSolver:
    """One persistent OSQP workspace of the closed-chain QP (the dense
    pattern of :func:`problem_core`: every entry of P's upper triangle and
    of A), updated in place each tick and warm started; the warm start is
    dropped when the contact mode or the pinned foot changes and after a
    failed solve."""

    def __init__(self) -> None:
        iu = np.triu_indices(NX)
        self._P_rows, self._P_cols = iu
        P = sparse.csc_matrix((np.ones(len(iu[0])), iu), shape=(NX, NX))
        self._P_order = self._csc_order(P, iu)
        rows, cols = np.nonzero(np.ones((NC, NX)))
        A = sparse.csc_matrix((np.ones(len(rows)), (rows, cols)),
                              shape=(NC, NX))
        self._A_order = self._csc_order(A, (rows, cols))
        self._A_rows, self._A_cols = rows, cols
        self._ws = OsqpWorkspace(P, np.zeros(NX), A, -np.ones(NC), np.ones(NC))
        self._key = None
        self.last_status = QpStatus.NOT_RUN

    @staticmethod
    def _csc_order(M, idx):
        """The permutation that puts values given at (rows, cols) ``idx``
        into ``M``'s CSC data order."""
        M = M.tocoo()
        pos = {(int(r), int(c)): k for k, (r, c) in enumerate(zip(*idx))}
        csc = sparse.csc_matrix(M)
        csc.sort_indices()
        order = np.empty(csc.nnz, dtype=np.int64)
        for col in range(csc.shape[1]):
            for k in range(csc.indptr[col], csc.indptr[col + 1]):
                order[k] = pos[(int(csc.indices[k]), col)]
        return order

    def reset_warm_start(self) -> None:
        self._key = None

    def solve(self, P, q, A, lo, hi, key) -> tuple[np.ndarray, QpStatus]:
        """x (11) and the status for the data of :func:`problem_core`;
        ``key`` (pinned foot, mode) drops the warm start when it changes."""
        Px = np.ascontiguousarray(P[self._P_rows, self._P_cols][self._P_order])
        Ax = np.ascontiguousarray(A[self._A_rows, self._A_cols][self._A_order])
        self._ws.update(q=q, lo=lo, hi=hi, Px=Px, Ax=Ax)
        if key != self._key:
            self._ws.warm_start(np.zeros(NX), np.zeros(NC))
        x, status_val, _ = self._ws.solve()
        st = OSQP_STATUS.get(status_val, QpStatus.SOLVER_FAILED)
        if not np.all(np.isfinite(x)):
            st = QpStatus.SOLVER_FAILED
        ok = st in (QpStatus.SOLVED, QpStatus.SOLVED_INACCURATE)
        self._key = key if ok else None
        self.last_status = st
        return (x if ok else np.zeros(NX)), st


class ClosedChainController:
    """One closed-chain tick after its compiled step (:func:`pack_core`):
    the solve on the persistent workspace, then the safe command and the
    final clip (:func:`closed_chain_finish`). Pure apart from the solver's
    warm start; the fused tick and the LeafSystem :class:`ClosedChainQP`
    both call :meth:`complete`."""

    def __init__(self) -> None:
        self.solver = ClosedChainSolver()
        self._finish = closed_chain_finish.entry()
        self.last: ClosedChainProblem | None = None

    def reset_warm_start(self) -> None:
        self.solver.reset_warm_start()

    def complete(self, step: np.ndarray) -> np.ndarray:
        """The result vector (qp_problem.RESULT_SIZE) of a step."""
        p = self.last = unpack(step)
        x, status = self.solver.solve(p.P, p.q, p.A, p.lo, p.hi,
                                      (p.left, p.mode))
        ok = status in (QpStatus.SOLVED, QpStatus.SOLVED_INACCURATE)
        return self._finish(p.qdd_star, ok, int(status), x, p.lim, p.g,
                            p.tau_f)


class ClosedChainQP(ExoLeafSystem):
    """The closed-chain QP (module docstring) as the multi-system WECC
    Diagram's last block, in place of
    :class:`~exo_drake.control.blocks.virtual_mass_qp.VirtualMassQP`.

    Input ports:
        dynamics (abstract): :class:`TickDynamics` (both stance models and
            the free-ankle Jacobians).
        q (5), v (5): [θ0, joints] [rad], their rates [rad/s].
        tau_int_estimate (5): the estimate of eqs. 15-19 [Nm];
        tau_int_conditioned (5): it conditioned (estimate_conditioning);
        tau_int_stances (10): the estimate in the left and the right stance
            model (estimator, ``split``): each gets the conditioning's
            correction.
        tau_int_desired (5), tau_friction (4) [Nm].
        grf (4): the plates [F_lx, F_lz, F_rx, F_rz] [N].
        load_cells (4): the person's load on the plates the estimate used
            (zeros without load cells) [N].
    Output ports (discrete state): motor_torque (4) [Nm], qdd_command (5),
    qdd_desired (5) [rad/s²], solver_status (1), fault (1) -- as
    VirtualMassQP's.

    Args:
        config: :class:`ClosedChainConfig`.
        dynamics: the :class:`WholeBodyDynamics` of the controller (its
            planar model gives the ankles' kinematics).
        period: the control period [s].
    """

    def __init__(self, config: ClosedChainConfig, *, dynamics, period: float
                 ) -> None:
        super().__init__()
        self._cfg = config
        self._model = dynamics.planar
        self._period = float(period)
        self._ctrl = ClosedChainController()
        self._problem = closed_chain_problem.entry()
        self._kin = ankle_terms.entry()
        self._dyn = self.DeclareAbstractInputPort("dynamics",
                                                  Value[object](None))
        self._q = self.DeclareVectorInputPort("q", NQ)
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._tau = self.DeclareVectorInputPort("tau_int_estimate", NQ)
        self._tau_c = self.DeclareVectorInputPort("tau_int_conditioned", NQ)
        self._split = self.DeclareVectorInputPort("tau_int_stances", 2 * NQ)
        self._tau_des = self.DeclareVectorInputPort("tau_int_desired", NQ)
        self._tau_f = self.DeclareVectorInputPort("tau_friction", NJ)
        self._grf = self.DeclareVectorInputPort("grf", 4)
        self._cells = self.DeclareVectorInputPort("load_cells", 4)
        self._i_tau = self.DeclareDiscreteState(NJ)
        self._i_qdd = self.DeclareDiscreteState(NQ)
        self._i_qdd_star = self.DeclareDiscreteState(NQ)
        self._i_status = self.DeclareDiscreteState([float(QpStatus.NOT_RUN)])
        self._i_fault = self.DeclareDiscreteState(1)
        for name, i in (("motor_torque", self._i_tau),
                        ("qdd_command", self._i_qdd),
                        ("qdd_desired", self._i_qdd_star),
                        ("solver_status", self._i_status),
                        ("fault", self._i_fault)):
            self.DeclareStateOutputPort(name, i)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def controller(self) -> ClosedChainController:
        return self._ctrl

    def _update(self, context, xd) -> None:
        dyn = self._dyn.Eval(context)
        res = np.zeros(RESULT_SIZE)
        if isinstance(dyn, TickDynamics) and dyn.valid:
            S = np.vstack([np.r_[d.M.ravel(), d.b, d.g]
                           for d in (dyn.ls, dyn.rs)])
            J = np.stack([dyn.J_r_ls, dyn.J_l_rs])
            q, v = self._q.Eval(context), self._v.Eval(context)
            A, a = self._kin(self._model, q, v)
            tau = self._tau.Eval(context)
            tau_c = self._tau_c.Eval(context)
            corr = tau_c - tau
            split = self._split.Eval(context)
            tau_f = self._tau_f.Eval(context)
            P, qv, Am, lo, hi, info, gp, lim, qs = self._problem(
                self._cfg, int(dyn.gait_state), v, S, J, A, a, tau_c,
                split[:NQ] + corr, split[NQ:] + corr,
                self._tau_des.Eval(context), tau_f, self._grf.Eval(context),
                self._cells.Eval(context))
            res = self._ctrl.complete(np.r_[0.0, P.ravel(), qv, Am.ravel(),
                                            lo, hi, info, gp, lim, qs, tau_f])
        else:   # invalid input: the safe zero command, as the paper's QP
            self._ctrl.reset_warm_start()
            res[R_STATUS] = float(QpStatus.INVALID_INPUT)
            res[R_FAULT] = float(Fault.SENSOR_INVALID)
        xd.get_mutable_vector(self._i_tau).SetFromVector(res[R_TAU])
        xd.get_mutable_vector(self._i_qdd).SetFromVector(res[R_QDD])
        xd.get_mutable_vector(self._i_qdd_star).SetFromVector(res[R_QDS])
        xd.get_mutable_vector(self._i_status).SetAtIndex(0, res[R_STATUS])
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, res[R_FAULT])

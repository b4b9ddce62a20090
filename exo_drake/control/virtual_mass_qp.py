"""Virtual-mass controller (eq. 21) and the constrained QP (eqs. 22-27).

Per control tick, with the dynamics of the current gait state
(:class:`~exo_drake.control.stance_dynamics.TickDynamics`):

    q̈* = M_virt⁻¹ (τ_int − τ_int*)                                      (21)

with M_virt = diag(backpack, thigh, shank, thigh, shank) from Table IV
(``params.virtual_mass_single`` in single stance, ``virtual_mass_double``
in double stance and flight), then over x = [q̈ (5), τ_motor (4)]

    min ‖q̈ − q̈*‖²                                                    (22-23)
    s.t. (M_i + I_r) q̈ − Sᵀ τ_motor = −b_i − g_i + τ_int − Sᵀ τ_fc      (24)
         |τ_motor,j| <= min(τ_max, P_max / |q̇_j|)                    (25-26)
         (−q̇_max − q̇_j)/Δt <= q̈_j <= (q̇_max − q̇_j)/Δt, j = 1..4       (27)

Choices (derived; they differ from the equations as printed):

* Friction sign in eq. 24. ``τ_fc`` is the friction *compensation* of
  eq. 11 (``FrictionCompensation``, along the motion). The drive's friction
  resists motion, so the link-side torque is τ_joint = τ_motor − f(q̇)
  (− I_r q̈, below) and the EOM M q̈ + b + g = Sᵀ τ_joint + τ_int gives
  ``− Sᵀ τ_fc`` on the right of eq. 24: the command then *contains* the
  compensation (τ_motor = … + τ_fc), which is what compensating means. The
  printed ``+ Sᵀ τ_friction`` with the along-motion torque of eq. 11 would
  double the friction instead (the same sign issue as eq. 14, see
  ``exo_drake.analysis.friction_id``).
* Rotor inertia (``include_rotor_inertia``, default True). The motor also
  accelerates its rotor, apparent inertia I_r = J_rotor ρ² = 1.87 kg m²
  (Table II) per joint -- larger than any link inertia. The strain gauges do
  not see it (so the estimator must not include it), but the motor command
  must: without it the exo reaches only about M/(M + I_r) of the planned
  acceleration and feels correspondingly heavier than M_virt. Set False for
  the equation as printed (e.g. if the drive compensates rotor inertia
  itself).
* Eq. 26 at q̇ -> 0: P_max/|q̇| -> ∞, so the bound is τ_max.
* Flight uses the double-stance virtual masses (heavier, the safer choice;
  the paper does not control in flight).

Solvers (``solver``). The ``MathematicalProgram`` is built ONCE with all
bindings; every tick its coefficients are updated in place
(``UpdateCoefficients`` / ``set_bounds`` with Fortran-ordered arrays, DESIGN
pitfalls) and then

* "osqp" (default): a persistent ``osqp`` workspace (pip package ``osqp``)
  whose layout (variable and row indices) is taken from the program's
  bindings once, and which is fed every tick the very arrays written into
  the bindings (``binding_data()`` == ``workspace_data()``, tested); warm
  started from the previous tick, the warm start dropped on a gait-state
  switch and after a failed solve (dairlib OSC; Drake's ``OsqpSolver``
  re-does the OSQP set-up on every Solve, drake#10048). Falls back to
  "drake" (with a warning) if ``osqp`` is not importable.
* "drake": ``OsqpSolver().Solve(prog)`` on the updated program.
* "rebuilt": the naive reference, :func:`solve_rebuilt` builds a fresh
  program every tick (tests cross-check against it; the bench measures the
  speed-up against it).

All three use the same OSQP settings (:data:`OSQP_SETTINGS`).

Safe command. Non-finite inputs or ``TickDynamics.valid`` False (NaN
sensors): zero torque, status INVALID_INPUT, ``Fault.SENSOR_INVALID``. A
failed or infeasible solve with finite inputs: gravity + friction
compensation of the current model, τ = g_i[1:5] + τ_fc (the exo carries its
own weight, the user the backpack row, no acceleration pursued), status
INFEASIBLE / SOLVER_FAILED, ``Fault.QP_FAILED``. Always last: the clip to
±min(τ_max, P_max/|q̇|) (``Fault.COMMAND_CLIPPED`` when it moved a torque by
more than ``CLIP_TOLERANCE``). The command is never NaN and never beyond
the limits.

Outputs are discrete state, written by the periodic update at the control
period (zero-order hold of the command between ticks).
"""

from __future__ import annotations

import dataclasses as dc
import enum
import math
import warnings
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.solvers import (MathematicalProgram, OsqpSolver, SolverOptions)
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from exo_drake.control.stance_dynamics import TickDynamics
from exo_drake.params import ExoParams, VirtualMass, validate
from exo_drake.ports import Fault, GaitState

try:  # optional: the persistent warm-started workspace
    import osqp as _osqp
    import scipy.sparse as _sparse
except ImportError:  # pragma: no cover - depends on the environment
    _osqp = None

NQ, NJ, NX = 5, 4, 9
S_T = np.vstack([np.zeros((1, NJ)), np.eye(NJ)])  # Sᵀ
_JOINT_DIAG = (np.arange(1, NQ), np.arange(1, NQ))  # joint diagonal of M
SOLVERS = ("osqp", "drake", "rebuilt")
CLIP_TOLERANCE = 1e-2  # Nm; a larger change by the final clip is flagged

# Shared by the persistent workspace and Drake's OsqpSolver (OSQP 1.x names).
OSQP_SETTINGS = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "eps_prim_inf": 1e-6,
    "eps_dual_inf": 1e-6,
    "max_iter": 4000,
    "polishing": 1,
    "verbose": 0,
}


class QpStatus(enum.IntEnum):
    """Code on the ``solver_status`` port."""

    SOLVED = 0
    SOLVED_INACCURATE = 1
    INFEASIBLE = 2
    SOLVER_FAILED = 3
    INVALID_INPUT = 4
    NOT_RUN = 5


@dc.dataclass(frozen=True)
class QpConfig:
    """The numbers eqs. 21-27 use (from ``params``)."""

    torque_max: float
    power_max: float
    velocity_max: float
    dt: float
    rotor_inertia: float          # apparent, per joint [kg m^2]
    include_rotor_inertia: bool
    m_virt_single: tuple          # 5 diagonal entries [kg m^2]
    m_virt_double: tuple

    @classmethod
    def from_params(cls, params: ExoParams, *,
                    include_rotor_inertia: bool = True) -> "QpConfig":
        lim = params.limits
        return cls(float(lim.torque_max), float(lim.power_max),
                   float(lim.velocity_max), float(params.control_period),
                   float(params.drive.apparent_inertia),
                   bool(include_rotor_inertia),
                   tuple(virtual_mass_diagonal(params.virtual_mass_single)),
                   tuple(virtual_mass_diagonal(params.virtual_mass_double)))

    def __post_init__(self):
        object.__setattr__(self, "_mv", {
            True: np.array(self.m_virt_single, dtype=float),
            False: np.array(self.m_virt_double, dtype=float)})

    def m_virt(self, state: GaitState) -> np.ndarray:
        """Table IV diagonal: single stance, or double stance / flight."""
        single = state in (GaitState.LEFT_STANCE, GaitState.RIGHT_STANCE)
        return self._mv[single]


def virtual_mass_diagonal(vm: VirtualMass) -> np.ndarray:
    """Table IV row -> diag entries [backpack, thigh, shank, thigh, shank]."""
    return np.array([vm.backpack, vm.thigh, vm.shank, vm.thigh, vm.shank],
                    dtype=float)


def desired_acceleration(tau_int, tau_int_desired, m_virt) -> np.ndarray:
    """Eq. 21 with a diagonal M_virt."""
    return (np.asarray(tau_int, dtype=float)
            - np.asarray(tau_int_desired, dtype=float)) / np.asarray(m_virt)


def torque_limit(v_joint, torque_max: float, power_max: float) -> np.ndarray:
    """Eqs. 25-26: min(τ_max, P_max/|q̇|) per joint (τ_max at q̇ = 0).

    Written as P_max / max(|q̇|, P_max/τ_max): no division by zero."""
    speed = np.abs(np.asarray(v_joint, dtype=float))
    return power_max / np.maximum(speed, power_max / torque_max)


def acceleration_bounds(v_joint, velocity_max: float,
                        dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 27: q̈ bounds so that |q̇ + q̈ Δt| <= q̇_max at the next tick."""
    v = np.asarray(v_joint, dtype=float)
    return (-velocity_max - v) / dt, (velocity_max - v) / dt


class QpProblem(NamedTuple):
    """The numbers of one tick's QP (eqs. 21-27)."""

    A_eq: np.ndarray      # 5x9 [M_i (+ I_r), −Sᵀ]
    b_eq: np.ndarray      # 5
    qdd_star: np.ndarray  # 5, eq. 21
    qdd_lo: np.ndarray    # 4, eq. 27
    qdd_hi: np.ndarray    # 4
    tau_lim: np.ndarray   # 4, eqs. 25-26


def build_problem(M, b, g, state: GaitState, tau_int, tau_int_desired, v,
                  tau_friction, cfg: QpConfig) -> QpProblem:
    """Eqs. 21, 24-27 for the current model (M, b, g) -- see the docstring
    for the friction sign and the rotor inertia."""
    v_j = np.asarray(v, dtype=float)[1:]
    tau_int = np.asarray(tau_int, dtype=float)
    A = np.empty((NQ, NX), order="F")
    A[:, :NQ] = M
    if cfg.include_rotor_inertia:
        A[_JOINT_DIAG] += cfg.rotor_inertia
    A[:, NQ:] = -S_T
    b_eq = tau_int - b - g
    b_eq[1:] -= tau_friction
    lo = (-cfg.velocity_max - v_j) / cfg.dt
    hi = (cfg.velocity_max - v_j) / cfg.dt
    tau_lim = cfg.power_max / np.maximum(np.abs(v_j),
                                         cfg.power_max / cfg.torque_max)
    qdd_star = (tau_int - tau_int_desired) / cfg.m_virt(state)
    return QpProblem(A, b_eq, qdd_star, lo, hi, tau_lim)


class QpSolution(NamedTuple):
    x: np.ndarray      # 9 (NaN if no solution)
    status: QpStatus
    iterations: int

    @property
    def success(self) -> bool:
        return self.status in (QpStatus.SOLVED, QpStatus.SOLVED_INACCURATE)


def _drake_options() -> SolverOptions:
    opts = SolverOptions()
    sid = OsqpSolver().solver_id()
    for k, val in OSQP_SETTINGS.items():
        opts.SetOption(sid, k, val)
    return opts


_OSQP_STATUS = {1: QpStatus.SOLVED, 2: QpStatus.SOLVED_INACCURATE,
                3: QpStatus.INFEASIBLE, 4: QpStatus.INFEASIBLE}


def _all_finite(x: np.ndarray) -> bool:
    """All entries finite (x·x overflows only for |x| > 1e154: invalid too)."""
    return math.isfinite(float(x @ x))


def _from_osqp_status(status_val: int, x: np.ndarray) -> QpStatus:
    st = _OSQP_STATUS.get(int(status_val), QpStatus.SOLVER_FAILED)
    if st in (QpStatus.SOLVED, QpStatus.SOLVED_INACCURATE) and not _all_finite(
            x):
        return QpStatus.SOLVER_FAILED
    return st


def _solve_with_drake(solver: OsqpSolver, prog: MathematicalProgram,
                      x_vars, options: SolverOptions) -> QpSolution:
    result = solver.Solve(prog, None, options)
    details = result.get_solver_details()
    x = np.asarray(result.GetSolution(x_vars), dtype=float)
    return QpSolution(x, _from_osqp_status(details.status_val, x),
                      int(details.iter))


def solve_rebuilt(problem: QpProblem, *,
                  options: SolverOptions | None = None) -> QpSolution:
    """Reference path: a fresh MathematicalProgram for this one problem,
    solved with Drake's OsqpSolver (what the naive controller does every
    tick)."""
    prog = MathematicalProgram()
    qdd = prog.NewContinuousVariables(NQ, "qdd")
    tau = prog.NewContinuousVariables(NJ, "tau_motor")
    x = np.concatenate([qdd, tau])
    prog.AddQuadraticErrorCost(np.eye(NQ), problem.qdd_star, qdd)
    prog.AddLinearEqualityConstraint(problem.A_eq, problem.b_eq, x)
    prog.AddBoundingBoxConstraint(problem.qdd_lo, problem.qdd_hi, qdd[1:])
    prog.AddBoundingBoxConstraint(-problem.tau_lim, problem.tau_lim, tau)
    return _solve_with_drake(OsqpSolver(), prog, x,
                             options if options is not None else
                             _drake_options())


class VirtualMassQpSolver:
    """The QP of eqs. 22-27 built once; coefficients updated per tick.

    ``update(problem)`` writes the tick's numbers into the program's
    bindings; ``solve()`` solves with the persistent OSQP workspace (warm
    started) or, with ``solver="drake"``, Drake's OsqpSolver.
    """

    def __init__(self, *, solver: str = "osqp") -> None:
        if solver not in ("osqp", "drake"):
            raise ValueError(f"solver: must be 'osqp' or 'drake', got {solver!r}")
        if solver == "osqp" and _osqp is None:
            warnings.warn("VirtualMassQP: the 'osqp' package is not "
                          "installed; using Drake's OsqpSolver (no warm "
                          "start)", RuntimeWarning, stacklevel=2)
            solver = "drake"
        self.solver = solver
        prog = MathematicalProgram()
        self.qdd = prog.NewContinuousVariables(NQ, "qdd")
        self.tau = prog.NewContinuousVariables(NJ, "tau_motor")
        self.x = np.concatenate([self.qdd, self.tau])
        # ‖q̈ − q̈*‖² = q̈ᵀq̈ − 2 q̈*ᵀ q̈ + ‖q̈*‖²: constant Hessian, linear
        # term updated per tick.
        self.hessian = prog.AddQuadraticCost(2.0 * np.eye(NQ), np.zeros(NQ),
                                             self.qdd, is_convex=True)
        self.linear = prog.AddLinearCost(np.zeros(NQ), 0.0, self.qdd)
        A0 = np.zeros((NQ, NX), order="F")
        A0[:, :NQ] = np.eye(NQ)  # placeholder; real M every tick
        A0[:, NQ:] = -S_T
        self.eom = prog.AddLinearEqualityConstraint(A0, np.zeros(NQ), self.x)
        self.qdd_box = prog.AddBoundingBoxConstraint(
            -np.ones(NJ), np.ones(NJ), self.qdd[1:])
        self.tau_box = prog.AddBoundingBoxConstraint(
            -np.ones(NJ), np.ones(NJ), self.tau)
        self.prog = prog
        self._drake = OsqpSolver()
        self._options = _drake_options()
        self._ws = None
        self._problem: QpProblem | None = None
        if self.solver == "osqp":
            self._setup_workspace()

    # -- the persistent OSQP workspace, laid out from the bindings ---------
    def _setup_workspace(self) -> None:
        prog = self.prog
        idx = lambda vars_: np.asarray(prog.FindDecisionVariableIndices(vars_))
        n = prog.num_vars()
        H = self.hessian.evaluator()
        hv = idx(self.hessian.variables())
        P = np.zeros((n, n))
        P[np.ix_(hv, hv)] = H.Q()
        self._lin_idx = idx(self.linear.variables())
        self._eom_idx = idx(self.eom.variables())
        self._qbox_idx = idx(self.qdd_box.variables())
        self._tbox_idx = idx(self.tau_box.variables())
        m_eq = NQ
        rows = m_eq + NJ + NJ
        # Constraint matrix pattern: the EOM rows are dense in their
        # variables (M changes every tick), the boxes are identity rows.
        pattern = np.zeros((rows, n), dtype=bool)
        pattern[np.ix_(np.arange(m_eq), self._eom_idx)] = True
        pattern[m_eq + np.arange(NJ), self._qbox_idx] = True
        pattern[m_eq + NJ + np.arange(NJ), self._tbox_idx] = True
        r, c = np.nonzero(pattern.T)  # column-major order = CSC order
        cols, rws = r, c
        self._nnz = len(rws)
        self._A_rows, self._A_cols = rws, cols
        # Position in the CSC data of each EOM entry (row i, var column j).
        pos = -np.ones((rows, n), dtype=int)
        pos[rws, cols] = np.arange(self._nnz)
        self._eom_pos = pos[:m_eq][:, self._eom_idx]  # 5 x 9
        self._Ax = np.zeros(self._nnz)
        self._Ax[pos[m_eq + np.arange(NJ), self._qbox_idx]] = 1.0
        self._Ax[pos[m_eq + NJ + np.arange(NJ), self._tbox_idx]] = 1.0
        self._Ax[self._eom_pos] = 1.0  # placeholder, no explicit zeros
        A = _sparse.csc_matrix((self._Ax, (rws, cols)), shape=(rows, n))
        A.sort_indices()
        self._m = rows
        self._q = np.zeros(n)
        self._l = np.zeros(rows)
        self._u = np.zeros(rows)
        self._x_warm = None
        ws = _osqp.OSQP()
        ws.setup(_sparse.triu(_sparse.csc_matrix(P), format="csc"), self._q,
                 A, -np.ones(rows), np.ones(rows), **OSQP_SETTINGS)
        self._ws = ws
        self._n = n

    def reset_warm_start(self) -> None:
        """Next solve starts cold (gait-state switch, failed solve)."""
        if self._ws is not None:
            self._ws.warm_start(x=np.zeros(self._n), y=np.zeros(self._m))

    # -- per tick ------------------------------------------------------------
    def update(self, p: QpProblem) -> None:
        """Write one tick's numbers into the program's bindings (and stage
        them for the workspace)."""
        self.linear.evaluator().UpdateCoefficients(
            -2.0 * p.qdd_star, float(p.qdd_star @ p.qdd_star))
        self.eom.evaluator().UpdateCoefficients(np.asfortranarray(p.A_eq),
                                                p.b_eq)
        self.qdd_box.evaluator().set_bounds(p.qdd_lo, p.qdd_hi)
        self.tau_box.evaluator().set_bounds(-p.tau_lim, p.tau_lim)
        self._problem = p

    def solve(self) -> QpSolution:
        if self.solver == "drake":
            return _solve_with_drake(self._drake, self.prog, self.x,
                                     self._options)
        return self._solve_workspace()

    def _stage(self, p: QpProblem) -> None:
        """Scatter one problem into the workspace arrays (the layout was
        taken from the bindings at construction)."""
        self._q[self._lin_idx] = -2.0 * p.qdd_star
        self._Ax[self._eom_pos] = p.A_eq
        l, u = self._l, self._u
        l[:NQ] = p.b_eq
        u[:NQ] = p.b_eq
        l[NQ:NQ + NJ] = p.qdd_lo
        u[NQ:NQ + NJ] = p.qdd_hi
        l[NQ + NJ:] = -p.tau_lim
        u[NQ + NJ:] = p.tau_lim

    def workspace_data(self) -> dict:
        """The OSQP data of the last solve (q, A dense, l, u), for tests."""
        A = np.zeros((self._m, self._n))
        A[self._A_rows, self._A_cols] = self._Ax
        return {"q": self._q.copy(), "A": A, "l": self._l.copy(),
                "u": self._u.copy()}

    def binding_data(self) -> dict:
        """The same data read back from the program's bindings (tests)."""
        q = np.zeros(self._n)
        q[self._lin_idx] = self.linear.evaluator().a()
        A = np.zeros((self._m, self._n))
        A[np.ix_(np.arange(NQ), self._eom_idx)] = \
            self.eom.evaluator().GetDenseA()
        A[NQ + np.arange(NJ), self._qbox_idx] = 1.0
        A[NQ + NJ + np.arange(NJ), self._tbox_idx] = 1.0
        ev = (self.eom.evaluator(), self.qdd_box.evaluator(),
              self.tau_box.evaluator())
        return {"q": q, "A": A,
                "l": np.concatenate([e.lower_bound() for e in ev]),
                "u": np.concatenate([e.upper_bound() for e in ev])}

    def _solve_workspace(self) -> QpSolution:
        self._stage(self._problem)
        ws = self._ws
        inner = getattr(ws, "_solver", None)
        if inner is not None and hasattr(inner, "update_data_vec"):
            # osqp 1.x extension object: skips the Python wrapper's
            # per-call bookkeeping (derivative cache, result namespace).
            inner.update_data_vec(q=self._q, l=self._l, u=self._u)
            inner.update_data_mat(P_x=None, P_i=None, A_x=self._Ax, A_i=None)
            inner.solve()
            info = inner.info
            x = np.array(inner.solution.x, dtype=float)
            status_val, iters = info.status_val, info.iter
        else:  # pragma: no cover - other osqp versions
            ws.update(q=self._q, l=self._l, u=self._u, Ax=self._Ax)
            res = ws.solve(raise_error=False)
            x = np.array(res.x, dtype=float)
            status_val, iters = res.info.status_val, res.info.iter
        return QpSolution(x, _from_osqp_status(status_val, x), int(iters))


def safe_command(g, tau_friction, tau_lim) -> np.ndarray:
    """Failure fallback: gravity + friction compensation, clipped."""
    g = np.asarray(g, dtype=float)
    tf = np.asarray(tau_friction, dtype=float)
    tau = np.where(np.isfinite(g[1:]), g[1:], 0.0) + np.where(
        np.isfinite(tf), tf, 0.0)
    return np.clip(tau, -tau_lim, tau_lim)


class VirtualMassQP(LeafSystem):
    """Eq. 21 and the QP of eqs. 22-27 -> motor torque (see module doc).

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
        solver: "osqp" (persistent warm-started workspace), "drake" or
            "rebuilt" (module docstring).
        include_rotor_inertia: add I_r on the joint diagonal of eq. 24.
    """

    def __init__(self, params: ExoParams, *, solver: str = "osqp",
                 include_rotor_inertia: bool = True) -> None:
        super().__init__()
        validate(params)
        if solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {SOLVERS}, got {solver!r}")
        self._cfg = QpConfig.from_params(
            params, include_rotor_inertia=include_rotor_inertia)
        self._period = float(params.control_period)
        self._kind = solver
        self._qp = (VirtualMassQpSolver(solver=solver)
                    if solver != "rebuilt" else None)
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
        self.last_solution: QpSolution | None = None

    @property
    def config(self) -> QpConfig:
        return self._cfg

    @property
    def period(self) -> float:
        return self._period

    @property
    def qp(self) -> VirtualMassQpSolver | None:
        """The built-once program and workspace (None for "rebuilt")."""
        return self._qp

    def compute(self, dyn, tau_int, tau_des, v, tau_f,
                prev_state: int) -> tuple:
        """One tick: (τ_motor, q̈, q̈*, status, fault bits). Pure apart from
        the solver workspace."""
        zeros4, zeros5 = np.zeros(NJ), np.zeros(NQ)
        tau_int = np.asarray(tau_int, dtype=float)
        tau_des = np.asarray(tau_des, dtype=float)
        v = np.asarray(v, dtype=float)
        tau_f = np.asarray(tau_f, dtype=float)
        if (not isinstance(dyn, TickDynamics) or not dyn.valid
                or not all(_all_finite(a)
                           for a in (tau_int, tau_des, v, tau_f))):
            if self._qp is not None:
                self._qp.reset_warm_start()
            return (zeros4, zeros5, zeros5, QpStatus.INVALID_INPUT,
                    int(Fault.SENSOR_INVALID))
        cfg = self._cfg
        cur = dyn.current
        problem = build_problem(cur.M, cur.b, cur.g, dyn.gait_state, tau_int,
                                tau_des, v, tau_f, cfg)
        if self._qp is None:
            sol = solve_rebuilt(problem)
        else:
            if int(dyn.gait_state) != prev_state:
                self._qp.reset_warm_start()
            self._qp.update(problem)
            sol = self._qp.solve()
        self.last_solution = sol
        fault = 0
        if sol.success:
            tau = sol.x[NQ:]
            qdd = sol.x[:NQ].copy()
        else:
            if self._qp is not None:
                self._qp.reset_warm_start()
            tau = safe_command(cur.g, tau_f, problem.tau_lim)
            qdd = zeros5
            fault |= int(Fault.QP_FAILED)
        lim = problem.tau_lim
        clipped = np.minimum(np.maximum(tau, -lim), lim)
        if np.abs(clipped - tau).max() > CLIP_TOLERANCE:
            fault |= int(Fault.COMMAND_CLIPPED)
        return clipped, qdd, problem.qdd_star, sol.status, fault

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        prev = int(context.get_discrete_state(self._i_prev).get_value()[0])
        dyn = self._dyn.Eval(context)
        tau, qdd, qdd_star, status, fault = self.compute(
            dyn, self._tau_int.Eval(context), self._tau_des.Eval(context),
            self._v.Eval(context), self._tau_f.Eval(context), prev)
        xd.get_mutable_vector(self._i_tau).SetFromVector(tau)
        xd.get_mutable_vector(self._i_qdd).SetFromVector(qdd)
        xd.get_mutable_vector(self._i_qdd_star).SetFromVector(qdd_star)
        xd.get_mutable_vector(self._i_status).SetAtIndex(0, float(status))
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, float(fault))
        state = int(dyn.gait_state) if isinstance(dyn, TickDynamics) else -1
        xd.get_mutable_vector(self._i_prev).SetAtIndex(0, float(state))

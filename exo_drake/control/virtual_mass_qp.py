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

Solvers (``solver``). The ``MathematicalProgram`` over x = [q̈, τ_motor]
is built ONCE with all bindings (the formulation; ``VirtualMassQpSolver.prog``
returns it with the current tick's coefficients, written by
``UpdateCoefficients`` / ``set_bounds`` with Fortran-ordered arrays, DESIGN
pitfalls), and

* "osqp" (default), the fast path. The rows 1-4 of eq. 24 *define* τ_motor
  (τ = (M_i + I_r)[1:] q̈ − b_eq[1:]), so τ is eliminated and the QP is
  solved in q̈ alone (5 variables): min ‖q̈ − q̈*‖² s.t. the backpack row of
  eq. 24, the eq. 27 box and eqs. 25-26 written on (M_i + I_r)[1:] q̈. First
  the closed-form minimiser of the cost on the backpack row alone,
  q̈ = q̈* + a₀ (β − a₀·q̈*)/‖a₀‖², is checked against the bounds: if it
  satisfies them it IS the QP's solution (exact; the common case when no
  limit is active). Otherwise a persistent ``osqp`` workspace (pip package
  ``osqp``) of the reduced QP is updated (vectors and the 25 values of
  M_i + I_r) and solved, warm started from the last OSQP solution (from the
  closed-form point after closed-form ticks); the warm start is dropped on
  a gait-state switch and after a failed solve (dairlib OSC; Drake's
  ``OsqpSolver`` re-does the OSQP set-up on every Solve, drake#10048).
  Tested against Drake's ``OsqpSolver`` on the full program. Falls back to
  "drake" (with a warning) if ``osqp`` is not importable.
* "drake": ``OsqpSolver().Solve(prog)`` on the updated full program.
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

from exo_drake._jit import (C1, F8, I1, R1, R2, UniTuple, core, kernel,
                            types)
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
_SINGLE = (GaitState.LEFT_STANCE, GaitState.RIGHT_STANCE)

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
        rot = np.zeros((NQ, NQ))
        if self.include_rotor_inertia:
            rot[_JOINT_DIAG] = self.rotor_inertia
        object.__setattr__(self, "rotor_matrix", rot)

    def m_virt(self, state: GaitState) -> np.ndarray:
        """Table IV diagonal: single stance, or double stance / flight."""
        return self._mv[state in _SINGLE]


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

    A_M: np.ndarray       # 5x5 M_i (+ I_r on the joints): eq. 24's q̈ block
    b_eq: np.ndarray      # 5
    qdd_star: np.ndarray  # 5, eq. 21
    qdd_lo: np.ndarray    # 4, eq. 27
    qdd_hi: np.ndarray    # 4
    tau_lim: np.ndarray   # 4, eqs. 25-26

    @property
    def A_eq(self) -> np.ndarray:
        """5x9 [M_i (+ I_r), −Sᵀ] of eq. 24 (Fortran order) over
        x = [q̈, τ_motor]."""
        A = np.empty((NQ, NX), order="F")
        A[:, :NQ] = self.A_M
        A[:, NQ:] = -S_T
        return A


def build_problem(M, b, g, state: GaitState, tau_int, tau_int_desired, v,
                  tau_friction, cfg: QpConfig) -> QpProblem:
    """Eqs. 21, 24-27 for the current model (M, b, g) -- see the docstring
    for the friction sign and the rotor inertia. Array arguments: float
    arrays (``M`` 5x5, ``b``, ``g``, ``tau_int``, ``tau_int_desired``,
    ``v`` 5, ``tau_friction`` 4)."""
    A, b_eq, qs, lo, hi, lim = _problem(
        M, b, g, tau_int, tau_int_desired, v, tau_friction, cfg.m_virt(state),
        cfg.rotor_inertia if cfg.include_rotor_inertia else 0.0,
        cfg.velocity_max, cfg.dt, cfg.power_max, cfg.torque_max)
    return QpProblem(A.reshape(NQ, NQ), b_eq, qs, lo, hi, lim)


@core
def _problem_core(M, b, g, tau_int, tau_des, v, tau_f, m_virt, rotor, v_max,
                  dt, p_max, t_max):
    """The arrays of :class:`QpProblem` (A_M flattened row-major, reshaped
    by the caller)."""
    A = np.empty((5, 5))
    b_eq = np.empty(5)
    qs = np.empty(5)
    lo, hi, lim = np.empty(4), np.empty(4), np.empty(4)
    for i in range(5):
        for j in range(5):
            A[i, j] = M[i, j]
        b_eq[i] = tau_int[i] - b[i] - g[i]
        qs[i] = (tau_int[i] - tau_des[i]) / m_virt[i]
    speed_floor = p_max / t_max
    for j in range(4):
        A[j + 1, j + 1] += rotor
        b_eq[j + 1] -= tau_f[j]
        vj = v[j + 1]
        lo[j] = (-v_max - vj) / dt                 # eq. 27
        hi[j] = (v_max - vj) / dt
        lim[j] = p_max / max(abs(vj), speed_floor)  # eqs. 25-26
    return A.ravel(), b_eq, qs, lo, hi, lim


@kernel(UniTuple(C1, 6)(R2, R1, R1, R1, R1, R1, R1, R1, F8, F8, F8, F8,
                         F8))
def _problem(M, b, g, tau_int, tau_des, v, tau_f, m_virt, rotor, v_max, dt,
             p_max, t_max):
    return _problem_core(M, b, g, tau_int, tau_des, v, tau_f, m_virt, rotor,
                         v_max, dt, p_max, t_max)
class QpSolution(NamedTuple):
    x: np.ndarray      # 9 = [q̈, τ_motor] (NaN if no solution)
    status: QpStatus
    iterations: int    # OSQP iterations; 0 for the closed-form point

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
    return math.isfinite(float(x.dot(x)))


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


def closed_form_point(p: QpProblem) -> tuple[np.ndarray, bool]:
    """The minimiser of ‖q̈ − q̈*‖² on the backpack row of eq. 24 alone,
    q̈ = q̈* + a₀ (β − a₀·q̈*)/‖a₀‖², with τ from rows 1-4, as x = [q̈, τ]
    (9); and whether it satisfies eqs. 25-27 exactly (then it is the QP's
    solution)."""
    x = _closed_form(p.A_M, p.b_eq, p.qdd_star, p.qdd_lo, p.qdd_hi,
                     p.tau_lim)
    return x[:NX], bool(x[NX] > 0.0)


@core
def _closed_form_core(A, b_eq, qs, lo, hi, lim):
    """[q̈ (5), τ (4), inside-the-bounds flag (1)]."""
    out = np.empty(10)
    aq = aa = 0.0
    for j in range(5):
        aq += A[0, j] * qs[j]
        aa += A[0, j] * A[0, j]
    k = (b_eq[0] - aq) / aa
    for j in range(5):
        out[j] = qs[j] + A[0, j] * k
    ok = True
    for i in range(4):
        t = -b_eq[i + 1]
        for j in range(5):
            t += A[i + 1, j] * out[j]
        out[5 + i] = t
        y = out[i + 1]
        if not (lo[i] <= y <= hi[i] and -lim[i] <= t <= lim[i]):
            ok = False
    out[9] = 1.0 if ok else 0.0
    return out


@kernel(C1(R2, R1, R1, R1, R1, R1))
def _closed_form(A, b_eq, qs, lo, hi, lim):
    return _closed_form_core(A, b_eq, qs, lo, hi, lim)


class VirtualMassQpSolver:
    """The QP of eqs. 22-27 built once; coefficients updated per tick.

    ``update(problem)`` stages the tick's numbers; ``solve()`` solves them
    (module docstring: "osqp" = closed-form check, then the reduced
    persistent OSQP workspace; "drake" = Drake's OsqpSolver on the full
    program). ``prog`` is the full ``MathematicalProgram`` with the staged
    numbers written into its bindings (written on access, or on every
    update with ``solver="drake"``). ``last_path`` says how the last solve
    was done: "closed_form", "osqp" or "drake".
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
        self._prog = prog
        self._drake = OsqpSolver()
        self._options = _drake_options()
        self._ws = None
        self._problem: QpProblem | None = None
        self._synced = True
        self._osqp_last = False  # the workspace holds a usable warm start
        self.last_path = ""
        if self.solver == "osqp":
            self._setup_workspace()

    @property
    def prog(self) -> MathematicalProgram:
        """The full program of eqs. 22-27 with the staged coefficients."""
        self.sync_program()
        return self._prog

    def sync_program(self) -> None:
        """Write the staged problem into the program's bindings."""
        p = self._problem
        if self._synced or p is None:
            return
        self.linear.evaluator().UpdateCoefficients(
            -2.0 * p.qdd_star, float(p.qdd_star.dot(p.qdd_star)))
        self.eom.evaluator().UpdateCoefficients(p.A_eq, p.b_eq)
        self.qdd_box.evaluator().set_bounds(p.qdd_lo, p.qdd_hi)
        self.tau_box.evaluator().set_bounds(-p.tau_lim, p.tau_lim)
        self._synced = True

    # -- the persistent OSQP workspace of the reduced (q̈-only) QP ----------
    def _setup_workspace(self) -> None:
        # Rows: 0 backpack row of eq. 24 (l = u = β); 1-4 the eq. 27 box on
        # q̈[1:]; 5-8 eqs. 25-26 on τ = A_M[1:] q̈ − b_eq[1:].
        rows = 1 + NJ + NJ
        pattern = np.zeros((rows, NQ), dtype=bool)
        dyn_rows = np.r_[0, NQ:rows]          # rows holding A_M's rows
        pattern[dyn_rows, :] = True
        pattern[1 + np.arange(NJ), 1 + np.arange(NJ)] = True
        cols, rws = np.nonzero(pattern.T)      # column-major = CSC order
        nnz = len(rws)
        pos = -np.ones((rows, NQ), dtype=int)
        pos[rws, cols] = np.arange(nnz)
        self._dyn_pos = pos[dyn_rows, :]       # 5x5: CSC slot of A_M[i, j]
        self._dyn_pos_flat = np.ascontiguousarray(self._dyn_pos.ravel(),
                                                  dtype=np.int64)
        self._A_rows, self._A_cols = rws, cols
        self._Ax = np.ones(nnz)                # identity rows stay 1
        indptr = np.searchsorted(cols, np.arange(NQ + 1))
        A = _sparse.csc_matrix((self._Ax.copy(), rws, indptr),
                               shape=(rows, NQ))
        P = _sparse.csc_matrix(2.0 * np.eye(NQ))
        self._m = rows
        self._q = np.zeros(NQ)
        self._l = np.zeros(rows)
        self._u = np.zeros(rows)
        ws = _osqp.OSQP()
        ws.setup(P, self._q, A, -np.ones(rows), np.ones(rows),
                 **OSQP_SETTINGS)
        self._ws = ws
        inner = getattr(ws, "_solver", None)
        self._inner = (inner if inner is not None
                       and hasattr(inner, "update_data_vec") else None)
        self._zero_x, self._zero_y = np.zeros(NQ), np.zeros(rows)

    def closed_form_tick(self) -> None:
        """Record a tick solved by the closed-form point outside this
        object (the fused controller tick computes it in its kernel, with
        the same arithmetic as :func:`closed_form_point`); the program's
        bindings are then not updated for that tick."""
        self.last_path = "closed_form"
        self._osqp_last = False

    def reset_warm_start(self) -> None:
        """Drop the warm start (gait-state switch, failed solve): the next
        OSQP solve starts from its own problem's closed-form point with
        zero duals instead of the previous solution."""
        self._osqp_last = False

    # -- per tick ------------------------------------------------------------
    def update(self, p: QpProblem) -> None:
        """Stage one tick's numbers (and write them into the program's
        bindings for ``solver="drake"``)."""
        self._problem = p
        self._synced = False
        if self.solver == "drake":
            self.sync_program()

    def solve(self) -> QpSolution:
        if self.solver == "drake":
            self.last_path = "drake"
            self.sync_program()
            return _solve_with_drake(self._drake, self._prog, self.x,
                                     self._options)
        return self._solve_reduced(self._problem)

    def binding_data(self) -> dict:
        """The program's data read back from its bindings (tests): q (9),
        A (13x9: eq. 24 rows, q̈ box, τ box), l, u."""
        self.sync_program()
        n, m = NX, NQ + 2 * NJ
        q = np.zeros(n)
        q[:NQ] = self.linear.evaluator().a()
        A = np.zeros((m, n))
        A[:NQ, :] = self.eom.evaluator().GetDenseA()
        A[NQ + np.arange(NJ), 1 + np.arange(NJ)] = 1.0
        A[NQ + NJ + np.arange(NJ), NQ + np.arange(NJ)] = 1.0
        ev = (self.eom.evaluator(), self.qdd_box.evaluator(),
              self.tau_box.evaluator())
        return {"q": q, "A": A,
                "l": np.concatenate([e.lower_bound() for e in ev]),
                "u": np.concatenate([e.upper_bound() for e in ev])}

    def _stage(self, p: QpProblem) -> None:
        """Write one problem into the reduced workspace's arrays: q = −2 q̈*,
        l/u = [β, lo, b₁ − τ_lim] / [β, hi, b₁ + τ_lim], A's 25 values."""
        _stage_kernel(p.A_M, p.b_eq, p.qdd_star, p.qdd_lo, p.qdd_hi,
                      p.tau_lim, self._dyn_pos_flat, self._q, self._l,
                      self._u, self._Ax)

    def workspace_data(self) -> dict:
        """The reduced OSQP data (q 5, A 9x5 dense, l, u, P) for the staged
        problem (tests)."""
        self._stage(self._problem)
        A = np.zeros((self._m, NQ))
        A[self._A_rows, self._A_cols] = self._Ax
        return {"q": self._q.copy(), "A": A, "l": self._l.copy(),
                "u": self._u.copy(), "P": 2.0 * np.eye(NQ)}

    def _solve_reduced(self, p: QpProblem) -> QpSolution:
        x0, inside = closed_form_point(p)
        if inside:
            self.last_path = "closed_form"
            self._osqp_last = False
            return QpSolution(x0, QpStatus.SOLVED, 0)
        self.last_path = "osqp"
        self._stage(p)
        l, u = self._l, self._u
        ws, inner = self._ws, self._inner
        if not self._osqp_last:  # reset or closed-form ticks since
            ws.warm_start(x=x0[:NQ], y=self._zero_y)
        self._osqp_last = True
        if inner is not None:
            # osqp 1.x extension object: skips the Python wrapper's
            # per-call bookkeeping (derivative cache, result namespace).
            inner.update_data_vec(q=self._q, l=l, u=u)
            inner.update_data_mat(P_x=None, P_i=None, A_x=self._Ax, A_i=None)
            inner.solve()
            x5 = np.array(inner.solution.x, dtype=float)
            status_val, iters = inner.info.status_val, inner.info.iter
        else:  # pragma: no cover - other osqp versions
            ws.update(q=self._q, l=l, u=u, Ax=self._Ax)
            res = ws.solve(raise_error=False)
            x5 = np.array(res.x, dtype=float)
            status_val, iters = res.info.status_val, res.info.iter
        x = _with_tau(p.A_M, p.b_eq, x5)
        return QpSolution(x, _from_osqp_status(status_val, x), int(iters))


@kernel(types.void(R2, R1, R1, R1, R1, R1, I1, C1, C1, C1, C1))
def _stage_kernel(A, b_eq, qs, lo, hi, lim, pos, q, l, u, Ax):
    l[0] = u[0] = b_eq[0]
    for j in range(4):
        l[1 + j], u[1 + j] = lo[j], hi[j]
        l[5 + j] = b_eq[1 + j] - lim[j]
        u[5 + j] = b_eq[1 + j] + lim[j]
    for i in range(5):
        q[i] = -2.0 * qs[i]
        for j in range(5):
            Ax[pos[5 * i + j]] = A[i, j]


@kernel(C1(R2, R1, R1))
def _with_tau(A, b_eq, qdd):
    """x = [q̈, τ] with τ = A_M[1:] q̈ − b_eq[1:] (rows 1-4 of eq. 24)."""
    x = np.empty(9)
    for i in range(5):
        x[i] = qdd[i]
    for i in range(4):
        t = -b_eq[i + 1]
        for j in range(5):
            t += A[i + 1, j] * qdd[j]
        x[5 + i] = t
    return x


def safe_command(g, tau_friction, tau_lim) -> np.ndarray:
    """Failure fallback: gravity + friction compensation, clipped."""
    g = np.asarray(g, dtype=float)
    tf = np.asarray(tau_friction, dtype=float)
    tau = np.where(np.isfinite(g[1:]), g[1:], 0.0) + np.where(
        np.isfinite(tf), tf, 0.0)
    return np.clip(tau, -tau_lim, tau_lim)


class QpTickResult(NamedTuple):
    tau: np.ndarray        # 4, the command (clipped)
    qdd: np.ndarray        # 5, the QP's q̈ (0 after a failure)
    qdd_star: np.ndarray   # 5, eq. 21
    status: QpStatus
    fault: int


class VirtualMassController:
    """Eq. 21 + the QP of eqs. 22-27 + the safe command, one tick at a time
    (the logic of :class:`VirtualMassQP`, without the LeafSystem; the fused
    controller tick uses it too). Pure apart from the solver workspace."""

    def __init__(self, cfg: QpConfig, *, solver: str = "osqp") -> None:
        if solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {SOLVERS}, got {solver!r}")
        self.cfg = cfg
        self.kind = solver
        self.qp = (VirtualMassQpSolver(solver=solver)
                   if solver != "rebuilt" else None)
        self.last_solution: QpSolution | None = None
        self._z4, self._z5 = np.zeros(NJ), np.zeros(NQ)
        # Compile (or load) the kernels now, not in the first tick.
        p = build_problem(np.eye(NQ), self._z5, self._z5, GaitState.FLIGHT,
                          self._z5, self._z5, self._z5, self._z4, cfg)
        closed_form_point(p)
        if self.qp is not None and self.qp.solver == "osqp":
            self.qp._stage(p)
            _with_tau(p.A_M, p.b_eq, self._z5)

    def compute(self, dyn, tau_int, tau_des, v, tau_f,
                prev_state: int) -> QpTickResult:
        """One tick: (τ_motor, q̈, q̈*, status, fault bits)."""
        tau_int = np.asarray(tau_int, dtype=float)
        tau_des = np.asarray(tau_des, dtype=float)
        v = np.asarray(v, dtype=float)
        tau_f = np.asarray(tau_f, dtype=float)
        if (not isinstance(dyn, TickDynamics) or not dyn.valid
                or not math.isfinite(float(tau_int.dot(tau_int)
                                           + tau_des.dot(tau_des)
                                           + v.dot(v) + tau_f.dot(tau_f)))):
            return self.invalid()
        cur = dyn.current
        problem = build_problem(cur.M, cur.b, cur.g, dyn.gait_state, tau_int,
                                tau_des, v, tau_f, self.cfg)
        return self.solve(problem, int(dyn.gait_state), prev_state, cur.g,
                          tau_f)

    def invalid(self) -> QpTickResult:
        """The safe result for invalid inputs: zero torque (warm start
        dropped)."""
        if self.qp is not None:
            self.qp.reset_warm_start()
        return QpTickResult(self._z4.copy(), self._z5.copy(),
                            self._z5.copy(), QpStatus.INVALID_INPUT,
                            int(Fault.SENSOR_INVALID))

    def solve(self, problem: QpProblem, state: int, prev_state: int, g,
              tau_f) -> QpTickResult:
        """Solve one tick's problem (warm start dropped on a gait-state
        switch), then the safe command on failure and the final clip."""
        qp = self.qp
        if qp is None:
            sol = solve_rebuilt(problem)
        else:
            if state != prev_state:
                qp.reset_warm_start()
            qp.update(problem)
            sol = qp.solve()
        self.last_solution = sol
        fault = 0
        lim = problem.tau_lim
        if sol.success:
            x = sol.x
            tau, qdd = x[NQ:], x[:NQ]
            # The final clip (never beyond the limits), flagged when it
            # moves a torque by more than CLIP_TOLERANCE.
            t, lm = tau.tolist(), lim.tolist()
            moved = 0.0
            for j in range(NJ):
                if t[j] > lm[j]:
                    moved, t[j] = max(moved, t[j] - lm[j]), lm[j]
                elif t[j] < -lm[j]:
                    moved, t[j] = max(moved, -lm[j] - t[j]), -lm[j]
            if moved > CLIP_TOLERANCE:
                fault |= int(Fault.COMMAND_CLIPPED)
            clipped = np.array(t)
        else:
            if qp is not None:
                qp.reset_warm_start()
            clipped = safe_command(g, tau_f, lim)
            qdd = self._z5.copy()
            fault |= int(Fault.QP_FAILED)
        return QpTickResult(clipped, qdd, problem.qdd_star, sol.status, fault)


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
    def qp(self) -> VirtualMassQpSolver | None:
        """The built-once program and workspace (None for "rebuilt")."""
        return self._ctrl.qp

    @property
    def controller(self) -> VirtualMassController:
        return self._ctrl

    @property
    def last_solution(self) -> QpSolution | None:
        return self._ctrl.last_solution

    def compute(self, dyn, tau_int, tau_des, v, tau_f,
                prev_state: int) -> QpTickResult:
        """One tick: (τ_motor, q̈, q̈*, status, fault bits). Pure apart from
        the solver workspace (:meth:`VirtualMassController.compute`)."""
        return self._ctrl.compute(dyn, tau_int, tau_des, v, tau_f, prev_state)

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        prev = int(context.get_discrete_state(self._i_prev).get_value()[0])
        dyn = self._dyn.Eval(context)
        tau, qdd, qdd_star, status, fault = self._ctrl.compute(
            dyn, self._tau_int.Eval(context), self._tau_des.Eval(context),
            self._v.Eval(context), self._tau_f.Eval(context), prev)
        xd.get_mutable_vector(self._i_tau).SetFromVector(tau)
        xd.get_mutable_vector(self._i_qdd).SetFromVector(qdd)
        xd.get_mutable_vector(self._i_qdd_star).SetFromVector(qdd_star)
        xd.get_mutable_vector(self._i_status).SetAtIndex(0, float(status))
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, float(fault))
        state = int(dyn.gait_state) if isinstance(dyn, TickDynamics) else -1
        xd.get_mutable_vector(self._i_prev).SetAtIndex(0, float(state))

"""The virtual-mass QP (eqs. 22-27) as a formulation built once and
updated every tick, and its solvers.

:class:`VirtualMassQpSolver` (after dairlib's ``InverseDynamicsQp``) builds
the ``MathematicalProgram`` over [q̈, τ_motor] once and writes each tick's
problem into its bindings. Solvers: "osqp" (default; τ eliminated by rows
1-4 of eq. 24, the 5-variable QP in a persistent warm-started ``osqp``
workspace, the closed-form point when feasible) and "drake"
(``OsqpSolver().Solve`` on the full program), with the same
:data:`OSQP_SETTINGS`. The rebuilt-every-tick reference is
:class:`exo_drake.reference.virtual_mass_qp.RebuiltSolver`.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

from exo_drake.dynamics.jit import C1, I1, R1, R2, kernel, types
from exo_drake.control.blocks.qp_problem import (NJ, NQ, NX, S_T, QpProblem,
                                                 QpStatus, closed_form_point)

try:  # optional: the persistent warm-started workspace
    import osqp as _osqp
    import scipy.sparse as _sparse
except ImportError:  # pragma: no cover - depends on the environment
    _osqp = None

SOLVERS = ("osqp", "drake")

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


class QpSolution(NamedTuple):
    x: np.ndarray      # 9 = [q̈, τ_motor] (NaN if no solution)
    status: QpStatus
    iterations: int    # OSQP iterations; 0 for the closed-form point

    @property
    def success(self) -> bool:
        return self.status in (QpStatus.SOLVED, QpStatus.SOLVED_INACCURATE)


def drake_options() -> SolverOptions:
    """Drake's OSQP options with :data:`OSQP_SETTINGS`."""
    opts = SolverOptions()
    sid = OsqpSolver().solver_id()
    for k, val in OSQP_SETTINGS.items():
        opts.SetOption(sid, k, val)
    return opts


# OSQP's status value -> QpStatus (any other: SOLVER_FAILED); both QPs.
OSQP_STATUS = {1: QpStatus.SOLVED, 2: QpStatus.SOLVED_INACCURATE,
               3: QpStatus.INFEASIBLE, 4: QpStatus.INFEASIBLE}


def _all_finite(x: np.ndarray) -> bool:
    """All entries finite (x·x overflows only for |x| > 1e154: invalid too)."""
    return math.isfinite(float(x.dot(x)))


def _from_osqp_status(status_val: int, x: np.ndarray) -> QpStatus:
    st = OSQP_STATUS.get(int(status_val), QpStatus.SOLVER_FAILED)
    if st in (QpStatus.SOLVED, QpStatus.SOLVED_INACCURATE) and not _all_finite(
            x):
        return QpStatus.SOLVER_FAILED
    return st


def solve_with_drake(solver: OsqpSolver, prog: MathematicalProgram,
                     x_vars, options: SolverOptions) -> QpSolution:
    """``solver.Solve(prog)`` as a :class:`QpSolution` over ``x_vars``."""
    result = solver.Solve(prog, None, options)
    details = result.get_solver_details()
    x = np.asarray(result.GetSolution(x_vars), dtype=float)
    return QpSolution(x, _from_osqp_status(details.status_val, x),
                      int(details.iter))


class OsqpWorkspace:
    """One persistent OSQP problem with :data:`OSQP_SETTINGS`, set up and
    warm started through osqp's Python interface and, with osqp 1.x,
    updated and solved through its extension object: the interface's
    per-call bookkeeping (the bounds clipped with two constant lookups, the
    derivative cache, a results namespace of every info field) costs more
    than a small solve (docs/performance.md). Both QPs' persistent
    workspaces are one of these."""

    def __init__(self, P, q, A, lo, hi) -> None:
        ws = _osqp.OSQP()
        ws.setup(P, q, A, lo, hi, **OSQP_SETTINGS)
        self._ws = ws
        inner = getattr(ws, "_solver", None)
        self._inner = (inner if inner is not None
                       and hasattr(inner, "update_data_vec") else None)
        self._inf = float(ws.constant("OSQP_INFTY"))

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        """The next solve's start (OSQP takes z = A x with the A it holds
        then: the order of this and :meth:`update` matters)."""
        self._ws.warm_start(x=x, y=y)

    def update(self, *, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               Px: np.ndarray | None = None,
               Ax: np.ndarray | None = None) -> None:
        """q, the bounds (clipped to ±OSQP_INFTY, as the interface does)
        and the values of P and A in their CSC order (None: unchanged)."""
        inner = self._inner
        if inner is None:   # pragma: no cover - other osqp versions
            self._ws.update(q=q, l=lo, u=hi, Px=Px, Ax=Ax)
            return
        inner.update_data_vec(q=q, l=np.maximum(lo, -self._inf),
                              u=np.minimum(hi, self._inf))
        inner.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)

    def solve(self) -> tuple[np.ndarray, int, int]:
        """x (a copy), OSQP's status value and iterations."""
        inner = self._inner
        if inner is None:   # pragma: no cover - other osqp versions
            res = self._ws.solve(raise_error=False)
            return (np.array(res.x, dtype=float), int(res.info.status_val),
                    int(res.info.iter))
        inner.solve()
        return (np.array(inner.solution.x, dtype=float),
                int(inner.info.status_val), int(inner.info.iter))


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
            raise ValueError("solver: must be 'osqp' or 'drake', got "
                             f"{solver!r}")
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
        self._options = drake_options()
        self._ws = None
        self._problem: QpProblem | None = None
        self._synced = True
        self._osqp_last = False  # the workspace holds a usable warm start
        self.last_path = ""
        if self.solver == "osqp":
            self._setup_workspace()

    @property
    def takes_closed_form(self) -> bool:
        """Whether the controller may take the closed-form point instead of
        a solve (the reduced workspace; "drake" solves every tick)."""
        return self.solver == "osqp"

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
        self._ws = OsqpWorkspace(P, self._q, A, -np.ones(rows), np.ones(rows))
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
            return solve_with_drake(self._drake, self._prog, self.x,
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
        if not self._osqp_last:  # reset or closed-form ticks since
            self._ws.warm_start(x0[:NQ], self._zero_y)
        self._osqp_last = True
        self._ws.update(q=self._q, lo=self._l, hi=self._u, Ax=self._Ax)
        x5, status_val, iters = self._ws.solve()
        x = _with_tau(p.A_M, p.b_eq, x5)
        return QpSolution(x, _from_osqp_status(status_val, x), iters)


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

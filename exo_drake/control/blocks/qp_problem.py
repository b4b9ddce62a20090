"""The numbers of the virtual-mass QP (eqs. 21, 24-27), its closed-form
point and the safe-command policy -- compiled, shared by every solver.

    q̈* = M_virt⁻¹ (τ_int − τ_int*)                                      (21)
    min ‖q̈ − q̈*‖²                                                    (22-23)
    s.t. (M_i + I_r) q̈ − Sᵀ τ_motor = −b_i − g_i + τ_int − Sᵀ τ_fc      (24)
         |τ_motor,j| <= min(τ_max, P_max / |q̇_j|)                    (25-26)
         (−q̇_max − q̇_j)/Δt <= q̈_j <= (q̇_max − q̇_j)/Δt              (27)

over x = [q̈ (5), τ_motor (4)]; M_virt from Table IV (single / double
stance; flight as double). Derived choices: ``− Sᵀ τ_fc`` (the
compensation is along the motion) and the rotor inertia I_r (1.87 kg m²,
``include_rotor_inertia``). :func:`qp_step` takes the closed-form point when
it meets eqs. 25-27; :func:`finish_core` commands zero torque for invalid
inputs, gravity + friction after a failed solve, and clips last. The
derivations: docs/architecture.md, "VirtualMassQP".
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np

from exo_drake.dynamics.jit import (B1, C1, F8, I8, R1, R2, Tuple,
                                    config_array, core, kernel, record, sumsq)
from exo_drake.config.params import ExoParams, VirtualMass
from exo_drake.ports import GaitState

NQ, NJ, NX = 5, 4, 9
S_T = np.vstack([np.zeros((1, NJ)), np.eye(NJ)])  # Sᵀ
CLIP_TOLERANCE = 1e-2  # Nm; a larger change by the final clip is flagged
UNBOUNDED = 1e30      # a dropped bound (OSQP's infinity)
_SINGLE = (GaitState.LEFT_STANCE, GaitState.RIGHT_STANCE)

# The output vector of one QP step (qp_step): the result [τ (4), q̈ (5),
# q̈* (5), status, fault, flags], then the problem for the solver and the
# safe command [A_M (25, row-major), b_eq (5), q̈* (5), lo (4), hi (4),
# τ_lim (4), g (5), τ_fc (4)] -- one array: each returned array costs ~1 µs.
R_TAU, R_QDD, R_QDS = slice(0, 4), slice(4, 9), slice(9, 14)
R_STATUS, R_FAULT, R_FLAGS = 14, 15, 16
RESULT_SIZE = 17
_P = RESULT_SIZE
P_A, P_BEQ, P_QS = slice(_P, _P + 25), slice(_P + 25, _P + 30), \
    slice(_P + 30, _P + 35)
P_LO, P_HI, P_LIM = slice(_P + 35, _P + 39), slice(_P + 39, _P + 43), \
    slice(_P + 43, _P + 47)
P_G, P_TF = slice(_P + 47, _P + 52), slice(_P + 52, _P + 56)
STEP_SIZE = _P + 56
# Flags: what the caller still has to do.
NEED_QP = 1   # the closed-form point is not the solution: solve
INVALID = 2   # invalid inputs: the safe result is in place (drop warm start)
SWITCH = 4    # the gait state changed since the last tick (drop warm start)


class QpStatus(enum.IntEnum):
    """Code on the ``solver_status`` port."""

    SOLVED = 0
    SOLVED_INACCURATE = 1
    INFEASIBLE = 2
    SOLVER_FAILED = 3
    INVALID_INPUT = 4
    NOT_RUN = 5


def virtual_mass_diagonal(vm: VirtualMass) -> np.ndarray:
    """Table IV row -> diag entries [backpack, thigh, shank, thigh, shank]."""
    return np.array([vm.backpack, vm.thigh, vm.shank, vm.thigh, vm.shank],
                    dtype=float)


class QpConfig(NamedTuple):
    """The numbers eqs. 21-27 use (:meth:`from_params`)."""

    torque_max: float
    power_max: float
    velocity_max: float
    dt: float
    rotor_inertia: float          # apparent, per joint [kg m^2]
    include_rotor_inertia: bool
    m_virt_single: np.ndarray     # 5 diagonal entries [kg m^2]
    m_virt_double: np.ndarray

    @classmethod
    def from_params(cls, params: ExoParams, *,
                    include_rotor_inertia: bool = True) -> "QpConfig":
        lim = params.limits
        return cls(float(lim.torque_max), float(lim.power_max),
                   float(lim.velocity_max), float(params.control_period),
                   float(params.drive.apparent_inertia),
                   bool(include_rotor_inertia),
                   config_array(virtual_mass_diagonal(
                       params.virtual_mass_single)),
                   config_array(virtual_mass_diagonal(
                       params.virtual_mass_double)))

    @property
    def rotor(self) -> float:
        """I_r as eq. 24 uses it (0 without rotor inertia)."""
        return self.rotor_inertia if self.include_rotor_inertia else 0.0

    def m_virt(self, state: GaitState) -> np.ndarray:
        """Table IV diagonal: single stance, or double stance / flight."""
        return (self.m_virt_single if state in _SINGLE
                else self.m_virt_double).copy()


QP_T = record(QpConfig, m_virt_single=1, m_virt_double=1)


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


# -- eqs. 21, 25-27 --------------------------------------------------------
@core
def desired_acceleration_core(tau_int, tau_des, m_virt):
    """Eq. 21 with a diagonal M_virt."""
    out = np.empty(tau_int.shape[0])
    for i in range(tau_int.shape[0]):
        out[i] = (tau_int[i] - tau_des[i]) / m_virt[i]
    return out


@core
def torque_limit_core(v_joint, t_max, p_max):
    """Eqs. 25-26: min(τ_max, P_max/|q̇|) per joint, written as
    P_max / max(|q̇|, P_max/τ_max) (τ_max at q̇ = 0, no division by 0)."""
    out = np.empty(v_joint.shape[0])
    speed_floor = p_max / t_max
    for j in range(v_joint.shape[0]):
        out[j] = p_max / max(abs(v_joint[j]), speed_floor)
    return out


@core
def acceleration_bounds_core(v_joint, v_max, dt):
    """Eq. 27: q̈ bounds so that |q̇ + q̈ Δt| <= q̇_max at the next tick."""
    n = v_joint.shape[0]
    lo, hi = np.empty(n), np.empty(n)
    for j in range(n):
        lo[j] = (-v_max - v_joint[j]) / dt
        hi[j] = (v_max - v_joint[j]) / dt
    return lo, hi


@core
def problem_core(cfg, state, M, b, g, tau_int, tau_des, v, tau_f):
    """The arrays of :class:`QpProblem` for the current model (A_M
    flattened row-major)."""
    m_virt = cfg.m_virt_single if (state == 1 or state == 2) \
        else cfg.m_virt_double
    rotor = cfg.rotor_inertia if cfg.include_rotor_inertia else 0.0
    A = np.empty((5, 5))
    b_eq = np.empty(5)
    for i in range(5):
        for j in range(5):
            A[i, j] = M[i, j]
        b_eq[i] = tau_int[i] - b[i] - g[i]
    qs = desired_acceleration_core(tau_int, tau_des, m_virt)
    for j in range(4):
        A[j + 1, j + 1] += rotor
        b_eq[j + 1] -= tau_f[j]
    lo, hi = acceleration_bounds_core(v[1:], cfg.velocity_max, cfg.dt)
    lim = torque_limit_core(v[1:], cfg.torque_max, cfg.power_max)
    return A.ravel(), b_eq, qs, lo, hi, lim


@core
def closed_form_core(A, b_eq, qs, lo, hi, lim):
    """[q̈ (5), τ (4), inside-the-bounds flag (1)] (module docstring)."""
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


# -- the safe-command policy and the final clip ----------------------------
@core
def clip_core(tau, lim):
    """(τ clipped to ±lim, the largest change)."""
    out = np.empty(tau.shape[0])
    moved = 0.0
    for j in range(tau.shape[0]):
        t, lj = tau[j], lim[j]
        if t > lj:
            moved, t = max(moved, t - lj), lj
        elif t < -lj:
            moved, t = max(moved, -lj - t), -lj
        out[j] = t
    return out, moved


@core
def finish_core(res, success, status, x, lim, g, tau_f):
    """Write the command of a solve into the result vector ``res``: the
    solution's τ clipped (``COMMAND_CLIPPED`` above the tolerance) and its
    q̈; after a failure gravity + friction compensation, clipped, q̈ = 0,
    ``QP_FAILED``."""
    if success:
        tau, moved = clip_core(x[5:9], lim)              # x = [q̈ (5), τ (4)]
        for i in range(5):
            res[R_QDD.start + i] = x[i]
        res[R_FAULT] = 64.0 if moved > CLIP_TOLERANCE else 0.0
    else:
        raw = np.empty(4)
        for j in range(4):
            gj = g[1 + j] if math.isfinite(g[1 + j]) else 0.0
            fj = tau_f[j] if math.isfinite(tau_f[j]) else 0.0
            raw[j] = gj + fj
        tau, _ = clip_core(raw, lim)
        for i in range(5):
            res[R_QDD.start + i] = 0.0
        res[R_FAULT] = 4.0                              # QP_FAILED
    for j in range(4):
        res[R_TAU.start + j] = tau[j]
    res[R_STATUS] = float(status)


@core
def qp_step(cfg, valid, state, prev_state, M, b, g, tau_int, tau_des, v,
            tau_f, closed_form):
    """The compiled part of one QP tick: the step vector (STEP_SIZE, the
    layout above). Invalid inputs: the safe zero command (flag INVALID).
    Otherwise the problem of eqs. 21, 24-27 and, with ``closed_form``, its
    closed-form point: when that satisfies the bounds the result is
    complete (clipped); else flag NEED_QP and the problem is for the
    solver. SWITCH: the gait state differs from ``prev_state``."""
    out = np.zeros(STEP_SIZE)
    res = out[:RESULT_SIZE]
    res[R_STATUS] = 4.0                                 # INVALID_INPUT
    res[R_FAULT] = 2.0                                  # SENSOR_INVALID
    flags = 0
    if not valid or not math.isfinite(
            sumsq(tau_int) + sumsq(tau_des) + sumsq(v) + sumsq(tau_f)):
        res[R_FLAGS] = INVALID
        return out
    A, b_eq, qs, lo, hi, lim = problem_core(cfg, state, M, b, g, tau_int,
                                            tau_des, v, tau_f)
    if state != prev_state:
        flags |= SWITCH
    for i in range(5):
        res[R_QDS.start + i] = qs[i]
    cf = closed_form_core(A.reshape((5, 5)), b_eq, qs, lo, hi, lim)
    if closed_form and cf[9] > 0.0:
        finish_core(res, True, 0, cf, lim, g, tau_f)    # SOLVED
    else:
        flags |= NEED_QP
        out[P_A] = A
        out[P_BEQ], out[P_QS], out[P_G] = b_eq, qs, g
        out[P_LO], out[P_HI], out[P_LIM], out[P_TF] = lo, hi, lim, tau_f
    res[R_FLAGS] = flags
    return out


qp_tick = kernel(C1(QP_T, B1, I8, I8, R2, R1, R1, R1, R1, R1, R1, B1))(qp_step)


@kernel(C1(R1, B1, I8, R1))
def qp_finish(step, success, status, x):
    """The result vector of a step (:func:`qp_step`, flag NEED_QP) after
    the solver: :func:`finish_core` with the solution ``x`` [q̈, τ] and
    the step's τ_lim, g, τ_fc."""
    res = step[:RESULT_SIZE].copy()
    finish_core(res, success, status, x, step[P_LIM], step[P_G], step[P_TF])
    return res


def step_problem(step: np.ndarray) -> QpProblem:
    """The :class:`QpProblem` in a step vector (views)."""
    return QpProblem(step[P_A].reshape(NQ, NQ), step[P_BEQ], step[P_QS],
                     step[P_LO], step[P_HI], step[P_LIM])


# -- Python entry points (tests, the simplified controller) ----------------
def _f(x) -> np.ndarray:
    return np.atleast_1d(np.asarray(x, dtype=float))


_clip = kernel(Tuple((C1, F8))(R1, R1))(clip_core)


_closed_form = kernel(C1(R2, R1, R1, R1, R1, R1))(closed_form_core)
# eqs. 21, 25-26, 27 for Python callers (arguments converted)
desired_acceleration = kernel(C1(R1, R1, R1))(desired_acceleration_core)
torque_limit = kernel(C1(R1, F8, F8))(torque_limit_core)
acceleration_bounds = kernel(Tuple((C1, C1))(R1, F8, F8))(
    acceleration_bounds_core)


def clip_command(tau, tau_lim) -> tuple[np.ndarray, float]:
    """The final clip: (τ within ±τ_lim, the largest change [Nm])."""
    out, moved = _clip(_f(tau), _f(tau_lim))
    return out, float(moved)


def build_problem(M, b, g, state: GaitState, tau_int, tau_int_desired, v,
                  tau_friction, cfg: QpConfig) -> QpProblem:
    """Eqs. 21, 24-27 for the current model (M, b, g) -- see the module
    docstring for the friction sign and the rotor inertia."""
    step = qp_tick(
        cfg, True, int(state), int(state), _f(M).reshape(NQ, NQ), _f(b),
        _f(g), _f(tau_int), _f(tau_int_desired), _f(v), _f(tau_friction),
        False)
    if int(step[R_FLAGS]) & INVALID:
        raise ValueError("build_problem: non-finite input")
    return step_problem(step.copy())


def closed_form_point(p: QpProblem) -> tuple[np.ndarray, bool]:
    """The minimiser of ‖q̈ − q̈*‖² on the backpack row of eq. 24 alone,
    with τ from rows 1-4, as x = [q̈, τ] (9); and whether it satisfies
    eqs. 25-27 exactly (then it is the QP's solution)."""
    x = _closed_form(p.A_M, p.b_eq, p.qdd_star, p.qdd_lo, p.qdd_hi,
                     p.tau_lim)
    return x[:NX], bool(x[NX] > 0.0)


def relax_speed_box(p: QpProblem) -> QpProblem | None:
    """The problem to solve when ``p`` is infeasible because a joint is
    already beyond q̇_max (eq. 27's box then excludes q̈ = 0) and eqs. 25-26
    cannot brake it back within one tick (e.g. 3.06 rad/s: q̈ <= -20
    rad/s² asked of a knee held to P_max/|q̇| = 32.7 Nm). For each such
    joint the box is dropped and its q̈* becomes the box's bound nearest
    zero, so the QP brakes it as hard as the torque limits allow while
    the other joints keep eqs. 21 and 27. None when no joint's box excludes
    zero (the infeasibility is not the speed box's)."""
    lo, hi = np.asarray(p.qdd_lo), np.asarray(p.qdd_hi)
    over = (lo > 0.0) | (hi < 0.0)
    if not over.any():
        return None
    qs = np.array(p.qdd_star, dtype=float)
    qs[1:] = np.where(over, np.where(hi < 0.0, hi, lo), qs[1:])
    return p._replace(qdd_star=qs,
                      qdd_lo=np.where(over, -UNBOUNDED, lo),
                      qdd_hi=np.where(over, UNBOUNDED, hi))


def safe_command(g, tau_friction, tau_lim) -> np.ndarray:
    """Failure fallback: gravity + friction compensation, clipped."""
    step = np.zeros(STEP_SIZE)
    step[P_LIM], step[P_G], step[P_TF] = _f(tau_lim), _f(g), _f(tau_friction)
    return qp_finish(step, False, int(QpStatus.SOLVER_FAILED),
                     np.zeros(NX))[R_TAU]

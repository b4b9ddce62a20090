"""Interaction-torque estimator, Section III-A (eqs. 15-19).

With ``M q̈ + b + g = Sᵀ τ_joint + τ_int + Jᵀ F`` and
``m_i = −Sᵀ τ_joint + b_i + g_i (+ M_i q̈ if use_acceleration)``:

* single stance (eq. 15): τ_int = m_ls or m_rs;
* double stance (eqs. 16-19), method "bounded" (default): the ratio rows
  (α of eq. 8, γ of eq. 18) give F_l = α F_y (γ, 1), F_r = (F_r,x, (1 − α) F_y);
  z = [F_y, F_r,x] in least squares from m_ls − m_rs, |F_r,x| bounded by the
  friction cone, then ``τ_int = α (m_ls − J_r,lsᵀ F_r) + (1 − α) (m_rs − J_l,rsᵀ F_l)``
  -- continuous across the stance switches; "eq19": the literal solve;
* flight: double stance at the held α.

Invalid τ_joint, q̈ or dynamics hold the last estimate (``SENSOR_INVALID``);
a non-finite γ is 0 (``GRF_INVALID``). With load cells (``load_cells``) the
double-stance split uses the exo's own ankle forces instead of α, γ
(:func:`estimate_split_core`); ``inertia_gain`` is β of β M_i q̈. One
implementation, :func:`estimate_core`; its LeafSystem is
:class:`~exo_drake.control.blocks.estimator_system.InteractionTorqueEstimator`.
Derivation: docs/architecture.md, "InteractionTorqueEstimator".
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from exo_drake.dynamics.jit import (B1, C1, C2, F8, I8, R1, R2, Tuple,
                                    all_finite, core, kernel, record)
from exo_drake.control.blocks.stance_dynamics import TickDynamics
from exo_drake.ports import Fault

NQ = 5
NO_LOAD_CELLS = ("WECC: no load cell readings (the robot has none, or they "
                 "failed): the exo's ankle forces are split by the plates' "
                 "alpha and gamma (the paper's eqs. 16-19)")
# A footplate carrying less than this ground force [N] is off the ground
# (plate_airborne_core); the ground truth's rule (station/cuffs.py).
FOOT_ON_GROUND_FORCE = 20.0
METHODS = ("bounded", "eq19")
_EPS = float(np.finfo(float).eps)


class EstimatorConfig(NamedTuple):
    """What :func:`estimate_core` needs (:meth:`make`)."""

    bounded: bool      # method "bounded" (else the literal "eq19")
    use_qdd: bool      # add M_i q̈ (the paper neglects it, eq. 15)
    mu: float          # friction coefficient of the right-foot cone
    load_cells: bool = False    # the exo's own ankle forces (load cells)
    inertia_gain: float = 1.0   # β of β M_i q̈ (use_qdd only)

    @classmethod
    def make(cls, *, method: str = "bounded", use_acceleration: bool = False,
             friction_coefficient: float = 1.0, load_cells: bool = False,
             inertia_gain: float = 1.0) -> "EstimatorConfig":
        if method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, "
                             f"got {method!r}")
        if not (math.isfinite(friction_coefficient)
                and friction_coefficient >= 0):
            raise ValueError("friction_coefficient: must be a finite value "
                             f">= 0, got {friction_coefficient}")
        return cls(method == "bounded", bool(use_acceleration),
                   float(friction_coefficient), bool(load_cells),
                   float(inertia_gain))


ESTIMATOR_T = record(EstimatorConfig)


class DoubleStanceSolution(NamedTuple):
    tau_int: np.ndarray  # 5
    F_l: np.ndarray      # [F_l,x, F_l,y] ground on left foot [N]
    F_r: np.ndarray      # [F_r,x, F_r,y] ground on right foot [N]


@core
def residual_core(M, b, g, tau_joint, qdd, use_qdd):
    """m_i = −Sᵀ τ_joint + b_i + g_i (+ M_i q̈): eq. 15's right-hand side."""
    m = np.empty(5)
    for i in range(5):
        m[i] = b[i] + g[i]
        if i > 0:
            m[i] -= tau_joint[i - 1]
        if use_qdd:
            acc = 0.0
            for j in range(5):
                acc += M[i, j] * qdd[j]
            m[i] += acc
    return m


@core
def _forces_core(m_ls, m_rs, Jr, Jl, a, gamma, mu, f_y, f_rx):
    """[τ_int (5), F_l (2), F_r (2), 1] from the two force unknowns."""
    c = 1.0 - a
    out = np.empty(10)
    F_lx, F_ly = a * gamma * f_y, a * f_y
    F_ry = c * f_y
    bound = mu * max(F_ry, 0.0)
    F_rx = min(bound, max(-bound, f_rx))
    for i in range(5):
        out[i] = (a * (m_ls[i] - (F_rx * Jr[0, i] + F_ry * Jr[1, i]))
                  + c * (m_rs[i] - (F_lx * Jl[0, i] + F_ly * Jl[1, i])))
    out[5], out[6], out[7], out[8], out[9] = F_lx, F_ly, F_rx, F_ry, 1.0
    return out


@core
def double_stance_core(m_ls, m_rs, Jr, Jl, a, gamma, mu):
    """Method "bounded": the force unknowns z = [F_y, F_r,x] from the
    difference of the two stance blocks, D N z = m_ls − m_rs, with
    J_rᵀ F_r − J_lᵀ F_l = J_r[0] F_rx + (c J_r[1] − a γ J_l[0] − a J_l[1]) F_y
    (c = 1 − α), by the 2x2 normal equations (Cramer; the minimum-norm
    least-squares solution if they are singular). Returns
    [τ_int, F_l, F_r, 1]."""
    c = 1.0 - a
    uu = uw = ww = ud = wd = 0.0
    for i in range(5):
        u = c * Jr[1, i] - a * (gamma * Jl[0, i] + Jl[1, i])
        w = Jr[0, i]
        d = m_ls[i] - m_rs[i]
        uu += u * u
        uw += u * w
        ww += w * w
        ud += u * d
        wd += w * d
    det = uu * ww - uw * uw
    if det > 1e-12 * max(uu * ww, 1e-300):
        return _forces_core(m_ls, m_rs, Jr, Jl, a, gamma, mu,
                            (ww * ud - uw * wd) / det,
                            (uu * wd - uw * ud) / det)
    A = np.empty((5, 2))
    rhs = np.empty(5)
    for i in range(5):
        A[i, 0] = c * Jr[1, i] - a * (gamma * Jl[0, i] + Jl[1, i])
        A[i, 1] = Jr[0, i]
        rhs[i] = m_ls[i] - m_rs[i]
    z = np.linalg.lstsq(A, rhs, rcond=5.0 * _EPS)[0]
    return _forces_core(m_ls, m_rs, Jr, Jl, a, gamma, mu, z[0], z[1])


@core
def eq19_matrix_core(Jr, Jl, alpha, gamma):
    """K of eq. 19 (12x9) for ξ = [F_r,x, F_r,y, F_l,x, F_l,y, τ_int],
    with the α row written from eq. 8 without division."""
    K = np.zeros((12, 9))
    for i in range(5):
        K[i, 0], K[i, 1] = Jr[0, i], Jr[1, i]
        K[5 + i, 2], K[5 + i, 3] = Jl[0, i], Jl[1, i]
        K[i, 4 + i] = 1.0
        K[5 + i, 4 + i] = 1.0
    K[10, 3] = 1.0 - alpha   # (1 − α) F_l,y
    K[10, 1] = -alpha        # − α F_r,y
    K[11, 2] = 1.0           # F_l,x
    K[11, 3] = -gamma        # − γ F_l,y
    return K


@core
def eq19_core(m_ls, m_rs, Jr, Jl, alpha, gamma):
    """The literal eq. 19: K ξ = m in least squares (SVD, minimum norm);
    [τ_int, F_l, F_r, 1]."""
    m = np.zeros(12)
    m[:5] = m_ls
    m[5:10] = m_rs
    xi = np.linalg.lstsq(eq19_matrix_core(Jr, Jl, alpha, gamma), m,
                         rcond=12.0 * _EPS)[0]
    out = np.empty(10)
    out[:5] = xi[4:9]
    out[5], out[6], out[7], out[8] = xi[2], xi[3], xi[0], xi[1]
    out[9] = 1.0
    return out


@core
def estimate_forces_core(cfg, state, alpha, valid, Mls, bls, gls, Mrs, brs,
                         grs, Jr, Jl, tau_joint, gamma, qdd, last):
    """:func:`estimate_core` with the foot forces of its double-stance
    solve: ([τ_int (5), F_l (2), F_r (2), 1], Fault bits); the forces are
    zero in single stance and after an invalid input (the held estimate)."""
    sol = np.zeros(10)
    if not valid or not all_finite(tau_joint) or (cfg.use_qdd
                                               and not all_finite(qdd)):
        sol[:5] = last
        return sol, 2                                 # SENSOR_INVALID
    qdd = qdd * cfg.inertia_gain                      # β M_i q̈
    fault = 0
    if not math.isfinite(gamma):
        gamma, fault = 0.0, 1                         # GRF_INVALID
    if state == 1:
        sol[:5] = residual_core(Mls, bls, gls, tau_joint, qdd, cfg.use_qdd)
    elif state == 2:
        sol[:5] = residual_core(Mrs, brs, grs, tau_joint, qdd, cfg.use_qdd)
    else:
        m_ls = residual_core(Mls, bls, gls, tau_joint, qdd, cfg.use_qdd)
        m_rs = residual_core(Mrs, brs, grs, tau_joint, qdd, cfg.use_qdd)
        if cfg.bounded:
            sol = double_stance_core(m_ls, m_rs, Jr, Jl, alpha, gamma, cfg.mu)
        else:
            sol = eq19_core(m_ls, m_rs, Jr, Jl, alpha, gamma)
    if not all_finite(sol[:5]):  # cannot happen with finite inputs
        sol[:] = 0.0
        sol[:5] = last
        return sol, 2
    return sol, fault


@core
def estimate_core(cfg, state, alpha, valid, Mls, bls, gls, Mrs, brs, grs, Jr,
                  Jl, tau_joint, gamma, qdd, last):
    """One estimate (module docstring): (τ_int (5), Fault bits) from the
    tick's dynamics (gait state, α, valid, both stance models, the
    free-ankle Jacobians), τ_joint, γ, q̈ and the held estimate."""
    sol, fault = estimate_forces_core(cfg, state, alpha, valid, Mls, bls,
                                      gls, Mrs, brs, grs, Jr, Jl, tau_joint,
                                      gamma, qdd, last)
    return sol[:5].copy(), fault


@core
def plate_airborne_core(fz):
    """Weight, 1 (plate off the ground) to 0 (on it), of the person's load
    on a footplate in the interaction: a plate whose ground force fz [N]
    is below FOOT_ON_GROUND_FORCE passes nothing to the ground, one above
    twice it passes everything (linear between) -- the rule by which the
    simulation's ground truth counts the shoe and strap of a grounded foot
    as the ground's, not the person's (station/cuffs.py)."""
    return min(max(2.0 - fz / FOOT_ON_GROUND_FORCE, 0.0), 1.0)


@core
def exo_ankle_forces_core(grf, load):
    """Γ (4) = per side [x, z] the external force on the exo's foot other
    than the person's interaction: the plate's ground force plus the
    person's load on the plate (load cell: shoe and strap) weighted by
    1 − :func:`plate_airborne_core` (a lifted foot's load is the person
    carrying the exo's foot, part of τ_int)."""
    out = np.empty(4)
    for s_ in range(2):
        w = 1.0 - plate_airborne_core(grf[2 * s_ + 1])
        out[2 * s_] = grf[2 * s_] + w * load[2 * s_]
        out[2 * s_ + 1] = grf[2 * s_ + 1] + w * load[2 * s_ + 1]
    return out


@core
def plate_alpha_core(grf):
    """α of eq. 8 from the plates' vertical forces (0.5 below 1 N in all),
    every tick whatever the gait state: the α-blend in which the ground
    truth is defined (station/cuffs.py)."""
    fl, fr = max(grf[1], 0.0), max(grf[3], 0.0)
    return fl / (fl + fr) if fl + fr > 1.0 else 0.5


@core
def estimate_split_core(cfg, state, alpha, valid, Mls, bls, gls, Mrs, brs,
                        grs, Jr, Jl, tau_joint, gamma, qdd, last, grf, load):
    """The estimate in both stance models: (τ_int (5), τ_ls (5), τ_rs (5),
    Fault bits, whether the load cells were used).

    With ``cfg.load_cells`` and finite readings, eqs. 16-17 with the exo's
    own ankle forces Γ measured (:func:`exo_ankle_forces_core`) instead of
    split by α and γ: τ_ls = m_ls − J_r,lsᵀ Γ_r, τ_rs = m_rs − J_l,rsᵀ Γ_l
    -- the tension case (Γ_z < 0, the trailing exo leg pulling its foot
    up) included -- and τ_int = α τ_ls + (1 − α) τ_rs with α of the plates
    (:func:`plate_alpha_core`), exactly eq. 15 where the other plate is
    unloaded. Otherwise (no load cells, or a non-finite reading) the
    paper's estimate (:func:`estimate_forces_core`): τ_ls, τ_rs from its
    foot forces in double stance, both τ_int in single stance."""
    if (cfg.load_cells and valid and all_finite(load) and all_finite(grf)
            and all_finite(tau_joint)
            and not (cfg.use_qdd and not all_finite(qdd))):
        qb = qdd * cfg.inertia_gain                   # β M_i q̈
        m_ls = residual_core(Mls, bls, gls, tau_joint, qb, cfg.use_qdd)
        m_rs = residual_core(Mrs, brs, grs, tau_joint, qb, cfg.use_qdd)
        G = exo_ankle_forces_core(grf, load)
        t_ls = np.empty(5)
        t_rs = np.empty(5)
        for i in range(5):
            t_ls[i] = m_ls[i] - (Jr[0, i] * G[2] + Jr[1, i] * G[3])
            t_rs[i] = m_rs[i] - (Jl[0, i] * G[0] + Jl[1, i] * G[1])
        a = plate_alpha_core(grf)
        tau = a * t_ls + (1.0 - a) * t_rs
        return tau, t_ls, t_rs, 0, True
    sol, fault = estimate_forces_core(cfg, state, alpha, valid, Mls, bls,
                                      gls, Mrs, brs, grs, Jr, Jl, tau_joint,
                                      gamma, qdd, last)
    tau = sol[:5].copy()
    t_ls = tau.copy()
    t_rs = tau.copy()
    if fault != 2 and state != 1 and state != 2:
        qb = qdd * cfg.inertia_gain
        m_ls = residual_core(Mls, bls, gls, tau_joint, qb, cfg.use_qdd)
        m_rs = residual_core(Mrs, brs, grs, tau_joint, qb, cfg.use_qdd)
        for i in range(5):
            t_ls[i] = m_ls[i] - (Jr[0, i] * sol[7] + Jr[1, i] * sol[8])
            t_rs[i] = m_rs[i] - (Jl[0, i] * sol[5] + Jl[1, i] * sol[6])
    return tau, t_ls, t_rs, fault, False


estimate_tick = kernel(
    Tuple((C1, I8))(ESTIMATOR_T, I8, F8, B1, R2, R1, R1, R2, R1, R1, R2, R2, R1, F8, R1, R1))(estimate_core)


estimate_split_tick = kernel(
    Tuple((C1, C1, C1, I8, B1))(ESTIMATOR_T, I8, F8, B1, R2, R1, R1, R2, R1,
                                R1, R2, R2, R1, F8, R1, R1, R1, R1))(
    estimate_split_core)
_residual = kernel(C1(R2, R1, R1, R1, R1, B1))(residual_core)


@kernel(C1(R1, R1, R2, R2, F8, F8, F8, B1))
def _double_stance(m_ls, m_rs, Jr, Jl, a, gamma, mu, bounded):
    if bounded:
        return double_stance_core(m_ls, m_rs, Jr, Jl, a, gamma, mu)
    return eq19_core(m_ls, m_rs, Jr, Jl, a, gamma)


eq19_matrix = kernel(C2(R2, R2, F8, F8))(eq19_matrix_core)


NO_QDD = np.zeros(NQ)


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def stance_residual(dyn_M, dyn_b, dyn_g, tau_joint, qdd=None) -> np.ndarray:
    """m_i = −Sᵀ τ_joint + b_i + g_i (+ M_i q̈): eq. 15's right-hand side."""
    return _residual(_f(dyn_M), _f(dyn_b), _f(dyn_g), _f(tau_joint),
                     NO_QDD if qdd is None else _f(qdd), qdd is not None)


def _solution(out: np.ndarray) -> DoubleStanceSolution:
    return DoubleStanceSolution(out[:5], out[5:7], out[7:9])


def solve_eq19(m_ls, m_rs, J_r_ls, J_l_rs, alpha: float,
               gamma: float) -> DoubleStanceSolution:
    """The literal eq. 19: K ξ = m in least squares (SVD, min-norm)."""
    return _solution(_double_stance(_f(m_ls), _f(m_rs), _f(J_r_ls),
                                    _f(J_l_rs), float(alpha), float(gamma),
                                    0.0, False))


def solve_double_stance(m_ls, m_rs, J_r_ls, J_l_rs, alpha: float,
                        gamma: float,
                        friction_coefficient: float = 1.0
                        ) -> DoubleStanceSolution:
    """Method "bounded" (module docstring): ratio rows exact, forces by
    least squares, F_r,x in the friction cone, α-blend of eqs. 16/17."""
    return _solution(_double_stance(_f(m_ls), _f(m_rs), _f(J_r_ls),
                                    _f(J_l_rs), float(alpha), float(gamma),
                                    float(friction_coefficient), True))


class EstimatorResult(NamedTuple):
    tau_int: np.ndarray
    fault: int


class SplitEstimate(NamedTuple):
    """:func:`estimate_split_core` as the LeafSystem's cached value."""

    tau_int: np.ndarray
    fault: int
    stances: np.ndarray    # 10: τ_int in the left, then the right model
    load: np.ndarray       # 4: the load cells eqs. 16-17 used (zeros: none)
    used: bool


def estimate_split_dynamics(cfg: EstimatorConfig, dyn, tau_joint,
                            gamma: float, qdd, last, grf, load,
                            step=estimate_split_tick) -> SplitEstimate:
    """:func:`estimate_split_core` on a :class:`TickDynamics` (anything
    else: the held estimate and ``Fault.SENSOR_INVALID``)."""
    if not isinstance(dyn, TickDynamics):
        held = np.array(last)
        return SplitEstimate(held, int(Fault.SENSOR_INVALID),
                             np.r_[held, held], np.zeros(4), False)
    tau, t_ls, t_rs, fault, used = step(
        cfg, int(dyn.gait_state), dyn.alpha, dyn.valid, dyn.ls.M, dyn.ls.b,
        dyn.ls.g, dyn.rs.M, dyn.rs.b, dyn.rs.g, dyn.J_r_ls, dyn.J_l_rs,
        np.asarray(tau_joint, float), float(gamma), np.asarray(qdd, float),
        np.asarray(last, float), np.asarray(grf, float),
        np.asarray(load, float))
    return SplitEstimate(tau, int(fault), np.r_[t_ls, t_rs],
                         np.asarray(load, float) if used else np.zeros(4),
                         bool(used))


def estimate_dynamics(cfg: EstimatorConfig, dyn, tau_joint, gamma: float,
                      qdd, last, step=estimate_tick) -> EstimatorResult:
    """:func:`estimate_core` on a :class:`TickDynamics` (anything else:
    the held estimate and ``Fault.SENSOR_INVALID``)."""
    if not isinstance(dyn, TickDynamics):
        return EstimatorResult(np.array(last), int(Fault.SENSOR_INVALID))
    tau, fault = step(cfg, int(dyn.gait_state), dyn.alpha, dyn.valid,
                      dyn.ls.M, dyn.ls.b, dyn.ls.g, dyn.rs.M, dyn.rs.b,
                      dyn.rs.g, dyn.J_r_ls, dyn.J_l_rs, tau_joint,
                      float(gamma), qdd, last)
    return EstimatorResult(tau, int(fault))


def estimate(dyn: TickDynamics, tau_joint, gamma: float, qdd=None, *,
             method: str = "bounded", friction_coefficient: float = 1.0,
             last: np.ndarray | None = None) -> EstimatorResult:
    """One estimate (pure function of the inputs and the held estimate;
    ``qdd`` None: the inertial term neglected, eq. 15)."""
    cfg = EstimatorConfig.make(method=method,
                               use_acceleration=qdd is not None,
                               friction_coefficient=friction_coefficient)
    return estimate_dynamics(
        cfg, dyn, _f(tau_joint), gamma, NO_QDD if qdd is None else _f(qdd),
        np.zeros(NQ) if last is None else _f(last))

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
a non-finite γ is 0 (``GRF_INVALID``). One implementation,
:func:`estimate_core`. Derivation: docs/architecture.md,
"InteractionTorqueEstimator".
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (BasicVector, Context, DiscreteValues,
                                       LeafSystem, ValueProducer)

from exo_drake.dynamics.jit import (B1, C1, C2, F8, I8, R1, R2, Tuple,
                                    all_finite, core, kernel, record)
from exo_drake.control.blocks.stance_dynamics import TickDynamics
from exo_drake.config.params import ExoParams
from exo_drake.ports import Fault

NQ = 5
METHODS = ("bounded", "eq19")
_EPS = float(np.finfo(float).eps)


class EstimatorConfig(NamedTuple):
    """What :func:`estimate_core` needs (:meth:`make`)."""

    bounded: bool      # method "bounded" (else the literal "eq19")
    use_qdd: bool      # add M_i q̈ (the paper neglects it, eq. 15)
    mu: float          # friction coefficient of the right-foot cone

    @classmethod
    def make(cls, *, method: str = "bounded", use_acceleration: bool = False,
             friction_coefficient: float = 1.0) -> "EstimatorConfig":
        if method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, "
                             f"got {method!r}")
        if not (math.isfinite(friction_coefficient)
                and friction_coefficient >= 0):
            raise ValueError("friction_coefficient: must be a finite value "
                             f">= 0, got {friction_coefficient}")
        return cls(method == "bounded", bool(use_acceleration),
                   float(friction_coefficient))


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
def estimate_core(cfg, state, alpha, valid, Mls, bls, gls, Mrs, brs, grs, Jr,
                  Jl, tau_joint, gamma, qdd, last):
    """One estimate (module docstring): (τ_int (5), Fault bits) from the
    tick's dynamics (gait state, α, valid, both stance models, the
    free-ankle Jacobians), τ_joint, γ, q̈ and the held estimate."""
    if not valid or not all_finite(tau_joint) or (cfg.use_qdd
                                               and not all_finite(qdd)):
        return last.copy(), 2                         # SENSOR_INVALID
    fault = 0
    if not math.isfinite(gamma):
        gamma, fault = 0.0, 1                         # GRF_INVALID
    if state == 1:
        tau = residual_core(Mls, bls, gls, tau_joint, qdd, cfg.use_qdd)
    elif state == 2:
        tau = residual_core(Mrs, brs, grs, tau_joint, qdd, cfg.use_qdd)
    else:
        m_ls = residual_core(Mls, bls, gls, tau_joint, qdd, cfg.use_qdd)
        m_rs = residual_core(Mrs, brs, grs, tau_joint, qdd, cfg.use_qdd)
        if cfg.bounded:
            sol = double_stance_core(m_ls, m_rs, Jr, Jl, alpha, gamma, cfg.mu)
        else:
            sol = eq19_core(m_ls, m_rs, Jr, Jl, alpha, gamma)
        tau = sol[:5].copy()
    if not all_finite(tau):  # cannot happen with finite inputs
        return last.copy(), 2
    return tau, fault


estimate_tick = kernel(
    Tuple((C1, I8))(ESTIMATOR_T, I8, F8, B1, R2, R1, R1, R2, R1, R1, R2, R2, R1, F8, R1, R1))(estimate_core)


_residual = kernel(C1(R2, R1, R1, R1, R1, B1))(residual_core)


@kernel(C1(R1, R1, R2, R2, F8, F8, F8, B1))
def _double_stance(m_ls, m_rs, Jr, Jl, a, gamma, mu, bounded):
    if bounded:
        return double_stance_core(m_ls, m_rs, Jr, Jl, a, gamma, mu)
    return eq19_core(m_ls, m_rs, Jr, Jl, a, gamma)


eq19_matrix = kernel(C2(R2, R2, F8, F8))(eq19_matrix_core)


_NO_QDD = np.zeros(NQ)


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def stance_residual(dyn_M, dyn_b, dyn_g, tau_joint, qdd=None) -> np.ndarray:
    """m_i = −Sᵀ τ_joint + b_i + g_i (+ M_i q̈): eq. 15's right-hand side."""
    return _residual(_f(dyn_M), _f(dyn_b), _f(dyn_g), _f(tau_joint),
                     _NO_QDD if qdd is None else _f(qdd), qdd is not None)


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
        cfg, dyn, _f(tau_joint), gamma, _NO_QDD if qdd is None else _f(qdd),
        np.zeros(NQ) if last is None else _f(last))


class InteractionTorqueEstimator(LeafSystem):
    """τ_int ∈ R⁵ from the joint torques (eqs. 15-19), see module docstring.

    .. pydrake_system::

        name: InteractionTorqueEstimator
        input_ports:
        - dynamics
        - joint_torque_measured
        - gamma
        - qdd (optional)
        output_ports:
        - tau_int_estimate
        - fault

    Input ports:
        dynamics (abstract): :class:`TickDynamics` from StanceDynamics.
        joint_torque_measured (4): strain-gauge τ_joint [Nm].
        gamma (1): eq. 18 (left foot F_x/F_y).
        qdd (5): q̈ [rad/s²] for the inertial term; only with
        ``use_acceleration=True``.
    Output ports:
        tau_int_estimate (5): [backpack, LH, LK, RH, RK] [Nm].
        fault (1): Fault bits of this estimate, as a float.

    Args:
        params: ``params.control_period`` (the hold update period).
        use_acceleration: add M_i q̈ (the paper neglects it, Section III-A).
        method: "bounded" (default, continuous) or "eq19" (literal).
        friction_coefficient: μ of the right-foot cone, method "bounded".
    """

    def __init__(self, params: ExoParams, *, use_acceleration: bool = False,
                 method: str = "bounded",
                 friction_coefficient: float = 1.0) -> None:
        super().__init__()
        self._cfg = EstimatorConfig.make(
            method=method, use_acceleration=use_acceleration,
            friction_coefficient=friction_coefficient)
        self._method = method
        self._step = estimate_tick.entry()
        self._period = float(params.control_period)
        self._dyn = self.DeclareAbstractInputPort(
            "dynamics", Value[object](None))
        self._tau_j = self.DeclareVectorInputPort("joint_torque_measured", 4)
        self._gamma = self.DeclareVectorInputPort("gamma", 1)
        self._qdd = (self.DeclareVectorInputPort("qdd", NQ)
                     if self._cfg.use_qdd else None)
        self._i_last = self.DeclareDiscreteState(NQ)
        self.num_calcs = 0
        self._cache = self.DeclareCacheEntry(
            "tau_int estimate and fault",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        deps = {self._cache.ticket()}
        self.DeclareVectorOutputPort("tau_int_estimate", NQ, self._out_tau,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("fault", 1, self._out_fault,
                                     prerequisites_of_calc=deps)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def period(self) -> float:
        return self._period

    @property
    def method(self) -> str:
        return self._method

    @property
    def config(self) -> EstimatorConfig:
        return self._cfg

    def _calc(self, context: Context, value) -> None:
        self.num_calcs += 1
        qdd = self._qdd.Eval(context) if self._qdd is not None else _NO_QDD
        value.set_value(estimate_dynamics(
            self._cfg, self._dyn.Eval(context), self._tau_j.Eval(context),
            float(self._gamma.Eval(context)[0]), qdd,
            context.get_discrete_state(self._i_last).get_value(),
            self._step))

    def _result(self, context: Context) -> EstimatorResult:
        return self._cache.Eval(context)

    def _out_tau(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._result(context).tau_int)

    def _out_fault(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, float(self._result(context).fault))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        xd.get_mutable_vector(self._i_last).SetFromVector(
            self._result(context).tau_int)

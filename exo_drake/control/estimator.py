"""Interaction-torque estimator, Section III-A (eqs. 15-19).

Convention (eq. 1/2): ``M q̈ + b + g = Sᵀ τ_joint + τ_int + Jᵀ F`` with
τ_int the torque the user applies to the exo, τ_joint the strain-gauge
(link-side) torques and F the force the ground applies to the *free* foot of
a stance model, J that ankle's [x, z] Jacobian in that model. With

    m_i = −Sᵀ τ_joint + b_i + g_i (+ M_i q̈ if ``use_acceleration``)

the estimate is, per gait state:

* single stance (eq. 15): τ_int = m_ls (left) or m_rs (right);
* double stance (eqs. 16-19): τ_int + J_r,lsᵀ F_r = m_ls,
  τ_int + J_l,rsᵀ F_l = m_rs (the signs follow from eq. 2: moving Jᵀ F to
  the left gives the ``− Jᵀ F`` of eqs. 16/17), closed by the ratio rows

      α row (eq. 8 without division):  (1 − α) F_l,y − α F_r,y = 0
      γ row (eq. 18):                  F_l,x − γ F_l,y = 0.

  (The α row printed in eq. 19, [0, 1][0, −α/(1−α)], swaps α and 1 − α and
  divides by 1 − α; DESIGN.md pitfalls.)
* flight: not estimated by the paper; treated as double stance at the α the
  gait state machine holds (consistent with :mod:`stance_dynamics`).

How the double-stance system is solved (method "bounded", the default).
The ratio rows are linear and homogeneous, so they are imposed exactly by
writing the two foot forces with two unknowns z = [F_y, F_r,x]:
F_l = α F_y (γ, 1), F_r = (F_r,x, (1 − α) F_y), F_y = total vertical force.
Subtracting the two blocks eliminates τ_int (D = [J_r,lsᵀ, −J_l,rsᵀ], rank
2, as the paper's "ten equations with rank seven"):  D N z = m_ls − m_rs,
solved in least squares (2 unknowns; finite for every α in [0, 1]). Then the
right foot's horizontal force is bounded to the friction cone
|F_r,x| <= μ max(F_r,y, 0) (μ = ``friction_coefficient``, default 1.0, the
bound the gait state machine puts on γ), and

    τ_int = α (m_ls − J_r,lsᵀ F_r) + (1 − α) (m_rs − J_l,rsᵀ F_l).

For data consistent with eq. 2 in both models and a force inside the cone
this equals the exact solution of eq. 19 (tested against the literal 12x9
least-squares solve, :func:`solve_eq19`). At α = 1, F_r = 0 and the estimate
*is* eq. 15 for left stance; at α = 0, F_l = 0 and it is eq. 15 for right
stance, for any data -- so it is continuous across the single/double stance
switches. The literal eq. 19 solve is not: at static balance the model has
no horizontal interaction force, so F_l,x + F_r,x = 0 and at α -> 1 the
right foot keeps F_r,x = −γ F_l,y, a jump of about |J_r,x| γ m g (16 Nm at
γ = 0.1) when the state switches to left stance. Method "eq19" uses the
literal solve anyway (for comparisons).

Invalid inputs: a non-finite τ_joint, q̈ or invalid dynamics (non-finite
q, q̇) -> the last estimate is held and ``Fault.SENSOR_INVALID`` is set; a
non-finite γ -> γ = 0 and ``Fault.GRF_INVALID``. The estimate is never NaN
(zeros before the first valid tick).

Timing: ``tau_int_estimate`` and ``fault`` are direct-feedthrough outputs of
one cache entry (inputs + held estimate as prerequisites): computed once per
tick, when the QP's periodic update evaluates them. The held estimate is
discrete state, refreshed by this system's periodic update at the control
period from that same cache entry.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (BasicVector, Context, DiscreteValues,
                                       LeafSystem, ValueProducer)

from exo_drake._jit import B1, C1, F8, R1, R2, core, kernel
from exo_drake.control.stance_dynamics import TickDynamics
from exo_drake.params import ExoParams, validate
from exo_drake.ports import Fault, GaitState

NQ = 5
S_T = np.vstack([np.zeros((1, 4)), np.eye(4)])  # Sᵀ (5x4), S = [0, I4]
METHODS = ("bounded", "eq19")


class DoubleStanceSolution(NamedTuple):
    tau_int: np.ndarray  # 5
    F_l: np.ndarray      # [F_l,x, F_l,y] ground on left foot [N]
    F_r: np.ndarray      # [F_r,x, F_r,y] ground on right foot [N]


def stance_residual(dyn_M, dyn_b, dyn_g, tau_joint, qdd=None) -> np.ndarray:
    """m_i = −Sᵀ τ_joint + b_i + g_i (+ M_i q̈): eq. 15's right-hand side."""
    if qdd is None:
        return _residual(dyn_M, dyn_b, dyn_g, tau_joint, _NO_QDD, False)
    return _residual(dyn_M, dyn_b, dyn_g, tau_joint, qdd, True)


_NO_QDD = np.zeros(NQ)


@core
def _residual_core(M, b, g, tau_joint, qdd, use_qdd):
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


@kernel(C1(R2, R1, R1, R1, R1, B1))
def _residual(M, b, g, tau_joint, qdd, use_qdd):
    return _residual_core(M, b, g, tau_joint, qdd, use_qdd)


def _all_finite(x: np.ndarray) -> bool:
    return math.isfinite(float(x @ x))


def eq19_matrix(J_r_ls, J_l_rs, alpha: float, gamma: float) -> np.ndarray:
    """K of eq. 19 (12x9) for ξ = [F_r,x, F_r,y, F_l,x, F_l,y, τ_int],
    with the α row written from eq. 8 without division."""
    K = np.zeros((12, 9))
    K[0:5, 0:2] = np.asarray(J_r_ls).T
    K[0:5, 4:9] = np.eye(NQ)
    K[5:10, 2:4] = np.asarray(J_l_rs).T
    K[5:10, 4:9] = np.eye(NQ)
    K[10, 3] = 1.0 - alpha   # (1 − α) F_l,y
    K[10, 1] = -alpha        # − α F_r,y
    K[11, 2] = 1.0           # F_l,x
    K[11, 3] = -gamma        # − γ F_l,y
    return K


def solve_eq19(m_ls, m_rs, J_r_ls, J_l_rs, alpha: float,
               gamma: float) -> DoubleStanceSolution:
    """The literal eq. 19: K ξ = m in least squares (SVD, min-norm)."""
    K = eq19_matrix(J_r_ls, J_l_rs, alpha, gamma)
    m = np.concatenate([m_ls, m_rs, [0.0, 0.0]])
    xi = np.linalg.lstsq(K, m, rcond=None)[0]
    return DoubleStanceSolution(xi[4:9].copy(), xi[2:4].copy(),
                                xi[0:2].copy())


def solve_double_stance(m_ls, m_rs, J_r_ls, J_l_rs, alpha: float,
                        gamma: float,
                        friction_coefficient: float = 1.0
                        ) -> DoubleStanceSolution:
    """Method "bounded" (module docstring): ratio rows exact, forces by
    least squares, F_r,x in the friction cone, α-blend of eqs. 16/17."""
    a, gamma = float(alpha), float(gamma)
    m_ls = np.asarray(m_ls, dtype=float)
    m_rs = np.asarray(m_rs, dtype=float)
    Jr = np.asarray(J_r_ls, dtype=float)
    Jl = np.asarray(J_l_rs, dtype=float)
    out = _double_stance(m_ls, m_rs, Jr, Jl, a, gamma,
                         float(friction_coefficient))
    if out[9] == 0.0:  # singular 2x2 normal equations: min-norm lstsq
        c = 1.0 - a
        u = c * Jr[1] - a * (gamma * Jl[0] + Jl[1])
        f_y, f_rx = np.linalg.lstsq(np.column_stack([u, Jr[0]]),
                                    m_ls - m_rs, rcond=None)[0]
        out = _double_stance_forces(m_ls, m_rs, Jr, Jl, a, gamma,
                                    float(friction_coefficient),
                                    float(f_y), float(f_rx))
    return DoubleStanceSolution(out[:5], out[5:7], out[7:9])


@core
def _double_stance_forces_core(m_ls, m_rs, Jr, Jl, a, gamma, mu, f_y, f_rx):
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


@kernel(C1(R1, R1, R2, R2, F8, F8, F8, F8, F8))
def _double_stance_forces(m_ls, m_rs, Jr, Jl, a, gamma, mu, f_y, f_rx):
    return _double_stance_forces_core(m_ls, m_rs, Jr, Jl, a, gamma, mu, f_y,
                                      f_rx)


@core
def _double_stance_core(m_ls, m_rs, Jr, Jl, a, gamma, mu):
    """Method "bounded": the force unknowns z = [F_y, F_r,x] from the
    difference of the two stance blocks, D N z = m_ls − m_rs, with
    J_rᵀ F_r − J_lᵀ F_l = J_r[0] F_rx + (c J_r[1] − a γ J_l[0] − a J_l[1]) F_y
    (c = 1 − α), by the 2x2 normal equations (Cramer). Returns
    [τ_int, F_l, F_r, ok]; ok = 0 if the normal equations are singular."""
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
        return _double_stance_forces_core(m_ls, m_rs, Jr, Jl, a, gamma, mu,
                                          (ww * ud - uw * wd) / det,
                                          (uu * wd - uw * ud) / det)
    out = np.zeros(10)
    return out


@kernel(C1(R1, R1, R2, R2, F8, F8, F8))
def _double_stance(m_ls, m_rs, Jr, Jl, a, gamma, mu):
    return _double_stance_core(m_ls, m_rs, Jr, Jl, a, gamma, mu)


def _warm_up() -> None:
    """Compile (or load) the kernels now, not in the first tick."""
    z5, J = np.zeros(NQ), np.ones((2, NQ))
    stance_residual(np.eye(NQ), z5, z5, np.zeros(4), z5)
    stance_residual(np.eye(NQ), z5, z5, np.zeros(4))
    solve_double_stance(z5, z5, J, -J, 0.5, 0.0)


class EstimatorResult(NamedTuple):
    tau_int: np.ndarray
    fault: int


def estimate(dyn: TickDynamics, tau_joint, gamma: float, qdd=None, *,
             method: str = "bounded", friction_coefficient: float = 1.0,
             last: np.ndarray | None = None) -> EstimatorResult:
    """One estimate (pure function of the inputs and the held estimate)."""
    last = np.zeros(NQ) if last is None else np.asarray(last, dtype=float)
    tau_joint = np.asarray(tau_joint, dtype=float)
    if qdd is not None:
        qdd = np.asarray(qdd, dtype=float)
    fault = 0
    if (not dyn.valid or not _all_finite(tau_joint)
            or (qdd is not None and not _all_finite(qdd))):
        return EstimatorResult(last.copy(), int(Fault.SENSOR_INVALID))
    if not math.isfinite(gamma):
        gamma, fault = 0.0, int(Fault.GRF_INVALID)
    state = dyn.gait_state
    if state == GaitState.LEFT_STANCE:
        return EstimatorResult(
            stance_residual(dyn.ls.M, dyn.ls.b, dyn.ls.g, tau_joint, qdd), fault)
    if state == GaitState.RIGHT_STANCE:
        return EstimatorResult(
            stance_residual(dyn.rs.M, dyn.rs.b, dyn.rs.g, tau_joint, qdd), fault)
    m_ls = stance_residual(dyn.ls.M, dyn.ls.b, dyn.ls.g, tau_joint, qdd)
    m_rs = stance_residual(dyn.rs.M, dyn.rs.b, dyn.rs.g, tau_joint, qdd)
    if method == "eq19":
        sol = solve_eq19(m_ls, m_rs, dyn.J_r_ls, dyn.J_l_rs, dyn.alpha, gamma)
    else:
        sol = solve_double_stance(m_ls, m_rs, dyn.J_r_ls, dyn.J_l_rs,
                                  dyn.alpha, gamma, friction_coefficient)
    tau = sol.tau_int
    if not _all_finite(tau):  # cannot happen with finite inputs
        return EstimatorResult(last.copy(), int(Fault.SENSOR_INVALID))
    return EstimatorResult(tau, fault)


class InteractionTorqueEstimator(LeafSystem):
    """τ_int ∈ R⁵ from the joint torques (eqs. 15-19), see module docstring.

    Input ports:
        dynamics (abstract): :class:`TickDynamics` from StanceDynamics.
        joint_torque_measured (4): strain-gauge τ_joint [Nm].
        gamma (1): eq. 18 (left foot F_x/F_y).
        qdd (5): measured q̈ [rad/s²]; only with ``use_acceleration=True``.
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
        validate(params)
        if method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
        if not (math.isfinite(friction_coefficient)
                and friction_coefficient >= 0):
            raise ValueError("friction_coefficient: must be a finite value "
                             f">= 0, got {friction_coefficient}")
        self._method = method
        self._mu = float(friction_coefficient)
        _warm_up()
        self._use_acc = bool(use_acceleration)
        self._period = float(params.control_period)
        self._dyn = self.DeclareAbstractInputPort(
            "dynamics", Value[object](None))
        self._tau_j = self.DeclareVectorInputPort("joint_torque_measured", 4)
        self._gamma = self.DeclareVectorInputPort("gamma", 1)
        self._qdd = (self.DeclareVectorInputPort("qdd", NQ)
                     if self._use_acc else None)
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

    def _calc(self, context: Context, value) -> None:
        self.num_calcs += 1
        dyn = self._dyn.Eval(context)
        last = context.get_discrete_state(self._i_last).get_value()
        if not isinstance(dyn, TickDynamics):
            value.set_value(EstimatorResult(np.array(last),
                                            int(Fault.SENSOR_INVALID)))
            return
        qdd = self._qdd.Eval(context) if self._use_acc else None
        value.set_value(estimate(
            dyn, self._tau_j.Eval(context), float(self._gamma.Eval(context)[0]),
            qdd, method=self._method, friction_coefficient=self._mu,
            last=last))

    def _result(self, context: Context) -> EstimatorResult:
        return self._cache.Eval(context)

    def _out_tau(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._result(context).tau_int)

    def _out_fault(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, float(self._result(context).fault))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        xd.get_mutable_vector(self._i_last).SetFromVector(
            self._result(context).tau_int)

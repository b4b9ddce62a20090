"""The simplified (double-pendulum) controller of Appendix A, Fig. 13.

Each leg independently (eq. 10, no backpack; stance pinned at the ankle,
swing at the hip, θ0 from the IMU), q_leg = [hip, knee]:

1. estimate (eq. 20): τ_int = −τ_joint + b_i + g_i (the sign of eq. 15; the
   printed ``+ τ_joint`` reads another convention for τ_joint);
2. virtual mass (eq. 21): q̈* = (τ_int − τ_int*) / [m_thigh, m_shank];
3. forward model, no QP: ``τ_motor = (M_i + I_r) q̈* + b_i + g_i − τ_int + τ_fc``,
   clipped to ±min(τ_max, P_max/|q̇|) (eqs. 25-26).

Steps 2-3 use the residual low-passed as WECC's
(:mod:`~exo_drake.control.blocks.estimate_conditioning`). Invalid q or q̇:
zero torque, ``SENSOR_INVALID``. One implementation,
:func:`simplified_step` (on :func:`~exo_drake.dynamics.simplified.leg_dynamics_core`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (Context, DiscreteValues, ValueProducer)

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import (C1, F8, I8, R1, Tuple, all_finite,
                                    config_array, core, kernel, record)
from exo_drake.control.blocks.estimate_conditioning import (at_stop_core,
                                                            joint_stop_bounds)
from exo_drake.control.blocks.filters import lowpass_coefficient
from exo_drake.control.blocks.haptic_reference import leg_phases_core
from exo_drake.control.blocks.qp_problem import (CLIP_TOLERANCE, clip_core,
                                                 torque_limit_core)
from exo_drake.control.blocks.stance_dynamics import state_from_code_core
from exo_drake.dynamics.plant import as_vector
from exo_drake.dynamics.simplified import (LEG_MODELS_T, STANCE, SWING,
                                           LegModels, SimplifiedDynamics,
                                           leg_dynamics_core)
from exo_drake.config.params import ExoParams
from exo_drake.ports import Fault, GaitState

NQ, NJ = 5, 4
_INVALID = int(Fault.SENSOR_INVALID)
_CLIPPED = int(Fault.COMMAND_CLIPPED)
_LS, _RS = int(GaitState.LEFT_STANCE), int(GaitState.RIGHT_STANCE)


class SimplifiedResult(NamedTuple):
    tau_int: np.ndarray   # 5, backpack 0 (eq. 20)
    tau_motor: np.ndarray  # 4
    qdd: np.ndarray       # 5, backpack 0
    fault: int
    filter_state: np.ndarray  # 5: low-passed residual (4), started (1)


class SimplifiedConfig(NamedTuple):
    """The simplified tick's configuration (:meth:`from_params`)."""

    legs: LegModels
    a: float                # residual low-pass coefficient per tick
    stop_lo: np.ndarray     # (5,) joint-stop gate bounds [rad]
    stop_hi: np.ndarray
    torque_max: float       # eq. 25 [Nm]
    power_max: float        # eq. 26 [W]
    rotor: float            # I_r in the forward model (0: not included)
    m_single: np.ndarray    # (2,) Table IV [thigh, shank], single stance
    m_double: np.ndarray    # (2,) double stance and flight

    @classmethod
    def from_params(cls, params: ExoParams, *,
                    include_rotor_inertia: bool = True,
                    dynamics: SimplifiedDynamics | None = None
                    ) -> "SimplifiedConfig":
        simp = dynamics if dynamics is not None else SimplifiedDynamics(params)
        lo, hi = joint_stop_bounds(params)
        vs, vd = params.virtual_mass_single, params.virtual_mass_double
        return cls(
            simp.models,
            lowpass_coefficient(params.conditioning.cutoff_hz,
                                params.control_period),
            config_array(lo), config_array(hi),
            float(params.limits.torque_max), float(params.limits.power_max),
            float(params.drive.apparent_inertia) if include_rotor_inertia
            else 0.0,
            config_array([vs.thigh, vs.shank]),
            config_array([vd.thigh, vd.shank]))


SIMPLIFIED_T = record(SimplifiedConfig, legs=LEG_MODELS_T, stop_lo=1,
                      stop_hi=1, m_single=1, m_double=1)


@core
def _finite_or_zero(x):
    """A copy of the vector ``x`` with its non-finite entries 0."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = x[i] if math.isfinite(x[i]) else 0.0
    return out


@core(inline=False)
def simplified_step(cfg, q, v, tau_joint, code, tau_des, tau_f, last, held):
    """One tick for both legs (module docstring, steps 1-3): (τ_int (5),
    the clipped command (4), q̈ (5), fault bits, the new filter state (5:
    the low-passed residual (4), started)). ``held[4] > 0``: the filter has
    started (else the residual is used unfiltered)."""
    tau_int = np.zeros(5)
    qdd = np.zeros(5)
    tau = np.zeros(4)
    if not (all_finite(q) and all_finite(v)):
        return last.copy(), tau, qdd, _INVALID, held.copy()
    des = _finite_or_zero(tau_des)
    fc = _finite_or_zero(tau_f)
    started = held[4] > 0.0
    new_held = held.copy()
    new_held[4] = 1.0
    a = cfg.a
    state = state_from_code_core(code)
    m_virt = cfg.m_single if (state == _LS or state == _RS) else cfg.m_double
    stance = leg_phases_core(float(state))
    at_stop = at_stop_core(cfg.stop_lo, cfg.stop_hi, q)
    fault = 0
    for leg in range(2):
        h = 1 + 2 * leg                      # q index of the hip
        M, b, g = leg_dynamics_core(cfg.legs, STANCE if stance[leg]
                                    else SWING, q[h:h + 2], v[h:h + 2], q[0])
        tj = tau_joint[h - 1:h + 1]
        ok = all_finite(tj)
        if not ok:
            fault |= _INVALID
        used = np.empty(2)
        for i in range(2):
            bg = b[i] + g[i]
            if ok:
                est = bg - tj[i]                       # eq. 20 (eq. 15's sign)
                r = 0.0 if at_stop[h + i] else est - bg  # residual, 0 at a stop
                y = a * held[h - 1 + i] + (1.0 - a) * r if started else r
            else:                                      # held estimate
                est = last[h + i]
                y = held[h - 1 + i] if started else est - bg
            new_held[h - 1 + i] = y
            used[i] = bg + y                           # low-passed residual
            tau_int[h + i] = est
            qdd[h + i] = (used[i] - des[h + i]) / m_virt[i]   # eq. 21
        for i in range(2):                             # eq. 10 forward model
            t = cfg.rotor * qdd[h + i]
            for j in range(2):
                t += M[i, j] * qdd[h + j]
            tau[h - 1 + i] = t + b[i] + g[i] - used[i] + fc[h - 1 + i]
    clipped, moved = clip_core(
        tau, torque_limit_core(v[1:], cfg.torque_max, cfg.power_max))
    if moved > CLIP_TOLERANCE:
        fault |= _CLIPPED
    return tau_int, clipped, qdd, fault, new_held


simplified_tick = kernel(
    Tuple((C1, C1, C1, I8, C1))(SIMPLIFIED_T, R1, R1, R1, F8, R1, R1, R1, R1))(simplified_step)


class SimplifiedController(ExoLeafSystem):
    """Appendix A controller: eq. 20 estimate, eq. 21, eq. 10 forward model.

    .. pydrake_system::

        name: SimplifiedController
        input_ports:
        - q
        - v
        - joint_torque_measured
        - gait_state
        - tau_int_desired
        - tau_friction
        output_ports:
        - tau_int_estimate
        - motor_torque
        - qdd_command
        - fault

    Input ports:
        q (5), v (5): [θ0, LH, LK, RH, RK] and rates.
        joint_torque_measured (4): strain-gauge τ_joint [Nm].
        gait_state (1): GaitState code.
        tau_int_desired (5): τ_int* (backpack entry ignored).
        tau_friction (4): friction compensation (eq. 11) [Nm].
    Output ports:
        tau_int_estimate (5) (direct feedthrough), motor_torque (4),
        qdd_command (5), fault (1) (discrete state).

    Args:
        params: dynamics, limits, virtual masses, control period.
        include_rotor_inertia: add I_r = 1.87 kg m² in the forward model.
    """

    def __init__(self, params: ExoParams, *,
                 include_rotor_inertia: bool = True) -> None:
        super().__init__()
        self._simp = SimplifiedDynamics(params)
        self._cfg = SimplifiedConfig.from_params(
            params, include_rotor_inertia=include_rotor_inertia,
            dynamics=self._simp)
        self._period = float(params.control_period)
        self._step = simplified_tick.entry()  # compile / load it now
        self._q = self.DeclareVectorInputPort("q", NQ)
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._tau_j = self.DeclareVectorInputPort("joint_torque_measured", NJ)
        self._gait = self.DeclareVectorInputPort("gait_state", 1)
        self._tau_des = self.DeclareVectorInputPort("tau_int_desired", NQ)
        self._tau_f = self.DeclareVectorInputPort("tau_friction", NJ)
        self._i_last = self.DeclareDiscreteState(NQ)  # held estimate
        self._i_tau = self.DeclareDiscreteState(NJ)
        self._i_qdd = self.DeclareDiscreteState(NQ)
        self._i_fault = self.DeclareDiscreteState(1)
        self._i_filt = self.DeclareDiscreteState(NJ + 1)  # residual low-pass
        self._cache = self.DeclareCacheEntry(
            "simplified controller tick",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "tau_int_estimate", NQ,
            lambda c, o: o.SetFromVector(self._cache.Eval(c).tau_int),
            prerequisites_of_calc={self._cache.ticket()})
        self.DeclareStateOutputPort("motor_torque", self._i_tau)
        self.DeclareStateOutputPort("qdd_command", self._i_qdd)
        self.DeclareStateOutputPort("fault", self._i_fault)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> SimplifiedConfig:
        return self._cfg

    @property
    def simplified_dynamics(self) -> SimplifiedDynamics:
        """The Drake reference of the pendulums :attr:`config` holds."""
        return self._simp

    def compute(self, q, v, tau_joint, gait_code: float, tau_des, tau_f,
                last, filter_state=None) -> SimplifiedResult:
        """One tick for both legs (:func:`simplified_step`; module doc).
        ``filter_state``: the held low-pass state (None = not started: the
        residual is used unfiltered, as at the first tick)."""
        held = (np.zeros(NJ + 1) if filter_state is None
                else as_vector(filter_state, NJ + 1, "filter_state"))
        tau_int, tau, qdd, fault, new_held = self._step(
            self._cfg, as_vector(q, NQ, "q"), as_vector(v, NQ, "v"),
            as_vector(tau_joint, NJ, "tau_joint"), float(gait_code),
            as_vector(tau_des, NQ, "tau_des"), as_vector(tau_f, NJ, "tau_f"),
            as_vector(last, NQ, "last"), held)
        return SimplifiedResult(tau_int, tau, qdd, int(fault), new_held)

    def _calc(self, context: Context, value) -> None:
        value.set_value(self.compute(
            self._q.Eval(context), self._v.Eval(context),
            self._tau_j.Eval(context), self._gait.Eval(context)[0],
            self._tau_des.Eval(context), self._tau_f.Eval(context),
            context.get_discrete_state(self._i_last).get_value(),
            context.get_discrete_state(self._i_filt).get_value()))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        r: SimplifiedResult = self._cache.Eval(context)
        xd.get_mutable_vector(self._i_last).SetFromVector(r.tau_int)
        xd.get_mutable_vector(self._i_tau).SetFromVector(r.tau_motor)
        xd.get_mutable_vector(self._i_qdd).SetFromVector(r.qdd)
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, float(r.fault))
        xd.get_mutable_vector(self._i_filt).SetFromVector(r.filter_state)

"""The whole WECC controller tick in ONE LeafSystem (the fast path).

The WECC controller Diagram (:func:`exo_drake.control.diagrams.
make_wecc_controller`) is the documented structure: eight LeafSystems, one
per part of Fig. 4. In pydrake every one of them costs Python call overhead
per tick (each periodic update, each output calculation and each port
evaluation crosses the C++/Python boundary): on the 2-core bench machine a
Diagram of that shape with empty callbacks already costs about 100 µs per
tick, the whole budget of issue 7. ``WeccTick`` does the same tick in a
single periodic discrete update, in the multi-system Diagram's order and
with its timing:

1. sensor assembly: q = [θ0, joints], q̇ likewise, the sensor fault bit;
2. stance dynamics (as :func:`~exo_drake.control.stance_dynamics.
   compute_tick_dynamics`) at the gait state and α held from the last tick;
3. interaction-torque estimate (as :func:`~exo_drake.control.estimator.
   estimate`) with the held γ, the held estimate and (estimator_inertia
   "commanded") the QP's q̈ command held from the last tick, then its
   conditioning for the QP (as :func:`~exo_drake.control.
   estimate_conditioning.condition`: low-pass of the measured residual,
   slower along the double-stance co-contraction pattern);
4. friction compensation (:func:`~exo_drake.control.friction.
   friction_torque`) of the joint velocities;
5. the virtual-mass QP (:class:`~exo_drake.control.virtual_mass_qp.
   VirtualMassController`) with τ_int* held from the last tick;
6. the gait state machine (as :func:`~exo_drake.control.gait_state_machine.
   gait_update`) on this tick's GRFs -> the held gait state, α, γ;
7. the haptic reference (eq. 28 + low-pass, as :func:`~exo_drake.control.
   haptic_reference.lowpass_step`) on this tick's q, q̇ and the gait state
   held from the last tick -> the held τ_int*;

and writes one discrete state vector (the union of the multi-system
Diagram's discrete states). :meth:`WeccTick.tick` is that sequence written
with the systems' pure functions; :meth:`WeccTick.fast_tick` (used by the
update) runs it in one compiled kernel, :func:`_wecc_tick`, built from the
same compiled cores those pure functions call, and leaves only the OSQP solve
(when a limit is active) to Python. Outputs: the command, q̈, gait state, α,
γ and τ_int* are that state (zero-order hold, split off by a Demultiplexer in
the Diagram); ``tau_int_estimate`` and ``fault`` are direct feedthrough of
the inputs and the state, as in the multi-system Diagram (one cache entry; a
reader after the update recomputes them with the new gait state, exactly
like the Diagram does). ``tests/test_wecc_tick.py`` runs both Diagrams over
a recorded walking stream with faults and requires equal outputs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (BasicVector, Context, DiscreteValues,
                                       LeafSystem, ValueProducer)

from exo_drake._jit import C1, F8, I1, R1, R2, Tuple, core, kernel
from exo_drake.control.estimate_conditioning import (HELD_SIZE,
                                                     _condition_core,
                                                     channel_coefficient,
                                                     condition,
                                                     lowpass_coefficient)
from exo_drake.control.estimator import (METHODS, _double_stance_core,
                                         _residual_core, estimate)
from exo_drake.control.fault_or import fault_bits
from exo_drake.control.friction import _friction_core, friction_torque
from exo_drake.control.gait_state_machine import (_TIME_EPS,
                                                  GAMMA_MIN_VERTICAL_FORCE,
                                                  GaitConfig, GaitMemory,
                                                  gait_update)
from exo_drake.control.haptic_reference import (MODES, design_lowpass,
                                                haptic_gains, lowpass_step,
                                                spring_damper_torque)
from exo_drake.control.sensor_assembly import sensor_fault
from exo_drake.control.stance_dynamics import compute_tick_dynamics
from exo_drake.control.virtual_mass_qp import (CLIP_TOLERANCE, QpConfig,
                                               QpProblem, QpStatus,
                                               VirtualMassController,
                                               _closed_form_core,
                                               _problem_core)
from exo_drake.dynamics import (WholeBodyDynamics, _blend_core,
                                _planar_flight_core, _project_core)
from exo_drake.params import ExoParams, validate
from exo_drake.ports import SENSOR_PORTS, GaitState

NQ, NJ = 5, 4

# The sensor vector of the single input port: SENSOR_PORTS concatenated.
SENSOR_ORDER = tuple(SENSOR_PORTS)
SENSOR_SIZES = tuple(SENSOR_PORTS[n] for n in SENSOR_ORDER)

# The discrete state vector: (name, size) in order. The first block holds
# the zero-order-hold outputs in order (the Diagram splits it with a
# Demultiplexer, no Python per read); the rest is memory.
OUTPUT_BLOCKS = (("motor_torque", NJ), ("gait_state", 1), ("alpha", 1),
                 ("gamma", 1), ("tau_int_desired", NQ), ("qdd_command", NQ),
                 ("qdd_desired", NQ), ("solver_status", 1))
_MEMORY = (("gait_fault", 1), ("t_change", 1), ("grf", 4),   # gait machine
           ("filter_z", NQ),                                 # haptic filter
           ("tau_int_held", NQ),                             # estimator
           ("qp_fault", 1), ("prev_state", 1),               # QP
           ("cond_held", HELD_SIZE))                         # conditioning


def _slices() -> dict:
    out, i = {}, 0
    for name, n in OUTPUT_BLOCKS + _MEMORY:
        out[name] = slice(i, i + n)
        i += n
    return out


SLICES = _slices()
STATE_SIZE = sum(n for _, n in OUTPUT_BLOCKS + _MEMORY)
MEMORY_SIZE = sum(n for _, n in _MEMORY)
_S = SLICES
_I_STATE, _I_ALPHA, _I_GAMMA = (_S["gait_state"].start, _S["alpha"].start,
                                _S["gamma"].start)
_I_GFAULT, _I_TCHANGE = _S["gait_fault"].start, _S["t_change"].start
_I_QPFAULT, _I_PREV = _S["qp_fault"].start, _S["prev_state"].start


class EstimateResult(NamedTuple):
    """The direct-feedthrough part of a tick (inputs + held state)."""

    q: np.ndarray
    v: np.ndarray
    dyn: object           # TickDynamics
    tau_int: np.ndarray   # 5
    est_fault: int
    sensor_fault: int


class WeccTick(LeafSystem):
    """The WECC controller (Fig. 4) as one LeafSystem (module docstring).

    Input port:
        sensors (18): the SENSOR_PORTS of :mod:`exo_drake.ports`
        concatenated in their order (joint_position, joint_velocity,
        joint_torque_measured, backpack_pitch, backpack_rate, grf_left,
        grf_right); :func:`~exo_drake.control.diagrams.make_wecc_controller`
        (``fused=True``) feeds it from the contract's ports by a
        Multiplexer.
    Output ports:
        state (48): the discrete state, the first 23 entries being the
        held outputs of :data:`OUTPUT_BLOCKS` (motor_torque, gait_state,
        alpha, gamma, tau_int_desired, qdd_command, qdd_desired,
        solver_status) in order;
        tau_int_estimate (5), fault (1): direct feedthrough.

    Args: as :func:`~exo_drake.control.diagrams.make_wecc_controller`.
    """

    def __init__(self, params: ExoParams, *, mode: str = "transparent",
                 use_horizontal_grf: bool | None = None,
                 qp_solver: str = "osqp",
                 include_rotor_inertia: bool = True,
                 estimator_method: str = "bounded",
                 estimator_inertia: str = "commanded",
                 dynamics: WholeBodyDynamics | None = None) -> None:
        super().__init__()
        validate(params)
        if mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}; "
                             f"got {mode!r}")
        if estimator_method not in METHODS:
            raise ValueError(f"estimator_method: must be one of {METHODS}, "
                             f"got {estimator_method!r}")
        if estimator_inertia not in ("commanded", "none"):
            raise ValueError("estimator_inertia: must be 'commanded' or "
                             f"'none', got {estimator_inertia!r}")
        self._period = float(params.control_period)
        self._wbd = (dynamics if dynamics is not None
                     else WholeBodyDynamics(params))
        self._gait_cfg = GaitConfig.from_params(
            params, use_horizontal_grf=use_horizontal_grf)
        self._mode = mode
        self._haptic = params.haptic
        self._b, self._a = design_lowpass(params.haptic.filter_cutoff_hz,
                                          self._period, 1)
        # "commanded": M_i q̈ with the QP's last q̈ command (held state).
        self._use_acc = estimator_inertia == "commanded"
        self._method = estimator_method
        self._mu = 1.0  # the estimator's default friction coefficient
        self._c0 = np.array(params.drive.coulomb, dtype=float)
        self._c1 = np.array(params.drive.viscous, dtype=float)
        self._band = float(params.drive.sign_band)
        # Conditioning of the estimate for the QP (estimate_conditioning).
        self._cond_a = lowpass_coefficient(params.conditioning.cutoff_hz,
                                           self._period)
        self._cond_a_n = channel_coefficient(params)
        self._qp = VirtualMassController(
            QpConfig.from_params(params,
                                 include_rotor_inertia=include_rotor_inertia),
            solver=qp_solver)
        self._kargs = self._kernel_args(params, mode, qp_solver)
        # The compiled tick covers the default estimator; "eq19" (a
        # comparison method) runs the pure-function path.
        self._compiled = estimator_method == "bounded"
        self._u = self.DeclareVectorInputPort("sensors", sum(SENSOR_SIZES))
        x0 = np.zeros(STATE_SIZE)
        init = GaitMemory()  # GaitStateMachine's default: double stance
        x0[_I_STATE] = float(init.state)
        x0[_I_ALPHA] = init.alpha
        x0[_I_GAMMA] = init.gamma
        x0[_I_TCHANGE] = init.t_change
        x0[SLICES["solver_status"]] = float(QpStatus.NOT_RUN)
        x0[_I_PREV] = -1.0
        self._i_x = self.DeclareDiscreteState(x0)
        if self._compiled:  # compile / load the kernels now
            u0 = np.zeros(sum(SENSOR_SIZES))
            _wecc_tick(u0, x0, 0.0, *self._kargs)
            _wecc_estimate(u0, x0, *self._kargs[:8])
        self.DeclareStateOutputPort("state", self._i_x)
        self._cache = self.DeclareCacheEntry(
            "tick estimate",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc_estimate),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        deps = {self._cache.ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "tau_int_estimate", NQ,
            lambda c, o: o.SetFromVector(self._cache.Eval(c)[0]),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("fault", 1, self._calc_fault,
                                     prerequisites_of_calc=deps)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    def _kernel_args(self, params: ExoParams, mode: str, qp_solver: str):
        """The constant arguments of :func:`_wecc_tick`: the planar model,
        the packed configuration and gain tables."""
        pm = self._wbd._compiled
        gc, qc = self._gait_cfg, self._qp.cfg
        cfg = np.zeros(20)
        cfg[_C_USE_ACC] = float(self._use_acc)
        cfg[_C_MU] = self._mu
        cfg[_C_BAND] = self._band
        cfg[_C_ROTOR] = qc.rotor_inertia if qc.include_rotor_inertia else 0.0
        cfg[_C_VMAX], cfg[_C_DT] = qc.velocity_max, qc.dt
        cfg[_C_PMAX], cfg[_C_TMAX] = qc.power_max, qc.torque_max
        cfg[_C_ABSOLUTE] = float(gc.f_lim_mode == "absolute")
        cfg[_C_RATIO], cfg[_C_FABS] = gc.f_lim_ratio, gc.f_lim_absolute
        cfg[_C_FLIGHT], cfg[_C_DEBOUNCE] = gc.flight_force, gc.debounce
        cfg[_C_USE_H] = float(gc.use_horizontal_grf)
        cfg[_C_GAMMA_MAX] = gc.gamma_max
        cfg[_C_NEG_TOL] = gc.negative_force_tolerance
        cfg[_C_HAPTIC] = float(mode != "transparent")
        cfg[_C_COND_A] = self._cond_a
        cfg[_C_COND_AN] = self._cond_a_n
        # Only the persistent-workspace solver may take the closed-form
        # point; "drake" and "rebuilt" solve every tick.
        cfg[_C_CLOSED_FORM] = float(qp_solver == "osqp"
                                    and self._qp.qp is not None
                                    and self._qp.qp.solver == "osqp")
        mv = np.array([qc.m_virt(GaitState.LEFT_STANCE),
                       qc.m_virt(GaitState.DOUBLE_STANCE)])
        gains = np.zeros((6, NQ))
        for row, code in ((0, GaitState.DOUBLE_STANCE),
                          (3, GaitState.FLIGHT)):
            k, c, q_star = haptic_gains(self._haptic, float(code))
            gains[row], gains[row + 1], gains[row + 2] = k, c, q_star
        filt = np.array([self._b, self._a])
        return (pm.parent, pm.offset, pm.mass, pm.com, pm.inertia, pm.ankle,
                pm.g0, cfg, self._c0, self._c1, mv, gains, filt)

    @property
    def period(self) -> float:
        return self._period

    @property
    def controller(self) -> VirtualMassController:
        """The QP part (its solver workspace, last solution)."""
        return self._qp

    # -- the tick ------------------------------------------------------------
    def _estimate(self, u: np.ndarray, x: np.ndarray) -> EstimateResult:
        """Steps 1-3 (module docstring) from the sensors and the state."""
        pos, vel, pitch, rate = u[0:4], u[4:8], u[12:13], u[13:14]
        q = np.concatenate((pitch, pos))
        v = np.concatenate((rate, vel))
        s_fault = sensor_fault(pos, vel, pitch, rate)
        dyn = compute_tick_dynamics(self._wbd, q, v, x[_I_STATE],
                                    x[_I_ALPHA])
        qdd = x[SLICES["qdd_command"]] if self._use_acc else None
        res = estimate(dyn, u[8:12], float(x[_I_GAMMA]), qdd,
                       method=self._method, friction_coefficient=self._mu,
                       last=x[SLICES["tau_int_held"]])
        return EstimateResult(q, v, dyn, res.tau_int, res.fault, s_fault)

    def _calc_estimate(self, context: Context, value) -> None:
        """(τ_int, estimator fault, sensor fault) of the inputs and state."""
        u = self._u.Eval(context)
        x = context.get_discrete_state_vector().get_value()
        if self._compiled:
            r = _wecc_estimate(u, x, *self._kargs[:8])
            if r[7] == 0.0:
                value.set_value((r[:5], int(r[5]), int(r[6])))
                return
        e = self._estimate(u, x)
        value.set_value((e.tau_int, e.est_fault, e.sensor_fault))

    def _calc_fault(self, context: Context, out: BasicVector) -> None:
        _, est_fault, s_fault = self._cache.Eval(context)
        x = context.get_discrete_state_vector().get_value()
        bits = (s_fault | fault_bits(float(x[_I_GFAULT])) | est_fault
                | fault_bits(float(x[_I_QPFAULT])))
        out.SetAtIndex(0, float(bits))

    def tick(self, u: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """The new state vector after one tick at time ``t`` (pure apart
        from the QP workspace) from the sensor vector ``u`` (18) and the
        state ``x`` (41)."""
        e = self._estimate(u, x)
        held = x[SLICES["cond_held"]]
        if e.dyn.valid:
            cur = e.dyn.current
            tau_used, held = condition(e.tau_int, cur.b, cur.g, e.dyn.J_r_ls,
                                       e.dyn.alpha, held, self._cond_a,
                                       self._cond_a_n)
        else:
            tau_used = e.tau_int
        tau_f = friction_torque(self._c0, self._c1, u[4:8], self._band)
        r = self._qp.compute(e.dyn, tau_used, x[SLICES["tau_int_desired"]],
                             e.v, tau_f, int(x[_I_PREV]))
        # The gait state machine's new memory (this tick's GRFs).
        mem = GaitMemory(state=GaitState(int(round(x[_I_STATE]))),
                         t_change=float(x[_I_TCHANGE]),
                         alpha=float(x[_I_ALPHA]), gamma=float(x[_I_GAMMA]),
                         fault=int(round(x[_I_GFAULT])),
                         grf=tuple(x[SLICES["grf"]].tolist()))
        g = gait_update(mem, u[14:16], u[16:18], t, self._gait_cfg)
        if self._mode == "transparent":
            y, z = x[SLICES["tau_int_desired"]], x[SLICES["filter_z"]]
        else:
            y, z = lowpass_step(self._b, self._a, spring_damper_torque(
                e.q, e.v, float(x[_I_STATE]), self._haptic),
                x[SLICES["filter_z"]])
        return np.concatenate((
            r.tau, (float(g.state), g.alpha, g.gamma), y, r.qdd, r.qdd_star,
            (float(r.status), float(g.fault), g.t_change), g.grf, z,
            e.tau_int, (float(r.fault), float(e.dyn.gait_state)), held))

    def fast_tick(self, u: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """:meth:`tick` by the compiled kernel :func:`_wecc_tick` (the same
        steps, tested equal); the solver (when the closed-form point is not
        the solution, or for "drake"/"rebuilt") and the rare fallbacks run
        here in Python."""
        new, aux = _wecc_tick(u, x, t, *self._kargs)
        flags = int(aux[0])
        ctrl = self._qp
        if flags == 0:
            ctrl.qp.closed_form_tick()
        elif flags & FALLBACK:  # singular double-stance normal equations
            return self.tick(u, x, t)
        elif flags & NEED_QP:
            p = QpProblem(aux[1:26].reshape(NQ, NQ), aux[26:31], aux[31:36],
                          aux[36:40], aux[40:44], aux[44:48])
            r = ctrl.solve(p, int(new[_I_PREV]), int(x[_I_PREV]),
                           aux[48:53], aux[53:57])
            new[_TAU:_TAU + NJ] = r.tau
            new[_QDD:_QDD + NQ] = r.qdd
            new[_STATUS] = float(r.status)
            new[_I_QPFAULT] = float(r.fault)
        elif flags & INVALID:
            ctrl.invalid()
        else:  # closed form after a gait-state switch
            ctrl.qp.reset_warm_start()
            ctrl.qp.closed_form_tick()
        return new

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        u = self._u.Eval(context)
        x = context.get_discrete_state_vector().get_value()
        if self._compiled:
            new = self.fast_tick(u, x, context.get_time())
        else:
            new = self.tick(u, x, context.get_time())
        xd.get_mutable_vector(0).SetFromVector(new)



# -- the compiled tick ---------------------------------------------------------
# Index constants of the state vector (compile-time constants in the kernel).
_TAU, _YD, _QDD, _QDS = (SLICES["motor_torque"].start,
                         SLICES["tau_int_desired"].start,
                         SLICES["qdd_command"].start,
                         SLICES["qdd_desired"].start)
_STATUS, _GRF, _Z, _HELD = (SLICES["solver_status"].start,
                            SLICES["grf"].start, SLICES["filter_z"].start,
                            SLICES["tau_int_held"].start)
_COND = SLICES["cond_held"].start
# Config vector of the kernel.
(_C_USE_ACC, _C_MU, _C_BAND, _C_ROTOR, _C_VMAX, _C_DT, _C_PMAX, _C_TMAX,
 _C_ABSOLUTE, _C_RATIO, _C_FABS, _C_FLIGHT, _C_DEBOUNCE, _C_USE_H,
 _C_GAMMA_MAX, _C_NEG_TOL, _C_HAPTIC, _C_CLOSED_FORM, _C_COND_A,
 _C_COND_AN) = range(20)
# Flags in aux[0].
NEED_QP, INVALID, SWITCH, FALLBACK = 1, 2, 4, 8
AUX_SIZE = 1 + 25 + 5 + 5 + 4 + 4 + 4 + 5 + 4


@core
def _dot(a, n):
    s = 0.0
    for i in range(n):
        s += a[i] * a[i]
    return s


@core
def _state_from_code(code):
    """gait_state_from_code: unknown or non-finite -> FLIGHT (0)."""
    if not math.isfinite(code):
        return 0
    c = int(round(code))
    return c if 0 <= c <= 3 else 0


@core
def _gait_core(x, grf_l, grf_r, t, cfg, out):
    """:func:`gait_update` (sanitize, classify, debounce, α, γ) on the held
    memory in ``x``; out = [state, t_change, α, γ, fault, grf (4)]."""
    use_h = cfg[_C_USE_H] > 0.0
    raw = np.empty(4)
    raw[0], raw[1], raw[2], raw[3] = grf_l[0], grf_l[1], grf_r[0], grf_r[1]
    invalid = False
    for i in range(4):
        if (use_h or i % 2 == 1) and not math.isfinite(raw[i]):
            raw[i] = x[_GRF + i]
            invalid = True
    for i in (1, 3):
        if raw[i] < 0.0:
            if raw[i] < -cfg[_C_NEG_TOL]:
                invalid = True
            raw[i] = 0.0
    if not use_h:
        raw[0] = 0.0
        raw[2] = 0.0
    f_lx, f_l, f_r = raw[0], raw[1], raw[3]
    total = f_l + f_r
    if total < cfg[_C_FLIGHT]:
        target = 0
    else:
        lim = (cfg[_C_FABS] if cfg[_C_ABSOLUTE] > 0.0
               else cfg[_C_RATIO] * (f_l + f_r))
        left_on, right_on = f_l > lim, f_r > lim
        if left_on and right_on:
            target = 3
        elif left_on:
            target = 1
        elif right_on:
            target = 2
        else:
            target = 0
    state = int(round(x[_I_STATE]))
    t_change = x[_I_TCHANGE]
    if target != state and t - t_change >= cfg[_C_DEBOUNCE] - _TIME_EPS:
        state, t_change = target, t
    alpha = x[_I_ALPHA]
    if state == 1:
        alpha = 1.0
    elif state == 2:
        alpha = 0.0
    elif state == 3:
        if total > 1e-9:
            alpha = min(1.0, max(0.0, f_l / total))
    if not use_h or f_l < GAMMA_MIN_VERTICAL_FORCE:
        gamma = 0.0
    else:
        gamma = min(cfg[_C_GAMMA_MAX], max(-cfg[_C_GAMMA_MAX], f_lx / f_l))
    out[0], out[1], out[2], out[3] = float(state), t_change, alpha, gamma
    out[4] = 1.0 if invalid else 0.0
    for i in range(4):
        out[5 + i] = raw[i]


@core
def _haptic_core(q, v, code, gains, filt, z, y_out, z_out):
    """spring_damper_torque (eq. 28) + one first-order lowpass_step."""
    left = right = False
    if math.isfinite(code):
        c = int(round(code))
        left = c == 1 or c == 3
        right = c == 2 or c == 3
    for i in range(5):
        st = (left if i <= 2 else right) if i > 0 else False
        r = 0 if st else 3
        if math.isfinite(q[i]) and math.isfinite(v[i]):
            raw = gains[r, i] * (q[i] - gains[r + 2, i]) + gains[r + 1, i] * v[i]
        else:
            raw = 0.0
        y = filt[0, 0] * raw + z[i]
        y_out[i] = y
        z_out[i] = filt[0, 1] * raw - filt[1, 1] * y + 0.0


@core
def _estimate_core(u, x, parent, offset, mass, com, inertia, ankle, g0, cfg):
    """Steps 1-3 of :meth:`WeccTick.tick` (sensor assembly, the dynamics of
    the held gait state, the estimate). Returns (q, v, state, valid, M, b,
    g (current model), τ_int, [estimator fault, sensor fault, fallback],
    J_r,ls (2x5, zeros if invalid), α of the dynamics)."""
    q, v = np.empty(5), np.empty(5)
    q[0], v[0] = u[12], u[13]
    for i in range(4):
        q[1 + i], v[1 + i] = u[i], u[4 + i]
    info = np.zeros(3)
    for i in range(14):
        if (i < 8 or i >= 12) and not math.isfinite(u[i]):
            info[1] = 2.0                              # Fault.SENSOR_INVALID
    # 2. dynamics at the held gait state and α (compute_tick_dynamics)
    state = _state_from_code(x[_I_STATE])
    valid = True
    alpha = 0.0
    if state == 1:
        alpha = 1.0
    elif state == 2:
        alpha = 0.0
    else:
        alpha = x[_I_ALPHA]
        if not math.isfinite(alpha):
            valid = False
        else:
            alpha = min(1.0, max(0.0, alpha))
    if valid and not (math.isfinite(_dot(q, 5)) and math.isfinite(_dot(v, 5))):
        valid = False
    M = np.zeros((5, 5))
    b = np.zeros(5)
    g = np.zeros(5)
    tau_int = np.empty(5)
    for i in range(5):
        tau_int[i] = x[_HELD + i]
    tau_j = u[8:12]
    Jr = np.zeros((2, 5))
    qdd_prev = x[_QDD:_QDD + 5]
    use_acc = cfg[_C_USE_ACC] > 0.0
    info[0] = 2.0                                      # held: SENSOR_INVALID
    if valid:
        Mf, bf, tg, JL, JR, aL, aR = _planar_flight_core(
            q, v, parent, offset, mass, com, inertia, ankle, g0)
        S, Jf = _project_core(Mf, bf, tg, JL, JR, aL, aR)
        Jr[:, :] = Jf[0]
        Mls, bls, gls = S[0, :25].reshape((5, 5)), S[0, 25:30], S[0, 30:35]
        Mrs, brs, grs = S[1, :25].reshape((5, 5)), S[1, 25:30], S[1, 30:35]
        if state == 1:
            M[:, :], b[:], g[:] = Mls, bls, gls
        elif state == 2:
            M[:, :], b[:], g[:] = Mrs, brs, grs
        else:
            Mb, bb, gb = _blend_core(alpha, Mls, bls, gls, Mrs, brs, grs)
            M[:, :], b[:], g[:] = Mb, bb, gb
        # 3. estimate (eqs. 15-19, method "bounded")
        if (math.isfinite(_dot(tau_j, 4))
                and not (use_acc and not math.isfinite(_dot(qdd_prev, 5)))):
            gam = x[_I_GAMMA]
            info[0] = 0.0
            if not math.isfinite(gam):
                gam = 0.0
                info[0] = 1.0                          # Fault.GRF_INVALID
            if state == 1:
                tau_int[:] = _residual_core(Mls, bls, gls, tau_j, qdd_prev,
                                            use_acc)
            elif state == 2:
                tau_int[:] = _residual_core(Mrs, brs, grs, tau_j, qdd_prev,
                                            use_acc)
            else:
                m_ls = _residual_core(Mls, bls, gls, tau_j, qdd_prev, use_acc)
                m_rs = _residual_core(Mrs, brs, grs, tau_j, qdd_prev, use_acc)
                sol = _double_stance_core(m_ls, m_rs, Jf[0], Jf[1], alpha,
                                          gam, cfg[_C_MU])
                if sol[9] == 0.0:
                    info[2] = 1.0                      # -> Python fallback
                elif math.isfinite(_dot(sol, 5)):
                    tau_int[:] = sol[:5]
                else:
                    info[0] = 2.0
    return q, v, state, valid, M, b, g, tau_int, info, Jr, alpha


@kernel(C1(R1, R1, I1, R2, R1, R2, R1, R2, F8, R1))
def _wecc_estimate(u, x, parent, offset, mass, com, inertia, ankle, g0, cfg):
    """The direct-feedthrough outputs: [τ_int (5), estimator fault, sensor
    fault, fallback]."""
    out = np.empty(8)
    r = _estimate_core(u, x, parent, offset, mass, com, inertia, ankle, g0,
                       cfg)
    out[:5] = r[7]
    out[5:] = r[8]
    return out


@kernel(Tuple((C1, C1))(R1, R1, F8, I1, R2, R1, R2, R1, R2, F8, R1, R1, R1,
                        R2, R2, R2))
def _wecc_tick(u, x, t, parent, offset, mass, com, inertia, ankle, g0, cfg,
               c0, c1, mv, gains, filt):
    """One WECC tick (the order of :meth:`WeccTick.tick`). Returns the new
    state and aux = [flags, A_M (25), b_eq, q̈*, lo, hi, τ_lim, g, τ_fc];
    with NEED_QP the QP entries of the state are left for the caller
    (solver), with FALLBACK nothing is valid (use :meth:`WeccTick.tick`)."""
    new = np.empty(STATE_SIZE)
    aux = np.zeros(AUX_SIZE)
    flags = 0
    q, v, state, valid, M, b, g, tau_int, info, Jr, alpha = _estimate_core(
        u, x, parent, offset, mass, com, inertia, ankle, g0, cfg)
    if info[2] > 0.0:
        aux[0] = FALLBACK
        return new, aux
    # 3b. conditioning of the estimate for the QP (estimate_conditioning)
    tau_used = tau_int.copy()
    for i in range(HELD_SIZE):
        new[_COND + i] = x[_COND + i]
    if valid:
        cond = _condition_core(tau_int, b, g, Jr, alpha,
                               x[_COND:_COND + HELD_SIZE], cfg[_C_COND_A],
                               cfg[_C_COND_AN])
        for i in range(5):
            tau_used[i] = cond[i]
        for i in range(HELD_SIZE):
            new[_COND + i] = cond[5 + i]
    # 4. friction compensation (eq. 11)
    tau_f = _friction_core(c0, c1, u[4:8], cfg[_C_BAND])
    # 5. QP (eqs. 21-27)
    tau_des = x[_YD:_YD + 5]
    for i in range(4):
        new[_TAU + i] = 0.0
    for i in range(5):
        new[_QDD + i] = 0.0
        new[_QDS + i] = 0.0
    new[_STATUS] = 4.0        # QpStatus.INVALID_INPUT
    new[_I_QPFAULT] = 2.0     # Fault.SENSOR_INVALID
    if not valid or not math.isfinite(_dot(tau_used, 5) + _dot(tau_des, 5)
                                      + _dot(v, 5) + _dot(tau_f, 4)):
        flags |= INVALID
    else:
        mvv = mv[0] if (state == 1 or state == 2) else mv[1]
        A, b_eq, qs, lo, hi, lim = _problem_core(
            M, b, g, tau_used, tau_des, v, tau_f, mvv, cfg[_C_ROTOR],
            cfg[_C_VMAX], cfg[_C_DT], cfg[_C_PMAX], cfg[_C_TMAX])
        if state != int(x[_I_PREV]):
            flags |= SWITCH
        cf = _closed_form_core(A.reshape((5, 5)), b_eq, qs, lo, hi, lim)
        for i in range(5):
            new[_QDS + i] = qs[i]
        if cfg[_C_CLOSED_FORM] > 0.0 and cf[9] > 0.0:
            moved = 0.0
            for j in range(4):
                tj, lj = cf[5 + j], lim[j]
                if tj > lj:
                    moved, tj = max(moved, tj - lj), lj
                elif tj < -lj:
                    moved, tj = max(moved, -lj - tj), -lj
                new[_TAU + j] = tj
            for i in range(5):
                new[_QDD + i] = cf[i]
            new[_STATUS] = 0.0    # QpStatus.SOLVED
            new[_I_QPFAULT] = 64.0 if moved > CLIP_TOLERANCE else 0.0
        else:
            flags |= NEED_QP
            aux[1:26] = A
            aux[26:31] = b_eq
            aux[31:36] = qs
            aux[36:40] = lo
            aux[40:44] = hi
            aux[44:48] = lim
            aux[48:53] = g
            aux[53:57] = tau_f
    # 6. gait state machine on this tick's GRFs
    gout = np.empty(9)
    _gait_core(x, u[14:16], u[16:18], t, cfg, gout)
    # 7. haptic reference (gait state held from the last tick)
    y, z = np.empty(5), np.empty(5)
    if cfg[_C_HAPTIC] > 0.0:
        _haptic_core(q, v, x[_I_STATE], gains, filt, x[_Z:_Z + 5], y, z)
    else:
        y[:] = x[_YD:_YD + 5]
        z[:] = x[_Z:_Z + 5]
    new[_I_STATE], new[_I_TCHANGE] = gout[0], gout[1]
    new[_I_ALPHA], new[_I_GAMMA], new[_I_GFAULT] = gout[2], gout[3], gout[4]
    for i in range(4):
        new[_GRF + i] = gout[5 + i]
    for i in range(5):
        new[_YD + i] = y[i]
        new[_Z + i] = z[i]
        new[_HELD + i] = tau_int[i]
    new[_I_PREV] = float(state)
    aux[0] = flags
    return new, aux

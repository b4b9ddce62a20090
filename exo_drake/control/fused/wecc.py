"""The whole WECC controller tick in ONE LeafSystem (the form that runs).

:func:`wecc_update_core` calls the blocks' compiled steps in the Diagram's
order and timing: 0. plausibility, 1. assembly, 2. stance dynamics at the
held gait state and α, 3. q̈ of the inertial term, 4. the estimate (eqs.
15-19), 5. its conditioning, 6. friction (eq. 11), 7. the QP (eqs. 21-27,
the solver only when a limit is active) with the held τ_int*, 8. the gait
state machine, 9. the haptic reference. Steps 1-4 are the direct-feedthrough
path (:func:`wecc_feedthrough_core`); the state is the union of the
Diagram's (:func:`state_layout`). Both forms give equal outputs
(tests/test_wecc_tick.py); why one system: docs/history.md.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from exo_drake.dynamics.jit import B1, C1, F8, R1, Tuple, core, kernel, record
from exo_drake.control.blocks.acceleration import (ACCEL_T,
                                                   AccelerationConfig,
                                                   acceleration_step)
from exo_drake.control.blocks.sensor_plausibility import (
    PLAUSIBILITY_T, PlausibilityConfig, check_core, check_load_cells_core)
from exo_drake.control.blocks.estimate_conditioning import (CONDITIONING_T,
                                                            HELD_SIZE,
                                                            ConditioningConfig,
                                                            condition_step)
from exo_drake.control.blocks.closed_chain import (
    CLOSED_CHAIN_T, STEP_SIZE as CC_STEP_SIZE, ClosedChainConfig, pack_core,
    problem_core)
from exo_drake.control.blocks.closed_chain_qp import ClosedChainController
from exo_drake.control.blocks.estimator import (ESTIMATOR_T, NO_LOAD_CELLS,
                                                EstimatorConfig,
                                                estimate_split_core)
from exo_drake.control.blocks.fault_or import fault_bits_core
from exo_drake.control.blocks.friction import (FRICTION_T, FrictionConfig,
                                               friction_core)
from exo_drake.control.fused.tick import (U_GRF, U_GRF_L, U_GRF_R, U_PITCH,
                                          U_Q,
                                          U_RATE, U_TAU, U_V, FusedTick,
                                          held_gait_core, hold_gait_core,
                                          initial_gait)
from exo_drake.control.blocks.gait_state_machine import (GAIT_T, GaitConfig,
                                                         gait_step)
from exo_drake.control.blocks.haptic_reference import (HAPTIC_T, HapticConfig,
                                                       haptic_step)
from exo_drake.control.blocks.qp_problem import (QP_T, R_FAULT, R_QDD, R_QDS,
                                                 R_STATUS, R_TAU, RESULT_SIZE,
                                                 QpConfig, QpStatus, qp_step)
from exo_drake.control.blocks.sensor_assembly import assemble_core
from exo_drake.control.blocks.stance_dynamics import tick_dynamics_core
from exo_drake.control.blocks.virtual_mass_qp import VirtualMassController
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.dynamics.kernels import (PLANAR_T, S_B, S_G, S_M, PlanarModel,
                                        ankle_terms_core)
from exo_drake.config.controller import (DOUBLE_STANCES, INERTIAS,
                                         ControllerConfig)
from exo_drake.config.params import ExoParams
from exo_drake.ports import LOAD_CELL_PORTS, SENSOR_PORTS, block_slices

NQ, NJ = 5, 4
_CLOSED_CHAIN = DOUBLE_STANCES.index("closed_chain")

# The sensor vector of the single input port: SENSOR_PORTS concatenated
# (then LOAD_CELL_PORTS when the estimator uses the load cells).
SENSOR_ORDER = tuple(SENSOR_PORTS)
SENSOR_SIZES = tuple(SENSOR_PORTS[n] for n in SENSOR_ORDER)
_LOAD0 = sum(SENSOR_SIZES)                    # the load cells' offset

# The discrete state vector: (name, size) in order. The first block holds
# the zero-order-hold outputs in order (the Diagram splits it with a
# Demultiplexer, no Python per read); the rest is memory, ending with the
# blocks whose size depends on the configuration (state_layout).
OUTPUT_BLOCKS = (("motor_torque", NJ), ("gait_state", 1), ("alpha", 1),
                 ("gamma", 1), ("tau_int_desired", NQ), ("qdd_command", NQ),
                 ("qdd_desired", NQ), ("solver_status", 1))
_MEMORY = (("gait_fault", 1), ("t_change", 1), ("grf", 4),   # gait machine
           ("tau_int_held", NQ),                             # estimator
           ("qp_fault", 1), ("prev_state", 1),               # QP
           ("cond_held", HELD_SIZE))                         # conditioning
# then "filter_z" (haptic filter, order x 5) and "accel_held" (measured q̈,
# inertia "measured" only).


_S = {k: v.start for k, v in block_slices(OUTPUT_BLOCKS + _MEMORY).items()}
_Z = sum(n for _, n in OUTPUT_BLOCKS + _MEMORY)   # start of filter_z
# Compile-time offsets of the kernels.
_TAU, _STATE, _ALPHA, _GAMMA = (_S["motor_torque"], _S["gait_state"],
                                _S["alpha"], _S["gamma"])
_YD, _QDD, _QDS, _STATUS = (_S["tau_int_desired"], _S["qdd_command"],
                            _S["qdd_desired"], _S["solver_status"])
_GFAULT, _TCHANGE, _GRF = _S["gait_fault"], _S["t_change"], _S["grf"]
_HELD, _QPFAULT, _PREV = (_S["tau_int_held"], _S["qp_fault"],
                          _S["prev_state"])
_COND = _S["cond_held"]


class WeccConfig(NamedTuple):
    """Every block's configuration, made once (:meth:`from_params`)."""

    model: PlanarModel
    gait: GaitConfig
    inertia: int                   # index in INERTIAS (0 none, 2 measured)
    acceleration: AccelerationConfig
    estimator: EstimatorConfig
    conditioning: ConditioningConfig
    friction: FrictionConfig
    qp: QpConfig
    haptic: HapticConfig
    plausibility: PlausibilityConfig
    double_stance: int              # index in DOUBLE_STANCE
    closed_chain: ClosedChainConfig

    @classmethod
    def from_params(cls, params: ExoParams, config: ControllerConfig, *,
                    dynamics: WholeBodyDynamics | None = None
                    ) -> "WeccConfig":
        """The blocks' configurations for ``config`` (a checked
        :class:`~exo_drake.config.controller.ControllerConfig`: mode, GRF
        use, rotor inertia, estimator options (the load cells, β), haptic
        filter order, the double-stance model and the closed chain's
        numbers) and the
        (checked) ``params``; ``dynamics``: a WholeBodyDynamics of
        ``params`` to share."""
        e = config.estimator
        wbd = dynamics if dynamics is not None else WholeBodyDynamics(params)
        period = float(params.control_period)
        return cls(
            wbd.planar,
            GaitConfig.from_params(
                params, use_horizontal_grf=config.use_horizontal_grf),
            INERTIAS.index(e.inertia),
            AccelerationConfig.make(
                period, cutoff_hz=float(e.acceleration_cutoff_hz)),
            EstimatorConfig.make(method=e.method,
                                 use_acceleration=e.inertia != "none",
                                 load_cells=e.foot_forces == "load_cells",
                                 inertia_gain=float(e.inertia_gain)),
            ConditioningConfig.from_params(params),
            FrictionConfig.from_params(params),
            QpConfig.from_params(
                params, include_rotor_inertia=config.include_rotor_inertia),
            HapticConfig.from_params(params, mode=config.mode,
                                     filter_order=config.haptic_filter_order),
            PlausibilityConfig.from_params(params),
            DOUBLE_STANCES.index(config.double_stance),
            ClosedChainConfig.from_params(
                params, config.closed_chain,
                include_rotor_inertia=config.include_rotor_inertia))

    @property
    def sensor_size(self) -> int:
        """The sensor vector's size: SENSOR_PORTS, and LOAD_CELL_PORTS with
        the load cells."""
        return _LOAD0 + (sum(LOAD_CELL_PORTS.values())
                         if self.estimator.load_cells else 0)


WECC_T = record(WeccConfig, model=PLANAR_T, gait=GAIT_T,
                acceleration=ACCEL_T, estimator=ESTIMATOR_T,
                conditioning=CONDITIONING_T, friction=FRICTION_T, qp=QP_T,
                haptic=HAPTIC_T, plausibility=PLAUSIBILITY_T,
                closed_chain=CLOSED_CHAIN_T)


def state_layout(cfg: WeccConfig) -> dict:
    """name -> slice of the discrete state vector for ``cfg`` (the union of
    the multi-system Diagram's discrete states)."""
    acc = (cfg.acceleration.held_size(NQ) if INERTIAS[cfg.inertia] ==
           "measured" else 0)
    return block_slices(OUTPUT_BLOCKS + _MEMORY + (
        ("filter_z", cfg.haptic.order * NQ), ("accel_held", acc)))


def initial_state(cfg: WeccConfig) -> np.ndarray:
    """The default discrete state: the multi-system Diagram's defaults."""
    x0 = np.zeros(state_layout(cfg)["accel_held"].stop)
    initial_gait(x0, _GAIT_AT)
    x0[_STATUS] = float(QpStatus.NOT_RUN)
    x0[_PREV] = -1.0
    return x0


# -- the compiled tick -------------------------------------------------------
_MEASURED = INERTIAS.index("measured")   # cfg.inertia: M_i q̈ from measured q̇
_GAIT_AT = (_STATE, _TCHANGE, _ALPHA, _GAMMA, _GFAULT, _GRF)   # held gait memory


class Feedthrough(NamedTuple):
    """Steps 1-4 of one tick (:func:`wecc_feedthrough_core`)."""

    q: np.ndarray          # (5) [θ0, LH, LK, RH, RK], rad
    v: np.ndarray          # (5) rad/s
    state: int             # gait state used (GaitState)
    alpha: float           # α used (eq. 8)
    valid: bool            # the sensors and the model are finite
    M: np.ndarray          # (5, 5) the tick's model (eqs. 1, 4-7)
    b: np.ndarray          # (5)
    g: np.ndarray          # (5)
    J: np.ndarray          # (2, 2, 5) [J_r,ls, J_l,rs]
    tau: np.ndarray        # (5) τ_int estimate (eqs. 15-19), Nm
    estimator_fault: int   # Fault bits
    sensor_fault: int      # Fault bits
    acceleration: np.ndarray   # the measured-q̈ filter's new state (or empty)
    S: np.ndarray          # (2, 35) both stance models (M, b, g)
    tau_left: np.ndarray   # (5) τ_int in the left stance model
    tau_right: np.ndarray  # (5) τ_int in the right stance model
    load_cells_used: bool  # eqs. 16-17 took the load cells
    load: np.ndarray       # (4) the load cells' readings (zeros unused)


@core(inline=False)
def wecc_feedthrough_core(cfg, u, x):
    """Steps 1-4 (module docstring) from the sensor vector ``u`` after step
    0 (its callers run :func:`check_core` once) and the state ``x``: a
    :class:`Feedthrough`."""
    q, v, f_sensor = assemble_core(u[U_Q], u[U_V], u[U_PITCH], u[U_RATE])
    state, alpha, valid, M, b, g, S, J = tick_dynamics_core(
        cfg.model, q, v, x[_STATE], x[_ALPHA])
    if cfg.inertia == _MEASURED:
        a0 = _Z + NQ * (cfg.haptic.b.shape[0] - 1)     # after filter_z
        n_acc = 2 * NQ + 1 + NQ * (cfg.acceleration.b.shape[0] - 1)
        qdd, acc = acceleration_step(cfg.acceleration, v, x[a0:a0 + n_acc])
    else:                                              # the held command
        qdd = x[_QDD:_QDD + NQ].copy()
        acc = np.empty(0)
    load = np.zeros(4)
    if u.shape[0] >= _LOAD0 + 4:
        load = u[_LOAD0:_LOAD0 + 4].copy()
    tau, t_ls, t_rs, f_est, used = estimate_split_core(
        cfg.estimator, state, alpha, valid, S[0, S_M].reshape((NQ, NQ)),
        S[0, S_B], S[0, S_G], S[1, S_M].reshape((NQ, NQ)), S[1, S_B],
        S[1, S_G], J[0], J[1], u[U_TAU], x[_GAMMA], qdd,
        x[_HELD:_HELD + NQ], u[U_GRF], load)
    if not used:
        load[:] = 0.0
    return Feedthrough(q, v, state, alpha, valid, M, b, g, J, tau, f_est,
                       f_sensor, acc, S, t_ls, t_rs, used, load)


@core
def _checked_core(cfg, u):
    """0. plausibility: (the checked sensor vector, its fault bits)."""
    u, f_plaus = check_core(cfg.plausibility, u)
    if cfg.estimator.load_cells:
        u, f_cells = check_load_cells_core(cfg.plausibility, u, _LOAD0)
        f_plaus |= f_cells
    return u, f_plaus


@core
def _feedthrough_out_core(r, f_plaus, x):
    """[τ_int (5), fault bits (1)] of steps 1-4 ``r``: the OR of the
    sensor, estimator, held gait and held QP faults (FaultOr)."""
    out = np.empty(NQ + 1)
    out[:NQ] = r.tau
    out[NQ] = float(f_plaus | r.sensor_fault | fault_bits_core(x[_GFAULT])
                    | r.estimator_fault | fault_bits_core(x[_QPFAULT]))
    return out


@kernel(C1(WECC_T, R1, R1))
def wecc_feedthrough(cfg, u, x):
    """The direct-feedthrough outputs: [τ_int (5), fault bits (1)]
    (:func:`_feedthrough_out_core`)."""
    u, f_plaus = _checked_core(cfg, u)
    return _feedthrough_out_core(wecc_feedthrough_core(cfg, u, x), f_plaus, x)


@core(inline=False)
def wecc_update_core(cfg, u, x, t, closed_form):
    """One WECC tick at time ``t`` (module docstring): (new state, the QP
    step vector, the feedthrough of ``u`` and ``x`` as
    :func:`wecc_feedthrough` gives it, from the same steps 1-4). Unless the
    QP step's flags say NEED_QP the QP entries of the new state are
    complete; else the caller solves."""
    u, f_plaus = _checked_core(cfg, u)              # 0. plausibility
    r = wecc_feedthrough_core(cfg, u, x)            # 1-4.
    new = np.empty(x.shape[0])
    # 5. conditioning of the estimate for the QP
    tau_used, cond = condition_step(cfg.conditioning, r.valid, r.tau, r.b,
                                    r.g, r.J[0], r.alpha,
                                    x[_COND:_COND + HELD_SIZE], r.q)
    # 6. friction compensation (eq. 11)
    tau_f = friction_core(cfg.friction, u[U_V])
    # 7. the virtual-mass QP (eqs. 21-27), τ_int* held from the last tick:
    # the paper's (the α-blend in double stance) or the closed chain's
    # (closed_chain.py: solved by the caller, which writes its result)
    if cfg.double_stance == _CLOSED_CHAIN and r.valid:
        A_k, a_k = ankle_terms_core(cfg.model, r.q, r.v)
        corr = tau_used - r.tau        # the conditioning, in both models
        P, qv, Am, lo, hi, info, gp, lim, qs = problem_core(
            cfg.closed_chain, r.state, r.v, r.S, r.J, A_k, a_k, tau_used,
            r.tau_left + corr, r.tau_right + corr, x[_YD:_YD + NQ], tau_f,
            u[U_GRF], r.load)
        step = pack_core(r.load_cells_used, P, qv, Am, lo, hi, info, gp,
                         lim, qs, tau_f)
        res = np.zeros(RESULT_SIZE)    # the caller's solve overwrites these
        res[R_TAU] = x[_TAU:_TAU + NJ]
        res[R_QDD] = x[_QDD:_QDD + NQ]
        res[R_QDS] = x[_QDS:_QDS + NQ]
        res[R_STATUS], res[R_FAULT] = x[_STATUS], x[_QPFAULT]
    else:
        step = qp_step(cfg.qp, r.valid, r.state, int(x[_PREV]), r.M, r.b,
                       r.g, tau_used, x[_YD:_YD + NQ], r.v, tau_f,
                       closed_form)
        res = step[:RESULT_SIZE]
    # 8. gait state machine on this tick's GRFs
    gm = gait_step(cfg.gait, held_gait_core(x, _GAIT_AT), u[U_GRF_L],
                   u[U_GRF_R], t)
    # 9. haptic reference on this tick's q, q̇, the held gait state
    nz = NQ * (cfg.haptic.b.shape[0] - 1)
    y, z = haptic_step(cfg.haptic, r.q, r.v, x[_STATE], x[_YD:_YD + NQ],
                       x[_Z:_Z + nz])
    new[:] = x
    new[_TAU:_TAU + NJ] = res[R_TAU]
    hold_gait_core(new, gm, _GAIT_AT)
    new[_YD:_YD + NQ] = y
    new[_QDD:_QDD + NQ] = res[R_QDD]
    new[_QDS:_QDS + NQ] = res[R_QDS]
    new[_STATUS] = res[R_STATUS]
    new[_Z:_Z + nz] = z
    new[_HELD:_HELD + NQ] = r.tau
    new[_QPFAULT] = res[R_FAULT]
    new[_PREV] = float(r.state)
    new[_COND:_COND + HELD_SIZE] = cond
    new[_Z + nz:_Z + nz + r.acceleration.shape[0]] = r.acceleration
    return new, step, _feedthrough_out_core(r, f_plaus, x)


wecc_update = kernel(Tuple((C1, C1, C1))(WECC_T, R1, R1, F8, B1))(
    wecc_update_core)


class WeccTick(FusedTick):
    """The WECC controller (Fig. 4) as one LeafSystem (module docstring).

    Input port:
        sensors (18): the SENSOR_PORTS of :mod:`exo_drake.ports`
        concatenated in their order (joint_position, joint_velocity,
        joint_torque_measured, backpack_pitch, backpack_rate, grf_left,
        grf_right); :func:`~exo_drake.control.diagrams.make_wecc_controller`
        (``form="fused"``) feeds it from the contract's ports by a
        Multiplexer.
    Output ports:
        state: the discrete state (:func:`state_layout`), the first 23
        entries being the held outputs of :data:`OUTPUT_BLOCKS`
        (motor_torque, gait_state, alpha, gamma, tau_int_desired,
        qdd_command, qdd_desired, solver_status) in order;
        feedthrough (6): direct feedthrough, [tau_int_estimate (5),
        fault (1)] (the Diagram splits it into those two ports).

    Args:
        config: every block's configuration (:meth:`WeccConfig.from_params`).
        period: the control period [s].
        solver: the QP's solver ("osqp", "drake" or a solver object,
            :mod:`exo_drake.control.blocks.qp_formulation`).
    """

    def __init__(self, config: WeccConfig, *, period: float,
                 solver="osqp") -> None:
        super().__init__(config, period=period,
                         initial_state=initial_state(config),
                         update_kernel=wecc_update,
                         feedthrough_kernel=wecc_feedthrough,
                         sensor_size=config.sensor_size)
        self._qp = VirtualMassController(config.qp, solver=solver)
        self._closed_form = self._qp.closed_form
        self._cc = (ClosedChainController() if config.double_stance == 1
                    else None)
        self._said_no_load_cells = False

    @property
    def config(self) -> WeccConfig:
        return self._cfg

    def _say_no_load_cells(self) -> None:
        """Once per controller: the load cells read NaN (the robot has none,
        or a reading failed); eqs. 16-17 use the plates' α and γ."""
        if not self._said_no_load_cells:
            self._said_no_load_cells = True
            warnings.warn(NO_LOAD_CELLS, RuntimeWarning, stacklevel=3)

    @property
    def controller(self) -> VirtualMassController:
        """The QP part (its solver workspace, last solution)."""
        return self._qp

    def step(self, u: np.ndarray, x: np.ndarray,
             t: float) -> tuple[np.ndarray, np.ndarray]:
        """(The new state vector after one tick at time ``t`` from the
        sensor vector ``u`` and the state ``x``, the feedthrough of ``u``
        and ``x``); pure apart from the QP solver's warm start: the kernel,
        then the QP's solve when a limit is active."""
        new, qp_step, feedthrough = self._update_kernel(
            self._cfg, u, x, t, self._closed_form)
        if self._cc is not None and qp_step.shape[0] == CC_STEP_SIZE:
            if self._cfg.estimator.load_cells and qp_step[0] < 0.5:
                self._say_no_load_cells()
            res = self._cc.complete(qp_step)
            new[_QDS:_QDS + NQ] = res[R_QDS]
        else:
            if self._cc is not None:   # invalid input: the safe zero command
                self._cc.reset_warm_start()
            res = self._qp.complete(qp_step)
        if res is not None:  # the solver's result
            new[_TAU:_TAU + NJ] = res[R_TAU]
            new[_QDD:_QDD + NQ] = res[R_QDD]
            new[_STATUS] = res[R_STATUS]
            new[_QPFAULT] = res[R_FAULT]
        return new, feedthrough

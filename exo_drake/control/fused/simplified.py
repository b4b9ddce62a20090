"""The whole simplified controller tick (Appendix A, Fig. 13) in ONE
LeafSystem, as :mod:`exo_drake.control.fused.wecc` is for WECC.

:func:`simplified_update_core` calls the blocks' compiled steps in the
Diagram's order and timing: 0. plausibility, 1. assembly, 2. friction (eq.
11), 3. the controller (eqs. 20, 21, 10) with the held gait state and τ_int*,
4. the gait state machine, 5. the haptic reference (eq. 28). Steps 0-3 are
the direct-feedthrough estimate (:func:`simplified_feedthrough`); the state
is the union of the Diagram's (:func:`state_layout`). Both forms give equal
outputs (tests/test_simplified_tick.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from exo_drake.dynamics.jit import C1, F8, R1, Tuple, core, kernel, record
from exo_drake.control.blocks.fault_or import fault_bits_core
from exo_drake.control.blocks.friction import (FRICTION_T, FrictionConfig,
                                               friction_core)
from exo_drake.control.fused.tick import (U_GRF_L, U_GRF_R, U_PITCH, U_Q,
                                          U_RATE, U_TAU, U_V, FusedTick,
                                          held_gait_core, hold_gait_core,
                                          initial_gait)
from exo_drake.control.blocks.gait_state_machine import (GAIT_T, GaitConfig,
                                                         gait_step)
from exo_drake.control.blocks.haptic_reference import (HAPTIC_T, HapticConfig,
                                                       haptic_step)
from exo_drake.control.blocks.sensor_assembly import assemble_core
from exo_drake.control.blocks.sensor_plausibility import (PLAUSIBILITY_T,
                                                          PlausibilityConfig,
                                                          check_core)
from exo_drake.control.blocks.simplified import (SIMPLIFIED_T,
                                                 SimplifiedConfig,
                                                 simplified_step)
from exo_drake.config.controller import ControllerConfig
from exo_drake.config.params import ExoParams
from exo_drake.ports import block_slices

NQ, NJ = 5, 4

# The held outputs, in order (split off the state by a Demultiplexer), then
# the memory, then the haptic filter's delay line ("filter_z", order x 5).
OUTPUT_BLOCKS = (("motor_torque", NJ), ("gait_state", 1), ("alpha", 1),
                 ("gamma", 1), ("tau_int_desired", NQ), ("qdd_command", NQ))
_MEMORY = (("gait_fault", 1), ("t_change", 1), ("grf", 4),   # gait machine
           ("tau_int_held", NQ), ("control_fault", 1),       # controller
           ("filter_held", NJ + 1))                          # its low-pass

_S = {k: v.start for k, v in block_slices(OUTPUT_BLOCKS + _MEMORY).items()}
_Z = sum(n for _, n in OUTPUT_BLOCKS + _MEMORY)   # start of filter_z
_TAU, _STATE, _ALPHA, _GAMMA = (_S["motor_torque"], _S["gait_state"],
                                _S["alpha"], _S["gamma"])
_YD, _QDD = _S["tau_int_desired"], _S["qdd_command"]
_GFAULT, _TCHANGE, _GRF = _S["gait_fault"], _S["t_change"], _S["grf"]
_HELD, _CFAULT, _FILT = (_S["tau_int_held"], _S["control_fault"],
                         _S["filter_held"])


class SimplifiedTickConfig(NamedTuple):
    """Every block's configuration, made once (:meth:`from_params`)."""

    control: SimplifiedConfig
    gait: GaitConfig
    friction: FrictionConfig
    haptic: HapticConfig
    plausibility: PlausibilityConfig

    @classmethod
    def from_params(cls, params: ExoParams, config: ControllerConfig
                    ) -> "SimplifiedTickConfig":
        """The blocks' configurations for ``config`` (mode, GRF use, rotor
        inertia, haptic filter order) and the (checked) ``params``."""
        return cls(
            SimplifiedConfig.from_params(
                params, include_rotor_inertia=config.include_rotor_inertia),
            GaitConfig.from_params(
                params, use_horizontal_grf=config.use_horizontal_grf),
            FrictionConfig.from_params(params),
            HapticConfig.from_params(params, mode=config.mode,
                                     filter_order=config.haptic_filter_order),
            PlausibilityConfig.from_params(params))


SIMPLIFIED_TICK_T = record(SimplifiedTickConfig, control=SIMPLIFIED_T,
                           gait=GAIT_T, friction=FRICTION_T, haptic=HAPTIC_T,
                           plausibility=PLAUSIBILITY_T)


def state_layout(cfg: SimplifiedTickConfig) -> dict:
    """name -> slice of the discrete state vector for ``cfg``."""
    return block_slices(OUTPUT_BLOCKS + _MEMORY
                        + (("filter_z", cfg.haptic.order * NQ),))


def initial_state(cfg: SimplifiedTickConfig) -> np.ndarray:
    """The default discrete state: the multi-system Diagram's defaults."""
    x0 = np.zeros(state_layout(cfg)["filter_z"].stop)
    initial_gait(x0, _GAIT_AT)
    return x0


_GAIT_AT = (_STATE, _TCHANGE, _ALPHA, _GAMMA, _GFAULT, _GRF)   # held gait memory


class Control(NamedTuple):
    """Steps 1-3 of one tick (:func:`_control_core`)."""

    q: np.ndarray          # (5) [θ0, LH, LK, RH, RK], rad
    v: np.ndarray          # (5) rad/s
    sensor_fault: int      # Fault bits of the assembly
    tau_int: np.ndarray    # (5) τ_int estimate (eq. 10), Nm
    tau: np.ndarray        # (4) the clipped command, Nm
    qdd: np.ndarray        # (5) q̈ command
    fault: int             # Fault bits of the controller
    filt: np.ndarray       # (5) the residual low-pass's new state


@core(inline=False)
def _control_core(cfg, u, x):
    """Steps 1-3 (module docstring) from the checked sensor vector ``u``
    and the state ``x``: a :class:`Control`."""
    q, v, f_sensor = assemble_core(u[U_Q], u[U_V], u[U_PITCH], u[U_RATE])
    tau_f = friction_core(cfg.friction, u[U_V])
    tau_int, tau, qdd, fault, filt = simplified_step(
        cfg.control, q, v, u[U_TAU], x[_STATE], x[_YD:_YD + NQ], tau_f,
        x[_HELD:_HELD + NQ], x[_FILT:_FILT + NJ + 1])
    return Control(q, v, f_sensor, tau_int, tau, qdd, fault, filt)


@core
def _feedthrough_out_core(r, f_plaus, x):
    """[τ_int (5), fault bits (1)] of steps 1-3 ``r``: the OR of the
    plausibility, sensor, held gait and held controller faults."""
    out = np.empty(NQ + 1)
    out[:NQ] = r.tau_int
    out[NQ] = float(f_plaus | r.sensor_fault | fault_bits_core(x[_GFAULT])
                    | fault_bits_core(x[_CFAULT]))
    return out


@kernel(C1(SIMPLIFIED_TICK_T, R1, R1))
def simplified_feedthrough(cfg, u, x):
    """The direct-feedthrough outputs: [τ_int (5), fault bits (1)]
    (:func:`_feedthrough_out_core`)."""
    u, f_plaus = check_core(cfg.plausibility, u)
    return _feedthrough_out_core(_control_core(cfg, u, x), f_plaus, x)


@core(inline=False)
def simplified_update_core(cfg, u, x, t):
    """One simplified tick at time ``t`` (module docstring): (the new
    state, the feedthrough of ``u`` and ``x`` as
    :func:`simplified_feedthrough` gives it, from the same steps 1-3)."""
    u, f_plaus = check_core(cfg.plausibility, u)    # 0. plausibility
    r = _control_core(cfg, u, x)                    # 1-3.
    gm = gait_step(cfg.gait, held_gait_core(x, _GAIT_AT),   # 4. gait
                   u[U_GRF_L], u[U_GRF_R], t)
    nz = NQ * (cfg.haptic.b.shape[0] - 1)           # 5. haptic reference
    y, z = haptic_step(cfg.haptic, r.q, r.v, x[_STATE], x[_YD:_YD + NQ],
                       x[_Z:_Z + nz])
    new = x.copy()
    new[_TAU:_TAU + NJ] = r.tau
    hold_gait_core(new, gm, _GAIT_AT)
    new[_YD:_YD + NQ] = y
    new[_QDD:_QDD + NQ] = r.qdd
    new[_HELD:_HELD + NQ] = r.tau_int
    new[_CFAULT] = float(r.fault)
    new[_FILT:_FILT + NJ + 1] = r.filt
    new[_Z:_Z + nz] = z
    return new, _feedthrough_out_core(r, f_plaus, x)


simplified_update = kernel(
    Tuple((C1, C1))(SIMPLIFIED_TICK_T, R1, R1, F8))(simplified_update_core)


class SimplifiedTick(FusedTick):
    """The simplified controller (Fig. 13) as one LeafSystem (module
    docstring).

    Input port:
        sensors (18): the SENSOR_PORTS of :mod:`exo_drake.ports`
        concatenated in their order (the WECC tick's input).
    Output ports:
        state: the discrete state (:func:`state_layout`), the first 17
        entries being the held outputs of :data:`OUTPUT_BLOCKS`
        (motor_torque, gait_state, alpha, gamma, tau_int_desired,
        qdd_command) in order;
        feedthrough (6): direct feedthrough, [tau_int_estimate (5),
        fault (1)] (the Diagram splits it into those two ports).

    Args:
        config: every block's configuration
            (:meth:`SimplifiedTickConfig.from_params`).
        period: the control period [s].
    """

    def __init__(self, config: SimplifiedTickConfig, *,
                 period: float) -> None:
        super().__init__(config, period=period,
                         initial_state=initial_state(config),
                         update_kernel=simplified_update,
                         feedthrough_kernel=simplified_feedthrough)

    @property
    def config(self) -> SimplifiedTickConfig:
        return self._cfg

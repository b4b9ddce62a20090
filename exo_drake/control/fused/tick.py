"""The LeafSystem shape both fused controller ticks share
(:class:`~exo_drake.control.fused.wecc.WeccTick`,
:class:`~exo_drake.control.fused.simplified.SimplifiedTick`).

One input port ``sensors`` (the SENSOR_PORTS of :mod:`exo_drake.ports`
concatenated in their order), one discrete state vector (output port
``state``), one periodic discrete update at the control period that
replaces the state by :meth:`FusedTick.tick`, and the direct-feedthrough
output ``feedthrough`` = [τ_int estimate (5), fault (1)], one call of the
feedthrough kernel ``feedthrough(config, u, x)`` (Drake caches the port's
value; the controller Diagram splits it with a C++ ``Demultiplexer`` into
its ``tau_int_estimate`` and ``fault`` ports: one Python entry when a log
reads both). The update also holds the feedthrough of the tick it takes (its
kernel computes it on the way to the new state), in
a second state group (output port ``feedthrough_held``): at t_k the value
``feedthrough`` had at t_(k−1), read with no Python (a simulation's log,
:mod:`exo_drake.runs.log_drain`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.control.blocks.gait_state_machine import (M_ALPHA, M_FAULT,
                                                          M_GAMMA, M_GRF,
                                                          M_STATE, M_TCHANGE,
                                                          MEMORY_SIZE,
                                                          GaitMemory)
from exo_drake.dynamics.jit import core
from exo_drake.ports import SENSOR_PORTS, block_slices

NQ = 5
# The sensor vector ``u``: the SENSOR_PORTS in order.
_U = block_slices(SENSOR_PORTS.items())
U_Q, U_V, U_TAU = (_U["joint_position"], _U["joint_velocity"],
                   _U["joint_torque_measured"])
U_PITCH, U_RATE = _U["backpack_pitch"], _U["backpack_rate"]
U_GRF_L, U_GRF_R = _U["grf_left"], _U["grf_right"]
U_GRF = slice(U_GRF_L.start, U_GRF_R.stop)      # both plates [Fx, Fz] x 2


def initial_gait(x0: np.ndarray, at) -> None:
    """The gait state machine's default memory (GaitStateMachine's: double
    stance, never changed) into a fused tick's initial state ``x0`` at the
    offsets ``at`` (:func:`held_gait_core`); the rest stays zero."""
    init = GaitMemory()
    x0[at[0]], x0[at[1]] = float(init.state), init.t_change
    x0[at[2]], x0[at[3]] = init.alpha, init.gamma


@core
def held_gait_core(x, at):
    """The gait state machine's memory (``MEMORY``) as a fused tick's state
    ``x`` holds it at the offsets ``at`` = (state, t_change, alpha, gamma,
    fault, the first of the four GRF entries)."""
    mem = np.empty(MEMORY_SIZE)
    mem[M_STATE], mem[M_TCHANGE] = x[at[0]], x[at[1]]
    mem[M_ALPHA], mem[M_GAMMA], mem[M_FAULT] = x[at[2]], x[at[3]], x[at[4]]
    mem[M_GRF] = x[at[5]:at[5] + 4]
    return mem


@core
def hold_gait_core(new, mem, at):
    """The gait memory ``mem`` into the new state ``new`` at the offsets
    ``at`` (:func:`held_gait_core`'s inverse)."""
    new[at[0]], new[at[1]] = mem[M_STATE], mem[M_TCHANGE]
    new[at[2]], new[at[3]], new[at[4]] = mem[M_ALPHA], mem[M_GAMMA], mem[M_FAULT]
    new[at[5]:at[5] + 4] = mem[M_GRF]


class FusedTick(ExoLeafSystem):
    """A controller tick in one LeafSystem (module docstring).

    .. pydrake_system::

        name: FusedTick
        input_ports:
        - sensors
        output_ports:
        - state
        - feedthrough
        - feedthrough_held

    Args:
        config: the blocks' configuration the kernels take.
        period: the control period [s].
        initial_state: the default discrete state.
        update_kernel, feedthrough_kernel: :func:`exo_drake.dynamics.jit.kernel`
            functions; compiled (or loaded) here, not in the first tick.
            The default :meth:`step` calls ``update_kernel(config, u, x,
            t)`` -> (new state, feedthrough).
        sensor_size: the sensor vector's size (default: SENSOR_PORTS;
            more when the controller takes optional ports too).
    """

    def __init__(self, config: Any, *, period: float,
                 initial_state: np.ndarray, update_kernel,
                 feedthrough_kernel, sensor_size: int | None = None) -> None:
        super().__init__()
        self._cfg = config
        self._period = float(period)
        self._update_kernel = update_kernel.entry()
        self._feedthrough = feedthrough_kernel.entry()
        self._u = self.DeclareVectorInputPort(
            "sensors", sum(SENSOR_PORTS.values()) if sensor_size is None
            else int(sensor_size))
        self._i_x = self.DeclareDiscreteState(initial_state)
        self._i_held = self.DeclareDiscreteState(np.zeros(NQ + 1))
        self.DeclareStateOutputPort("state", self._i_x)
        self.DeclareVectorOutputPort(
            "feedthrough", NQ + 1, self._calc_feedthrough,
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        self.DeclareStateOutputPort("feedthrough_held", self._i_held)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> Any:
        return self._cfg

    def _calc_feedthrough(self, context: Context, out) -> None:
        out.SetFromVector(self._feedthrough(
            self._cfg, self._u.Eval(context),
            context.get_discrete_state(self._i_x).get_value()))

    def step(self, u: np.ndarray, x: np.ndarray,
             t: float) -> tuple[np.ndarray, np.ndarray]:
        """(The new state vector after one tick at time ``t`` from the
        sensor vector ``u`` and the state ``x``, the feedthrough of ``u``
        and ``x``): one call of ``update_kernel(config, u, x, t)``, which
        computes the feedthrough on its way."""
        return self._update_kernel(self._cfg, u, x, t)

    def tick(self, u: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """The new state vector of :meth:`step`."""
        return self.step(u, x, t)[0]

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        # ``xd`` holds the current state on entry (Drake copies it in);
        # its own view of the state and one call per group to set it.
        new, feedthrough = self.step(self._u.Eval(context),
                                     xd.value(self._i_x), context.get_time())
        xd.set_value(self._i_x, new)
        xd.set_value(self._i_held, feedthrough)

"""Sensor assembly: the controller's generalized coordinates from the sensors.

    q = [backpack_pitch, joint_position]  = [θ0, LH, LK, RH, RK]   (5)
    v = [backpack_rate,  joint_velocity]                          (5)

Values pass through unchanged (NaN included); any non-finite entry sets
``Fault.SENSOR_INVALID``. Stateless, direct feedthrough; one
implementation, :func:`assemble_core`.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import C1, I8, R1, Tuple, core, kernel
from exo_drake.ports import SENSOR_PORTS

NQ = 5


@core
def assemble_core(pos, vel, pitch, rate):
    """(q (5), v (5), fault): q = [θ0, joints], v = [θ̇0, joint rates];
    fault = Fault.SENSOR_INVALID (2) if any entry is non-finite."""
    q, v = np.empty(5), np.empty(5)
    q[0], v[0] = pitch[0], rate[0]
    fault = 0
    if not (math.isfinite(pitch[0]) and math.isfinite(rate[0])):
        fault = 2
    for i in range(4):
        q[1 + i], v[1 + i] = pos[i], vel[i]
        if not (math.isfinite(pos[i]) and math.isfinite(vel[i])):
            fault = 2
    return q, v, fault


assemble = kernel(Tuple((C1, C1, I8))(R1, R1, R1, R1))(assemble_core)


class SensorAssembly(ExoLeafSystem):
    """q and v of the stance models from the sensors, and a fault bit.

    .. pydrake_system::

        name: SensorAssembly
        input_ports:
        - joint_position
        - joint_velocity
        - backpack_pitch
        - backpack_rate
        output_ports:
        - q
        - v
        - fault

    Inputs joint_position (4) [rad], joint_velocity (4) [rad/s],
    backpack_pitch (1) [rad], backpack_rate (1) [rad/s]; outputs q (5)
    [rad], v (5) [rad/s] as [θ0, LH, LK, RH, RK], fault (1, the bits as a
    float). Stateless, direct feedthrough.
    """

    def __init__(self) -> None:
        super().__init__()
        self._step = assemble.entry()
        self._pos = self.DeclareVectorInputPort(
            "joint_position", SENSOR_PORTS["joint_position"])
        self._vel = self.DeclareVectorInputPort(
            "joint_velocity", SENSOR_PORTS["joint_velocity"])
        self._pitch = self.DeclareVectorInputPort(
            "backpack_pitch", SENSOR_PORTS["backpack_pitch"])
        self._rate = self.DeclareVectorInputPort(
            "backpack_rate", SENSOR_PORTS["backpack_rate"])
        every = {self.all_input_ports_ticket()}
        for i, name in enumerate(("q", "v")):
            self.DeclareVectorOutputPort(
                name, NQ,
                lambda c, o, i=i: o.SetFromVector(self._assemble(c)[i]),
                prerequisites_of_calc=every)
        self.DeclareVectorOutputPort("fault", 1, self._calc_fault,
                                     prerequisites_of_calc=every)

    def _assemble(self, context: Context):
        return self._step(self._pos.Eval(context), self._vel.Eval(context),
                          self._pitch.Eval(context), self._rate.Eval(context))

    def _calc_fault(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, float(self._assemble(context)[2]))

"""Sensor assembly: the controller's generalized coordinates from the sensors.

    q = [backpack_pitch, joint_position]  = [θ0, LH, LK, RH, RK]   (5)
    v = [backpack_rate,  joint_velocity]                          (5)

(SENSOR_PORTS of :mod:`exo_drake.ports`; the IMU pitch is θ0 of the stance
models, positive = reclining, and the joint order is the contract's.)

Sensor check: any non-finite entry of these four inputs sets
``Fault.SENSOR_INVALID`` on ``fault``. The values are passed through
unchanged (NaN included): downstream, :class:`StanceDynamics` then reports
``valid=False`` and the QP / simplified controller command zero torque --
the safe command for invalid sensors; the estimator holds its last
estimate. Stateless, direct feedthrough.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from exo_drake.ports import SENSOR_PORTS, Fault

NQ = 5


def sensor_fault(*readings: np.ndarray) -> int:
    """Fault.SENSOR_INVALID if any entry of the readings is non-finite."""
    for r in readings:
        # r·r is finite iff r is, unless some |r_i| > 1e154 (then check).
        if not math.isfinite(float(r.dot(r))) and not np.isfinite(r).all():
            return int(Fault.SENSOR_INVALID)
    return 0


class SensorAssembly(LeafSystem):
    """Input ports: joint_position (4), joint_velocity (4), backpack_pitch
    (1), backpack_rate (1). Output ports: q (5), v (5), fault (1)."""

    def __init__(self) -> None:
        super().__init__()
        self._pos = self.DeclareVectorInputPort(
            "joint_position", SENSOR_PORTS["joint_position"])
        self._vel = self.DeclareVectorInputPort(
            "joint_velocity", SENSOR_PORTS["joint_velocity"])
        self._pitch = self.DeclareVectorInputPort(
            "backpack_pitch", SENSOR_PORTS["backpack_pitch"])
        self._rate = self.DeclareVectorInputPort(
            "backpack_rate", SENSOR_PORTS["backpack_rate"])
        self.DeclareVectorOutputPort(
            "q", NQ, self._calc_q,
            prerequisites_of_calc={self._pos.ticket(), self._pitch.ticket()})
        self.DeclareVectorOutputPort(
            "v", NQ, self._calc_v,
            prerequisites_of_calc={self._vel.ticket(), self._rate.ticket()})
        self.DeclareVectorOutputPort(
            "fault", 1, self._calc_fault,
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc_q(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(np.concatenate([self._pitch.Eval(context),
                                          self._pos.Eval(context)]))

    def _calc_v(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(np.concatenate([self._rate.Eval(context),
                                          self._vel.Eval(context)]))

    def _calc_fault(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, float(sensor_fault(
            self._pos.Eval(context), self._vel.Eval(context),
            self._pitch.Eval(context), self._rate.Eval(context))))

"""RobotStatusEncoder: the robot side's sensor readings -> ``exo_status``.

One message per control period (333 Hz, Section II-A) from the station's
``SENSOR_PORTS``, as they hold at the publish instant t_k (the sample of
t_{k-1}, what a directly wired controller reads at t_k): ``utime =
round(t * 1e6)``, ``sequence = round(t / period)`` (int32). ``enable`` is
``dead_man`` (>= 0.5, unconnected = pressed) and not ``shut_down``
(the gate's latch); ``has_horizontal_grf`` and ``session`` (the gate's
robot session) fixed at construction; the publishing loop signs the
message.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.hardware.lcmtypes import exo_status
from exo_drake.config.params import ExoParams
from exo_drake.ports import LOAD_CELL_PORTS, SENSOR_PORTS

_INT32 = 2 ** 32


def status_tick(t: float, period: float) -> int:
    """Index of the last robot tick at or before ``t`` (robust to the
    floating-point error of periodic event times)."""
    return int(math.floor(t / period + 1e-6))


def wrap_int32(k: int) -> int:
    """``k`` as a two's-complement int32 (the ``sequence`` field)."""
    return ((int(k) + 2 ** 31) % _INT32) - 2 ** 31


def dead_man_pressed(port, context) -> bool:
    """True when the optional ``dead_man`` input is unconnected or >= 0.5
    (NaN counts as released)."""
    if not port.HasValue(context):
        return True
    x = float(port.Eval(context)[0])
    return x >= 0.5


class RobotStatusEncoder(ExoLeafSystem):
    """Inputs: every ``SENSOR_PORTS`` entry, ``dead_man`` and ``shut_down``
    (1 each, optional), the ``LOAD_CELL_PORTS`` (optional: all connected
    and finite -> ``has_load_cells``).
    Abstract output ``lcm_status`` (``exo_status``), computed when the
    publisher evaluates it (module doc).

    .. pydrake_system::

        name: RobotStatusEncoder
        input_ports:
        - joint_position
        - joint_velocity
        - joint_torque_measured
        - backpack_pitch
        - backpack_rate
        - grf_left
        - grf_right
        - dead_man (optional)
        - shut_down (optional)
        output_ports:
        - lcm_status
    """

    def __init__(self, params: ExoParams, *, has_horizontal_grf: bool = True,
                 session: int = 0) -> None:
        super().__init__()
        self._period = float(params.control_period)
        self._horizontal = bool(has_horizontal_grf)
        self._session = int(session)
        for name, n in SENSOR_PORTS.items():
            self.DeclareVectorInputPort(name, BasicVector(n))
        # Optional: a robot with load cells connects them (else or NaN:
        # has_load_cells false).
        self._cells = {n: self.DeclareVectorInputPort(n, BasicVector(k))
                       for n, k in LOAD_CELL_PORTS.items()}
        self._dead_man = self.DeclareVectorInputPort("dead_man", BasicVector(1))
        self._shut_down = self.DeclareVectorInputPort("shut_down",
                                                      BasicVector(1))
        self.DeclareAbstractOutputPort(
            "lcm_status", lambda: AbstractValue.Make(exo_status()), self._calc)

    @property
    def period(self) -> float:
        return self._period

    def make_status(self, context) -> exo_status:
        """The ``exo_status`` for the current inputs and time."""
        t = context.get_time()
        x = {name: np.asarray(self.GetInputPort(name).Eval(context), float)
             for name in SENSOR_PORTS}
        msg = exo_status()
        msg.utime = int(round(t * 1e6))
        msg.sequence = wrap_int32(status_tick(t, self._period))
        msg.num_joints = 4
        msg.joint_position = [float(v) for v in x["joint_position"]]
        msg.joint_velocity = [float(v) for v in x["joint_velocity"]]
        msg.joint_torque = [float(v) for v in x["joint_torque_measured"]]
        msg.backpack_pitch = float(x["backpack_pitch"][0])
        msg.backpack_rate = float(x["backpack_rate"][0])
        msg.grf_left = [float(v) for v in x["grf_left"]]
        msg.grf_right = [float(v) for v in x["grf_right"]]
        msg.has_horizontal_grf = self._horizontal
        cells = {n: np.asarray(p.Eval(context), float)
                 for n, p in self._cells.items() if p.HasValue(context)}
        msg.has_load_cells = (len(cells) == len(LOAD_CELL_PORTS) and all(
            np.all(np.isfinite(v)) for v in cells.values()))
        for n in LOAD_CELL_PORTS:
            msg.__setattr__(n, [float(v) for v in cells[n]]
                            if msg.has_load_cells else [0.0, 0.0])
        shut_down = (self._shut_down.HasValue(context)
                     and not float(self._shut_down.Eval(context)[0]) < 0.5)
        msg.enable = dead_man_pressed(self._dead_man, context) and not shut_down
        msg.session = self._session
        msg.tag = bytes(32)
        return msg

    def _calc(self, context, output) -> None:
        output.set_value(self.make_status(context))

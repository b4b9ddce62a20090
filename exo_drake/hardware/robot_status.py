"""RobotStatusEncoder: the robot side's sensor readings -> ``exo_status``.

The robot-side bridge (the drives' CANopen bridge on the real X2, the
simulated exo of :mod:`exo_drake.hardware.sim_robot` here) publishes one
``exo_status`` per control period (paper Section II-A: 333 Hz). This system
makes that message from the station's ``SENSOR_PORTS`` (the port contract of
:mod:`exo_drake.ports`, so the controller's
:class:`~exo_drake.hardware.decoder.StatusDecoder` gives back exactly the
values the directly wired controller reads) and the robot's own dead-man /
enable switch.

Clock and sequence (stateless, from the robot's context time ``t``, the
publisher being periodic at ``period`` with offset 0):

- ``utime = round(t * 1e6)``: the robot clock when the message is sent;
- ``sequence = k = round(t / period)`` (wrapped to int32): the tick index,
  +1 per published message, as the .lcm file requires.

The readings are the values the station's sensor ports *hold* at ``t``: the
station's sensors are sampled zero-order holds (station/sensors.py), so at
the publish instant ``t_k`` -- Drake runs publish events before the update
events of the same time -- they hold the sample taken at ``t_{k-1}``, which
is exactly what a directly wired controller reads at ``t_k``. (A hardware
bridge publishing its last completed CANopen sample has the same one-sample
age.) At ``t = 0`` they hold the initial sample.

Input ``dead_man`` (1, optional): >= 0.5 = pressed (enable); unconnected =
pressed (the simulated person keeps the switch pressed). Input
``shut_down`` (1, optional, unconnected = 0): the robot side's latched
shutdown (:class:`~exo_drake.hardware.robot_safety.RobotCommandGate`).
``enable`` of the message is "dead-man pressed and not shut down".
``has_horizontal_grf`` is fixed at construction (force plates: true; FSR
insoles: false), and so is ``session``: the robot side's session (the
command gate's ``robot_session``, :mod:`~exo_drake.hardware.link`). The
message's ``tag`` is zeros: the loop that publishes it signs it
(:meth:`~exo_drake.hardware.auth.MessageAuth.sign`).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from exo_drake.hardware.lcmtypes import exo_status
from exo_drake.config.params import ExoParams
from exo_drake.ports import SENSOR_PORTS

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


class RobotStatusEncoder(LeafSystem):
    """Inputs: every ``SENSOR_PORTS`` entry, ``dead_man`` and ``shut_down``
    (1 each, optional).
    Abstract output ``lcm_status`` (``exo_status``), computed when the
    publisher evaluates it (module doc)."""

    def __init__(self, params: ExoParams, *, has_horizontal_grf: bool = True,
                 session: int = 0) -> None:
        super().__init__()
        self._period = float(params.control_period)
        self._horizontal = bool(has_horizontal_grf)
        self._session = int(session)
        for name, n in SENSOR_PORTS.items():
            self.DeclareVectorInputPort(name, BasicVector(n))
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
        shut_down = (self._shut_down.HasValue(context)
                     and not float(self._shut_down.Eval(context)[0]) < 0.5)
        msg.enable = dead_man_pressed(self._dead_man, context) and not shut_down
        msg.session = self._session
        msg.tag = bytes(32)
        return msg

    def _calc(self, context, output) -> None:
        output.set_value(self.make_status(context))

"""CommandEncoder: the controller's motor torque -> ``exo_command`` message.

The controller side's last line of defence: torque is sent only while
``valid`` is 1 and ``status_fault`` has none of STATUS_STALE, STATUS_INVALID,
DISABLED (else zero, ``enable`` false, mode OFF); each torque clipped to
±``params.limits.torque_max`` and NaN -> 0 (``COMMAND_CLIPPED``);
``fault_bits`` = status | controller | clip faults. ``utime`` is the
controller clock, ``status_sequence`` the last accepted status (-1 before).
The link fields (session, sequence, robot session, tag) are left zero: the
publishing loop fills and signs them
(:meth:`~exo_drake.hardware.link.ControllerLink.sign_command`).
:func:`off_command` is the zero-torque message.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.hardware.lcmtypes import exo_command
from exo_drake.config.params import ExoParams, ParamError
from exo_drake.ports import COMMAND_PORT, Fault

_STATUS_BLOCKING = Fault.STATUS_STALE | Fault.STATUS_INVALID | Fault.DISABLED


class ControllerMode(enum.IntEnum):
    """``exo_command.controller_mode`` codes (also listed in
    ``lcmtypes/exo_command.lcm``)."""

    OFF = 0          # zero torque: not enabled, stale or invalid status
    TRANSPARENT = 1  # controller running, tau_int* = 0 (transparency)
    HAPTIC = 2       # controller running, haptic spring-damper (eq. 28)
    SAFE = 3         # controller running, its fault output set: safe command


def _fault_bits(x: float) -> int | None:
    """Fault float -> int bits, ``None`` if not a valid bit mask."""
    if not math.isfinite(x) or x < 0 or x >= 2 ** 31 or x != math.floor(x):
        return None
    return int(x)


def off_command(*, utime: int, status_sequence: int, fault_bits: int,
                num_joints: int = 4) -> exo_command:
    """The disabled command: all torques exactly zero, ``enable`` false,
    mode OFF."""
    msg = exo_command()
    msg.utime = int(utime)
    msg.status_sequence = int(status_sequence)
    msg.num_joints = int(num_joints)
    msg.motor_torque = [0.0] * int(num_joints)
    msg.enable = False
    msg.controller_mode = int(ControllerMode.OFF)
    msg.fault_bits = int(fault_bits)
    msg.tag = bytes(32)
    return msg


def _sequence_field(seq: float) -> int:
    return (int(seq) if math.isfinite(seq) and -2 ** 31 <= seq < 2 ** 31
            else -1)


class CommandEncoder(ExoLeafSystem):
    """Inputs ``motor_torque`` (4), ``controller_fault`` (1, optional),
    ``status_fault`` (1), ``valid`` (1), ``status_sequence`` (1),
    ``status_utime`` (1); abstract output ``lcm_command`` (``exo_command``).
    Stateless: the message is computed when the publisher evaluates it.

    .. pydrake_system::

        name: CommandEncoder
        input_ports:
        - motor_torque
        - controller_fault (optional)
        - status_fault
        - valid
        - status_sequence
        - status_utime
        output_ports:
        - lcm_command
    """

    def __init__(self, params: ExoParams, *,
                 controller_mode: ControllerMode = ControllerMode.TRANSPARENT
                 ) -> None:
        super().__init__()
        if controller_mode not in (ControllerMode.TRANSPARENT,
                                   ControllerMode.HAPTIC):
            raise ParamError(
                f"controller_mode: must be TRANSPARENT (1) or HAPTIC (2), "
                f"got {controller_mode!r}")
        tmax = params.limits.torque_max
        if not (math.isfinite(tmax) and tmax > 0):
            raise ParamError(f"limits.torque_max: must be > 0, got {tmax}")
        self._torque_max = float(tmax)
        self._mode = ControllerMode(controller_mode)
        name, n = COMMAND_PORT
        self._n = n
        self.DeclareVectorInputPort(name, BasicVector(n))
        for port in ("controller_fault", "status_fault", "valid",
                     "status_sequence", "status_utime"):
            self.DeclareVectorInputPort(port, BasicVector(1))
        self.DeclareAbstractOutputPort(
            "lcm_command", lambda: AbstractValue.Make(exo_command()),
            self._calc)

    @property
    def torque_max(self) -> float:
        return self._torque_max

    def _scalar(self, context, name: str, default: float) -> float:
        port = self.GetInputPort(name)
        if not port.HasValue(context):
            return default
        return float(port.Eval(context)[0])

    def make_command(self, context) -> exo_command:
        """The ``exo_command`` for the current inputs (see module doc)."""
        tau_in = np.asarray(self.GetInputPort(COMMAND_PORT[0]).Eval(context),
                            dtype=float)
        valid = self._scalar(context, "valid", 0.0)
        status_bits = _fault_bits(self._scalar(context, "status_fault", 0.0))
        ctrl_bits = _fault_bits(self._scalar(context, "controller_fault", 0.0))
        seq = self._scalar(context, "status_sequence", -1.0)

        bits = Fault.NONE
        readable = status_bits is not None and ctrl_bits is not None
        if status_bits is not None:
            bits |= status_bits
        if ctrl_bits is not None:
            bits |= ctrl_bits
        if not readable:
            bits |= Fault.SENSOR_INVALID
        enabled = (readable and valid == 1.0
                   and not (status_bits & _STATUS_BLOCKING))

        utime = int(round(context.get_time() * 1e6))
        if not enabled:
            return off_command(utime=utime, status_sequence=_sequence_field(seq),
                               fault_bits=int(bits), num_joints=self._n)
        finite = np.isfinite(tau_in)
        tau = np.clip(np.where(finite, tau_in, 0.0),
                      -self._torque_max, self._torque_max)
        if (not finite.all()) or np.any(np.abs(tau_in[finite])
                                        > self._torque_max):
            bits |= Fault.COMMAND_CLIPPED
        msg = exo_command()
        msg.utime = utime
        msg.status_sequence = _sequence_field(seq)
        msg.num_joints = self._n
        msg.motor_torque = [float(x) for x in tau]
        msg.enable = True
        msg.controller_mode = int(ControllerMode.SAFE if ctrl_bits
                                  else self._mode)
        msg.fault_bits = int(bits)
        msg.tag = bytes(32)
        return msg

    def _calc(self, context, output) -> None:
        output.set_value(self.make_command(context))

"""DiagnosticsEncoder: the controller's diagnostics of a tick -> one
``exo_diagnostics`` LCM message (``EXO_DIAGNOSTICS``).

Copies ``DIAGNOSTIC_PORTS`` (τ_int estimate, its target, q̈, gait state, α, γ,
fault), taken through a :class:`~exo_drake.hardware.tick_sampler.TickSampler`
so tick k's message holds what the updates at t_k used, and the same tick's
``exo_command`` (its ``utime``, ``status_sequence``, torque, mode and fault
bits, to match the two). An invalid gait state or fault code is written as
-1; floats as they are. Stateless.
"""

from __future__ import annotations

import math

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.hardware.lcmtypes import exo_command, exo_diagnostics
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS,
                             Fault)

# the controller outputs copied into the message
DIAGNOSTIC_INPUTS = {name: DIAGNOSTIC_PORTS[name] for name in (
    "tau_int_estimate", "tau_int_desired", "qdd_command", "gait_state",
    "alpha", "gamma", "fault")}


def _small_int(x: float, upper: int) -> int | None:
    """``x`` as an int in [0, upper), ``None`` if it is not one."""
    if not math.isfinite(x) or x != math.floor(x) or not 0 <= x < upper:
        return None
    return int(x)


class DiagnosticsEncoder(ExoLeafSystem):
    """Inputs ``DIAGNOSTIC_INPUTS`` (vector ports of the controller's
    diagnostic outputs, same names and sizes) and ``lcm_command``
    (abstract ``exo_command`` of the tick); abstract output
    ``lcm_diagnostics`` (``exo_diagnostics``; module doc).

    .. pydrake_system::

        name: DiagnosticsEncoder
        input_ports:
        - tau_int_estimate
        - tau_int_desired
        - qdd_command
        - gait_state
        - alpha
        - gamma
        - fault
        - lcm_command
        output_ports:
        - lcm_diagnostics
    """

    def __init__(self) -> None:
        super().__init__()
        for name, n in DIAGNOSTIC_INPUTS.items():
            self.DeclareVectorInputPort(name, BasicVector(n))
        self.DeclareAbstractInputPort(
            "lcm_command", AbstractValue.Make(exo_command()))
        self.DeclareAbstractOutputPort(
            "lcm_diagnostics", lambda: AbstractValue.Make(exo_diagnostics()),
            self._calc)

    def _vec(self, context, name: str) -> list[float]:
        return [float(x) for x in self.GetInputPort(name).Eval(context)]

    def make_message(self, context) -> exo_diagnostics:
        """The ``exo_diagnostics`` of the current inputs (module doc)."""
        cmd = self.GetInputPort("lcm_command").Eval(context)
        msg = exo_diagnostics()
        msg.utime = int(cmd.utime)
        msg.status_sequence = int(cmd.status_sequence)
        msg.num_joints = COMMAND_PORT[1]
        msg.num_coordinates = DIAGNOSTIC_INPUTS["tau_int_estimate"]
        msg.tau_int_estimate = self._vec(context, "tau_int_estimate")
        msg.tau_int_desired = self._vec(context, "tau_int_desired")
        msg.qdd_command = self._vec(context, "qdd_command")
        msg.motor_torque = [float(x) for x in cmd.motor_torque]
        gait = _small_int(self._vec(context, "gait_state")[0], 128)
        msg.gait_state = -1 if gait is None else gait
        msg.alpha = self._vec(context, "alpha")[0]
        msg.gamma = self._vec(context, "gamma")[0]
        ctrl = _small_int(self._vec(context, "fault")[0], 2 ** 31)
        msg.controller_fault_bits = -1 if ctrl is None else ctrl
        msg.qp_failed = ctrl is not None and bool(ctrl & Fault.QP_FAILED)
        msg.controller_mode = int(cmd.controller_mode)
        msg.fault_bits = int(cmd.fault_bits)
        return msg

    def _calc(self, context, output) -> None:
        output.set_value(self.make_message(context))


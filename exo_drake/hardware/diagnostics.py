"""DiagnosticsEncoder: the controller's diagnostics of a tick -> one
``exo_diagnostics`` LCM message (the bench channel ``EXO_DIAGNOSTICS``).

Beside the :class:`~exo_drake.hardware.encoder.CommandEncoder` in the
hardware Diagram (:func:`~exo_drake.hardware.interface.
make_hardware_diagram`): it reads the controller's diagnostic outputs
(``exo_drake.ports.DIAGNOSTIC_PORTS``: the interaction torque estimate
tau_int (eqs. 15/24), its filtered target, the accelerations pursued (eq.
13), the gait state (Fig. 2), alpha (eq. 8), gamma (eq. 18), the fault
output) and the ``exo_command`` of the same tick, and copies them into one
message. The diagram feeds it the controller's outputs through a
:class:`~exo_drake.hardware.tick_sampler.TickSampler`, so tick k's message
carries the values the project's logs record at t_k (``hardware --log``,
``replay``, the simulation's log.npz): what the controller's updates at
t_k computed with -- the estimate and the fault output of status k, and
the states in effect at t_k (gait state, alpha, gamma, the accelerations
of the previous tick's QP) -- beside command k, the result of those
updates. Evaluated after the updates instead, the direct-feedthrough
estimate would mix status k with the states of t_k's updates, a value the
controller never used. The message's ``utime``, ``status_sequence``, ``motor_torque``,
``controller_mode`` and ``fault_bits`` are the command's, so a diagnostics
message and the command it explains are matched by ``utime`` (or
``status_sequence``). Nothing is computed here but the copy and
``qp_failed`` (the fault output has ``Fault.QP_FAILED``).

A gait state or a fault output that is not a non-negative integer (not
a valid code or bit mask: the encoder then sets ``SENSOR_INVALID`` in the
command) is written as -1; floats are copied as they are (NaN included:
it is what the controller computed). Stateless: the message is computed
when the loop evaluates the output.
"""

from __future__ import annotations

import math

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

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


class DiagnosticsEncoder(LeafSystem):
    """Inputs ``DIAGNOSTIC_INPUTS`` (vector ports of the controller's
    diagnostic outputs, same names and sizes) and ``lcm_command``
    (abstract ``exo_command`` of the tick); abstract output
    ``lcm_diagnostics`` (``exo_diagnostics``; module doc)."""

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


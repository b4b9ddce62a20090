"""RobotCommandGate: the robot side's own checks on every ``exo_command``.

LCM is unauthenticated, so the robot-side bridge (the X2's, or
:mod:`exo_drake.hardware.sim_robot`) trusts neither the controller's enable
nor its limits. Zero torque on: the **dead-man** released (``DEAD_MAN``);
``enable`` false (``COMMAND_DISABLED``); a new message that is malformed or
does not answer a recent status of this robot (``0 <= last_sent_sequence -
status_sequence <= max_status_lag``; ``COMMAND_INVALID``); no accepted
command for ``timeout`` (``COMMAND_STALE``). Each torque is clipped to
±``params.limits.torque_max`` (``CLIPPED``). Robot-side limits
(``limits=True``, CORC's ``X2Robot::safetyCheck``): a latched **shutdown**
on joint speed >= 4.5 rad/s, a command >= 100 Nm or the **e-stop**, cleared
by re-enabling; no torque pushing a joint further beyond its range.
``joint_position``, ``joint_velocity``, ``dead_man``, ``e_stop`` are
optional inputs. The command is latched at ``t_k + latch_offset``, before
the plant's next step (:mod:`exo_drake.runs.lockstep`). In full:
docs/architecture.md, "Plausibility and robot-side limits".
"""

from __future__ import annotations

import dataclasses as dc
import enum
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from exo_drake.hardware.lcmtypes import exo_command
from exo_drake.hardware.robot_status import dead_man_pressed, status_tick
from exo_drake.hardware.serializer import UndecodableMessage, message_key
from exo_drake.config.params import ExoParams, ParamError

NUM_JOINTS = 4
_INT32 = 2 ** 32


class RobotFault(enum.IntFlag):
    """Bits of the robot-side bridge's ``fault`` output (robot side only,
    not in any message; the controller's bits are
    :class:`exo_drake.ports.Fault`)."""

    NONE = 0
    COMMAND_STALE = 1      # no command accepted within the timeout (or yet)
    COMMAND_INVALID = 2    # the latest new command message was rejected
    DEAD_MAN = 4           # the robot's own dead-man switch is released
    COMMAND_DISABLED = 8   # the latest accepted command has enable = false
    CLIPPED = 16           # a torque was clipped to +-torque_max
    E_STOP = 32            # latched: the e-stop was pressed
    OVERSPEED = 64         # latched: a joint reached the speed shutdown
    OVERTORQUE = 128       # latched: a command reached the drive torque shutdown
    POSITION_LIMIT = 256   # torque pushing a joint beyond its range removed


_SHUTDOWN = RobotFault.E_STOP | RobotFault.OVERSPEED | RobotFault.OVERTORQUE
_BLOCKING = (RobotFault.COMMAND_STALE | RobotFault.COMMAND_INVALID
             | RobotFault.DEAD_MAN | RobotFault.COMMAND_DISABLED | _SHUTDOWN)


@dc.dataclass(frozen=True)
class GateState:
    """What the gate remembers between ticks (never mutated in place)."""

    torque: np.ndarray                 # latched output [Nm]
    command: np.ndarray                # last accepted torques (unclipped)
    command_enable: bool = False
    status_sequence: int = -1          # answered by the last accepted command
    t_last: float = -math.inf          # context time of the last acceptance
    last_key: object = None
    last_invalid: bool = False
    fault: int = int(RobotFault.COMMAND_STALE)
    num_accepted: int = 0
    num_rejected: int = 0
    last_error: str = ""
    shutdown: int = 0                  # latched RobotFault shutdown bits
    rearm: bool = False                # dead-man released since the trip
    num_shutdowns: int = 0

    def __copy__(self) -> "GateState":
        return self

    def __deepcopy__(self, memo) -> "GateState":
        return self


class RobotCommandGate(LeafSystem):
    """Input ``lcm_command`` (abstract, the message the robot loop fixes:
    the newest received ``exo_command``, or an ``UndecodableMessage``),
    ``dead_man`` (1, optional), ``e_stop`` (1, optional),
    ``joint_position`` and ``joint_velocity`` (4 each, optional: the
    measured joint state). Outputs ``motor_torque`` (4, to the drives),
    ``fault`` (1, :class:`RobotFault` bits), ``enabled`` (1: torque is
    being applied), ``shut_down`` (1: a shutdown is latched).
    ``limits=False`` turns the robot-side limits off (module doc)."""

    def __init__(self, params: ExoParams, *, timeout: float | None = None,
                 max_status_lag: int | None = None,
                 latch_offset: float | None = None,
                 limits: bool = True) -> None:
        super().__init__()
        period = float(params.control_period)
        if timeout is None:
            timeout = 3.0 * period
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout)
                and period <= timeout <= 10.0):
            raise ParamError(
                f"timeout: must be in [control_period={period:g}, 10] s, "
                f"got {timeout}")
        if max_status_lag is None:
            max_status_lag = max(1, int(round(timeout / period)))
        if not (isinstance(max_status_lag, int) and 0 <= max_status_lag < 2 ** 20):
            raise ParamError(f"max_status_lag: must be an integer in [0, 2^20) "
                             f"status periods, got {max_status_lag!r}")
        if latch_offset is None:
            latch_offset = 0.02 * period
        if not (isinstance(latch_offset, (int, float))
                and 0.0 <= latch_offset < period):
            raise ParamError(f"latch_offset: must be in [0, control_period="
                             f"{period:g}) s, got {latch_offset}")
        tmax = float(params.limits.torque_max)
        if not (math.isfinite(tmax) and tmax > 0):
            raise ParamError(f"limits.torque_max: must be > 0, got {tmax}")
        self._period = period
        self._timeout = float(timeout)
        self._max_lag = int(max_status_lag)
        self._latch_offset = float(latch_offset)
        self._tmax = tmax
        self._limits = bool(limits)
        pl, lim = params.plausibility, params.limits
        self._speed_max = float(pl.joint_speed_shutdown)
        self._drive_torque_max = float(pl.drive_torque_shutdown)
        hip = (math.radians(lim.hip_min_deg), math.radians(lim.hip_max_deg))
        knee = (math.radians(lim.knee_min_deg), math.radians(lim.knee_max_deg))
        self._q_min = np.array([hip[0], knee[0], hip[0], knee[0]])
        self._q_max = np.array([hip[1], knee[1], hip[1], knee[1]])

        self.DeclareAbstractInputPort("lcm_command",
                                      AbstractValue.Make(exo_command()))
        self._dead_man = self.DeclareVectorInputPort("dead_man", BasicVector(1))
        self._e_stop = self.DeclareVectorInputPort("e_stop", BasicVector(1))
        self._q_in = self.DeclareVectorInputPort("joint_position",
                                                 BasicVector(NUM_JOINTS))
        self._v_in = self.DeclareVectorInputPort("joint_velocity",
                                                 BasicVector(NUM_JOINTS))
        zeros = np.zeros(NUM_JOINTS)
        zeros.setflags(write=False)
        self._i_state = self.DeclareAbstractState(AbstractValue.Make(GateState(
            torque=zeros, command=zeros,
            last_key=message_key(exo_command(), exo_command))))
        ticket = {self.all_state_ticket()}
        self.DeclareVectorOutputPort(
            "motor_torque", BasicVector(NUM_JOINTS),
            lambda c, o: o.SetFromVector(self.gate_state(c).torque), ticket)
        self.DeclareVectorOutputPort(
            "fault", BasicVector(1),
            lambda c, o: o.SetAtIndex(0, float(self.gate_state(c).fault)),
            ticket)
        self.DeclareVectorOutputPort(
            "enabled", BasicVector(1),
            lambda c, o: o.SetAtIndex(0, float(
                not (self.gate_state(c).fault & _BLOCKING))), ticket)
        self.DeclareVectorOutputPort(
            "shut_down", BasicVector(1),
            lambda c, o: o.SetAtIndex(0, float(
                self.gate_state(c).shutdown != 0)), ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, self._latch_offset,
                                                    self._update)

    # -- accessors ---------------------------------------------------------
    @property
    def timeout(self) -> float:
        return self._timeout

    @property
    def latch_offset(self) -> float:
        return self._latch_offset

    @property
    def max_status_lag(self) -> int:
        return self._max_lag

    @property
    def limits(self) -> bool:
        return self._limits

    def gate_state(self, context) -> GateState:
        """The gate's state (counts, last error) for logs and tests."""
        return context.get_abstract_state(self._i_state).get_value()

    # -- validation --------------------------------------------------------
    def validate(self, msg, last_sent: int):
        """(torques, enable, status_sequence, error); error None = accept."""
        if isinstance(msg, UndecodableMessage):
            return None, None, None, f"undecodable ({msg.error})"
        if not isinstance(msg, exo_command):
            return None, None, None, f"not an exo_command: {type(msg).__name__}"
        try:
            n = int(msg.num_joints)
            tau = np.asarray(msg.motor_torque, dtype=float)
            enable = bool(msg.enable)
            seq = msg.status_sequence
        except (TypeError, ValueError, AttributeError) as e:
            return None, None, None, f"unreadable field ({e})"
        if n != NUM_JOINTS or tau.shape != (NUM_JOINTS,):
            return None, None, None, (f"num_joints={n}, motor_torque shape "
                                      f"{tau.shape}, expected 4")
        if not np.all(np.isfinite(tau)):
            return None, None, None, "NaN or inf torque"
        if not isinstance(seq, (int, np.integer)):
            return None, None, None, "status_sequence is not an integer"
        if enable:
            lag = (last_sent - int(seq)) % _INT32
            if lag > self._max_lag:
                return None, None, None, (
                    f"status_sequence {seq} does not answer a recent status "
                    f"(last sent {last_sent}, allowed lag {self._max_lag})")
        tau = tau.copy()
        tau.setflags(write=False)
        return tau, enable, int(seq), None

    # -- update ------------------------------------------------------------
    def _update(self, context, state) -> None:
        s: GateState = self.gate_state(context)
        t = context.get_time()
        msg = self.get_input_port(0).Eval(context)
        key = message_key(msg, exo_command)
        changes = {}
        if key != s.last_key:
            changes["last_key"] = key
            last_sent = status_tick(t, self._period)
            tau, enable, seq, error = self.validate(msg, last_sent)
            if error is None:
                changes.update(command=tau, command_enable=enable,
                               status_sequence=seq, t_last=t,
                               last_invalid=False,
                               num_accepted=s.num_accepted + 1)
            else:
                changes.update(last_invalid=True, last_error=error,
                               num_rejected=s.num_rejected + 1)
        s = dc.replace(s, **changes)
        pressed = dead_man_pressed(self._dead_man, context)
        fault = RobotFault.NONE
        if (t - s.t_last) >= self._timeout - 1e-9 * self._period:
            fault |= RobotFault.COMMAND_STALE
        if s.last_invalid:
            fault |= RobotFault.COMMAND_INVALID
        if not pressed:
            fault |= RobotFault.DEAD_MAN
        if s.num_accepted > 0 and not s.command_enable:
            fault |= RobotFault.COMMAND_DISABLED
        if self._limits:
            s = self._shutdown(context, s, pressed)
            fault |= s.shutdown
        torque = np.zeros(NUM_JOINTS)
        if not (fault & _BLOCKING):
            torque = np.clip(s.command, -self._tmax, self._tmax)
            if np.any(np.abs(s.command) > self._tmax):
                fault |= RobotFault.CLIPPED
            if self._limits and self._q_in.HasValue(context):
                q = np.asarray(self._q_in.Eval(context))
                out = ((q > self._q_max) & (torque > 0)) | (
                    (q < self._q_min) & (torque < 0))
                if out.any():
                    torque = np.where(out, 0.0, torque)
                    fault |= RobotFault.POSITION_LIMIT
        torque.setflags(write=False)
        state.get_mutable_abstract_state(self._i_state).set_value(
            dc.replace(s, torque=torque, fault=int(fault)))

    def _shutdown(self, context, s: GateState, pressed: bool) -> GateState:
        """The latched shutdown bits after this tick (module doc)."""
        trip = RobotFault.NONE
        e_stop = (self._e_stop.HasValue(context)
                  and not float(self._e_stop.Eval(context)[0]) < 0.5)
        if e_stop:
            trip |= RobotFault.E_STOP
        fast = (self._v_in.HasValue(context) and not np.all(
            np.abs(self._v_in.Eval(context)) < self._speed_max))
        if fast:
            trip |= RobotFault.OVERSPEED
        if (s.command_enable and s.num_accepted > 0
                and not np.all(np.abs(s.command) < self._drive_torque_max)):
            trip |= RobotFault.OVERTORQUE
        if trip and not s.shutdown:
            return dc.replace(s, shutdown=int(trip), rearm=False,
                              num_shutdowns=s.num_shutdowns + 1)
        if s.shutdown:
            if not pressed:
                return dc.replace(s, shutdown=s.shutdown | int(trip),
                                  rearm=True)
            if s.rearm and not (e_stop or fast):
                return dc.replace(s, shutdown=0, rearm=False)
            # pressed while a cause persists: another release is needed
            return dc.replace(s, shutdown=s.shutdown | int(trip), rearm=False)
        return s

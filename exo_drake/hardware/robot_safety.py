"""RobotCommandGate: the robot side's own checks on every ``exo_command``.

The robot-side bridge (the X2's, or :mod:`exo_drake.hardware.sim_robot`)
trusts neither the controller's enable nor its limits. Only the
controller's commands (``docs/security.md``): each message of the
``lcm_command`` inbox is accepted only with a verifying HMAC tag, this
robot's session, the followed controller session, a newer sequence and,
when enabled, an answer to a recent status (``0 <= last_sent_sequence -
status_sequence <= max_status_lag``); the newest accepted command wins, a
rejected one is counted (``COMMAND_INVALID``) and never displaces it; no
key: nothing accepted (``NO_KEY``; ``--insecure`` says so every tick). Zero
torque on: the **dead-man** released (``DEAD_MAN``); ``enable`` false
(``COMMAND_DISABLED``); no accepted command for ``timeout``
(``COMMAND_STALE``). Each torque is clipped to ±``params.limits.torque_max``
(``CLIPPED``). Robot-side limits (``limits=True``, CORC's
``X2Robot::safetyCheck``): a latched **shutdown** on joint speed >= 4.5
rad/s, a command >= 100 Nm or the **e-stop**, cleared by re-enabling; no
torque pushing a joint further beyond its range. ``joint_position``,
``joint_velocity``, ``dead_man``, ``e_stop`` are optional inputs. The
command is latched at ``t_k + latch_offset``, before the plant's next step
(:mod:`exo_drake.runs.lockstep`). In full: docs/architecture.md,
"Plausibility and robot-side limits".
"""

from __future__ import annotations

import dataclasses as dc
import enum
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.hardware.auth import MessageAuth, new_session
from exo_drake.hardware.link import CommandInbox, Reject, read_command
from exo_drake.hardware.robot_status import dead_man_pressed, status_tick
from exo_drake.config.params import ExoParams, ParamError

NUM_JOINTS = 4
_INT32 = 2 ** 32


class RobotFault(enum.IntFlag):
    """Bits of the robot-side bridge's ``fault`` output (robot side only,
    not in any message; the controller's bits are
    :class:`exo_drake.ports.Fault`)."""

    NONE = 0
    COMMAND_STALE = 1      # no command accepted within the timeout (or yet)
    COMMAND_INVALID = 2    # a received message was rejected at this tick
    #                        (counted; the accepted command stays)
    DEAD_MAN = 4           # the robot's own dead-man switch is released
    COMMAND_DISABLED = 8   # the latest accepted command has enable = false
    CLIPPED = 16           # a torque was clipped to +-torque_max
    E_STOP = 32            # latched: the e-stop was pressed
    OVERSPEED = 64         # latched: a joint reached the speed shutdown
    OVERTORQUE = 128       # latched: a command reached the drive torque shutdown
    POSITION_LIMIT = 256   # torque pushing a joint beyond its range removed
    NO_KEY = 512           # no key and not --insecure: no command accepted
    INSECURE = 1024        # --insecure: commands are not authenticated


_SHUTDOWN = RobotFault.E_STOP | RobotFault.OVERSPEED | RobotFault.OVERTORQUE
_BLOCKING = (RobotFault.COMMAND_STALE | RobotFault.NO_KEY
             | RobotFault.DEAD_MAN | RobotFault.COMMAND_DISABLED | _SHUTDOWN)


@dc.dataclass(frozen=True)
class GateState:
    """What the gate remembers between ticks (never mutated in place)."""

    torque: np.ndarray                 # latched output [Nm]
    command: np.ndarray                # last accepted torques (unclipped)
    command_enable: bool = False
    status_sequence: int = -1          # answered by the last accepted command
    t_last: float = -math.inf          # context time of the last acceptance
    controller_session: int | None = None  # of the last accepted command
    command_sequence: int = 0          # sequence of the last accepted command
    last_batch: int = 0                # CommandInbox.batch read last
    last_invalid: bool = False         # a message was rejected this tick
    fault: int = int(RobotFault.COMMAND_STALE)
    num_accepted: int = 0
    num_rejected: int = 0
    rejected: dict = dc.field(default_factory=dict)  # Reject value -> count
    controller_sessions: int = 0       # controller sessions followed
    last_error: str = ""
    shutdown: int = 0                  # latched RobotFault shutdown bits
    rearm: bool = False                # dead-man released since the trip
    num_shutdowns: int = 0

    def __copy__(self) -> "GateState":
        return self

    def __deepcopy__(self, memo) -> "GateState":
        return self


class RobotCommandGate(ExoLeafSystem):
    """The robot side's command gate (module docstring).

    .. pydrake_system::

        name: RobotCommandGate
        input_ports:
        - lcm_command
        - dead_man (optional)
        - e_stop (optional)
        - joint_position (optional)
        - joint_velocity (optional)
        output_ports:
        - motor_torque
        - fault
        - enabled
        - shut_down

    Input ``lcm_command`` (abstract, a
    :class:`~exo_drake.hardware.link.CommandInbox` the robot loop fixes:
    the raw messages received since the last latch), ``dead_man`` (1,
    optional), ``e_stop`` (1, optional), ``joint_position`` and
    ``joint_velocity`` (4 each, optional: the measured joint state).
    Outputs ``motor_torque`` (4, to the drives), ``fault`` (1,
    :class:`RobotFault` bits), ``enabled`` (1: torque is being applied),
    ``shut_down`` (1: a shutdown is latched).

    ``auth``: the deployment's key (:class:`~exo_drake.hardware.auth.
    MessageAuth`), ``MessageAuth.insecure()`` for none, ``None`` = no key
    given: the gate never enables. ``robot_session``: this robot's session
    (random if not given; the status publisher must put it in every
    status). ``limits=False`` turns the robot-side limits off (module
    doc)."""

    def __init__(self, params: ExoParams, *, auth: MessageAuth | None = None,
                 robot_session: int | None = None,
                 timeout: float | None = None,
                 max_status_lag: int | None = None,
                 latch_offset: float | None = None,
                 limits: bool = True) -> None:
        super().__init__()
        if auth is not None and not isinstance(auth, MessageAuth):
            raise ParamError("auth: must be a MessageAuth (a key file, or "
                             "MessageAuth.insecure()) or None")
        if robot_session is None:
            robot_session = new_session()
        if not (isinstance(robot_session, int)
                and 0 < robot_session < 2 ** 63):
            raise ParamError(f"robot_session: must be an integer in "
                             f"(0, 2^63), got {robot_session!r}")
        self._auth = auth
        self._robot_session = int(robot_session)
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
                                      AbstractValue.Make(CommandInbox()))
        self._dead_man = self.DeclareVectorInputPort("dead_man", BasicVector(1))
        self._e_stop = self.DeclareVectorInputPort("e_stop", BasicVector(1))
        self._q_in = self.DeclareVectorInputPort("joint_position",
                                                 BasicVector(NUM_JOINTS))
        self._v_in = self.DeclareVectorInputPort("joint_velocity",
                                                 BasicVector(NUM_JOINTS))
        zeros = np.zeros(NUM_JOINTS)
        zeros.setflags(write=False)
        self._i_state = self.DeclareAbstractState(AbstractValue.Make(GateState(
            torque=zeros, command=zeros)))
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

    @property
    def auth(self) -> MessageAuth | None:
        return self._auth

    @property
    def robot_session(self) -> int:
        return self._robot_session

    def gate_state(self, context) -> GateState:
        """The gate's state (counts, last error) for logs and tests."""
        return context.get_abstract_state(self._i_state).get_value()

    # -- the messages of one inbox ------------------------------------------
    def _check(self, data: bytes, t: float, last_sent: int, s: GateState):
        """(changes accepting ``data``, None) or (None, (Reject, detail)):
        :func:`~exo_drake.hardware.link.read_command`, then the checks
        against what the gate follows (module doc)."""
        msg, tau, reject = read_command(data, auth=self._auth,
                                        robot_session=self._robot_session)
        if reject is not None:
            return None, reject
        session, seq = int(msg.session), int(msg.sequence)
        fresh = (t - s.t_last) < self._timeout - 1e-9 * self._period
        if s.controller_session is not None and session != s.controller_session:
            if fresh:
                return None, (Reject.OTHER_CONTROLLER,
                              f"session {session}, following "
                              f"{s.controller_session}")
        elif s.controller_session is not None and seq <= s.command_sequence:
            return None, (Reject.NOT_NEWER, f"sequence {seq}, last accepted "
                                            f"{s.command_sequence}")
        if msg.enable:
            lag = (last_sent - int(msg.status_sequence)) % _INT32
            if lag > self._max_lag:
                return None, (Reject.NOT_RECENT,
                              f"status_sequence {msg.status_sequence} does "
                              f"not answer a recent status (last sent "
                              f"{last_sent}, allowed lag {self._max_lag})")
        return dict(command=tau, command_enable=bool(msg.enable),
                    status_sequence=int(msg.status_sequence), t_last=t,
                    controller_session=session, command_sequence=seq,
                    num_accepted=s.num_accepted + 1,
                    controller_sessions=s.controller_sessions + int(
                        session != s.controller_session)), None

    def _read_inbox(self, inbox, t: float, s: GateState) -> GateState:
        """The state after the messages of a new inbox (in order)."""
        if not isinstance(inbox, CommandInbox):
            return dc.replace(s, last_invalid=True,
                              num_rejected=s.num_rejected + 1,
                              last_error=f"input is a {type(inbox).__name__}, "
                                         "not a CommandInbox")
        if inbox.batch == s.last_batch:
            return dc.replace(s, last_invalid=False)
        last_sent = status_tick(t, self._period)
        rejected = dict(s.rejected)
        n_rejected, error = 0, s.last_error
        for data in inbox.messages:
            changes, reject = self._check(bytes(data), t, last_sent, s)
            if reject is None:
                s = dc.replace(s, **changes)
                continue
            kind, detail = reject
            rejected[kind.value] = rejected.get(kind.value, 0) + 1
            n_rejected += 1
            error = f"{kind.value}: {detail}"
        return dc.replace(s, last_batch=inbox.batch,
                          last_invalid=n_rejected > 0, rejected=rejected,
                          num_rejected=s.num_rejected + n_rejected,
                          last_error=error)

    # -- update ------------------------------------------------------------
    def _update(self, context, state) -> None:
        s: GateState = self.gate_state(context)
        t = context.get_time()
        s = self._read_inbox(self.get_input_port(0).Eval(context), t, s)
        pressed = dead_man_pressed(self._dead_man, context)
        fault = RobotFault.NONE
        if self._auth is None:
            fault |= RobotFault.NO_KEY
        elif not self._auth.secure:
            fault |= RobotFault.INSECURE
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

"""Which received messages each side acts on: the link's protocol.

Both ends of the LCM link check every received message before it can
change anything (the threat model is ``docs/security.md``; the tag is
:mod:`~exo_drake.hardware.auth`'s HMAC):

**Robot side** (:class:`~exo_drake.hardware.robot_safety.RobotCommandGate`,
which the simulated exo and the X2 bridge share). The loop hands the gate
every message received on the command channel since its last latch, raw,
in arrival order, as a :class:`CommandInbox`; for each one the gate asks
:func:`read_command` (stateless: the tag verifies, it decodes as an
``exo_command`` with 4 finite torques, and it names this robot's session,
``robot_session``), then checks its own state: the controller session it
follows (another one only after that one fell silent for the watchdog
timeout), a ``sequence`` newer than the last accepted command's, and, if
enabled, a ``status_sequence`` this robot sent recently. The newest command
passing every check is applied; the others are counted by :class:`Reject`
reason and never displace it. :func:`answers_status` is the same check for
a loop waiting for the answer to its status ``k`` (a forged answer never
ends the wait).

**Controller side** (:class:`ControllerLink`, used by the LCM-driven loop
:mod:`~exo_drake.hardware.driven_loop`): a status is acted on only if its
tag verifies, it decodes, and it comes from the robot session the
controller follows (the first one seen; another only after that one fell
silent for ``silence`` s of the loop's clock, as after a restart of the
robot side). Within a session the loop answers only statuses that continue
the stream (:mod:`~exo_drake.hardware.stream`). Commands leave through
:meth:`ControllerLink.sign_command`: the controller's ``session``, a
``sequence`` +1 per command, the ``robot_session`` of the status answered,
and the tag.

Sessions are random per start (:func:`~exo_drake.hardware.auth.
new_session`), so a message recorded in another run never fits. Session 0
is a message from a sender without sessions (a hand-made message): it is
followed like any other, but the controller side's replay rule within a
session (the loop's) does not apply to it.
"""

from __future__ import annotations

import collections
import copy
import dataclasses as dc
import enum
import math

import numpy as np

from exo_drake.hardware.auth import MessageAuth, new_session
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.robot_status import wrap_int32
from exo_drake.hardware.serializer import UndecodableMessage, decode_message

NUM_JOINTS = 4
MAX_MESSAGE_BYTES = 4096   # an exo message is under 250 bytes


class Reject(str, enum.Enum):
    """Why a received message was not acted on (the counters' keys)."""

    NO_KEY = "no key"                 # the robot side has no key (and is
    #                                   not --insecure): nothing is accepted
    OVERSIZED = "oversized"
    UNTAGGED = "untagged"             # zero or missing tag
    BAD_TAG = "bad tag"               # forged, altered, or another key
    UNDECODABLE = "undecodable"
    MALFORMED = "malformed"           # num_joints, sizes, NaN/inf
    OTHER_ROBOT = "other robot session"
    OTHER_CONTROLLER = "other controller session"
    NOT_NEWER = "not newer"           # replayed or out of order
    NOT_RECENT = "not a recent status"


@dc.dataclass(frozen=True)
class CommandInbox:
    """The gate's ``lcm_command`` input: every message received on the
    command channel since the last latch (raw bytes, arrival order).
    ``batch`` grows by one each time the loop fixes a new inbox; the gate
    reads an inbox once."""

    batch: int = 0
    messages: tuple = ()


def command_torques(msg) -> tuple[np.ndarray | None, str | None]:
    """(read-only torques, None) of a well-formed ``exo_command``, else
    (None, what is wrong)."""
    try:
        n = int(msg.num_joints)
        tau = np.asarray(msg.motor_torque, dtype=float)
        bool(msg.enable)
        ints = (msg.status_sequence, msg.session, msg.sequence,
                msg.robot_session)
    except (TypeError, ValueError, AttributeError) as e:
        return None, f"unreadable field ({e})"
    if n != NUM_JOINTS or tau.shape != (NUM_JOINTS,):
        return None, (f"num_joints={n}, motor_torque shape {tau.shape}, "
                      "expected 4")
    if not np.all(np.isfinite(tau)):
        return None, "NaN or inf torque"
    if not all(isinstance(v, (int, np.integer)) for v in ints):
        return None, "a sequence or session field is not an integer"
    tau = tau.copy()
    tau.setflags(write=False)
    return tau, None


def read_command(data: bytes, *, auth: MessageAuth | None,
                 robot_session: int):
    """(command, torques, None) of an acceptable message, else (None, None,
    (:class:`Reject`, detail)): the stateless checks of the module doc, the
    tag first (so a flood of forgeries costs one HMAC each)."""
    if auth is None:
        return None, None, (Reject.NO_KEY, "no key file and not --insecure")
    if len(data) > MAX_MESSAGE_BYTES:
        return None, None, (Reject.OVERSIZED, f"{len(data)} bytes")
    why = auth.verify(data)
    if why is not None:
        kind = Reject.UNTAGGED if why == "untagged" else Reject.BAD_TAG
        return None, None, (kind, why)
    msg = decode_message(data, exo_command)
    if isinstance(msg, UndecodableMessage):
        return None, None, (Reject.UNDECODABLE, msg.error)
    tau, error = command_torques(msg)
    if error is not None:
        return None, None, (Reject.MALFORMED, error)
    if int(msg.robot_session) != int(robot_session):
        return None, None, (Reject.OTHER_ROBOT,
                            f"robot_session {msg.robot_session}, this "
                            f"robot's is {robot_session}")
    return msg, tau, None


def answers_status(data: bytes, k: int, *, auth: MessageAuth | None,
                   robot_session: int) -> bool:
    """Whether ``data`` is an acceptable command (:func:`read_command`)
    naming status ``k`` (the robot's tick index, wrapped to int32)."""
    msg, _, reject = read_command(data, auth=auth,
                                  robot_session=robot_session)
    return reject is None and msg.status_sequence == wrap_int32(k)


class ControllerLink:
    """The controller's end of the link (module doc).

    ``auth``: the key (or ``MessageAuth.insecure()``); ``silence``: how
    long [s of the loop's clock] the followed robot session must have been
    silent before another one is followed."""

    def __init__(self, auth: MessageAuth, *, silence: float,
                 session: int | None = None) -> None:
        if not isinstance(auth, MessageAuth):
            raise TypeError("auth: a MessageAuth (a key, or "
                            "MessageAuth.insecure() for no key)")
        if not (isinstance(silence, (int, float)) and math.isfinite(silence)
                and silence > 0):
            raise ValueError(f"silence: must be > 0 s, got {silence!r}")
        self.auth = auth
        self.session = new_session() if session is None else int(session)
        self._silence = float(silence)
        self.robot_session: int | None = None   # the session followed
        self._t_robot = -math.inf    # loop clock of its last status
        self.sequence = 0            # of the last command signed
        self.accepted = 0
        self.robot_sessions = 0      # sessions followed so far
        self.rejected: collections.Counter = collections.Counter()
        self.last_error = ""

    def _reject(self, kind: Reject, detail: str) -> None:
        self.rejected[kind.value] += 1
        self.last_error = f"{kind.value}: {detail}"

    def accept_status(self, data: bytes, now: float):
        """The decoded ``exo_status`` if the controller acts on it, else
        ``None`` (counted in :attr:`rejected`)."""
        if len(data) > MAX_MESSAGE_BYTES:
            self._reject(Reject.OVERSIZED, f"{len(data)} bytes")
            return None
        why = self.auth.verify(data)
        if why is not None:
            self._reject(Reject.UNTAGGED if why == "untagged"
                         else Reject.BAD_TAG, why)
            return None
        msg = decode_message(data, exo_status)
        if isinstance(msg, UndecodableMessage):
            self._reject(Reject.UNDECODABLE, msg.error)
            return None
        session = msg.session
        if not isinstance(session, int):
            self._reject(Reject.UNDECODABLE, "session is not an integer")
            return None
        if session != self.robot_session:
            if (self.robot_session is not None
                    and now - self._t_robot < self._silence):
                self._reject(Reject.OTHER_ROBOT,
                             f"session {session}, following "
                             f"{self.robot_session}")
                return None
            self.robot_session = session
            self.robot_sessions += 1
        self._t_robot = now
        self.accepted += 1
        return msg

    def sign_command(self, command: exo_command) -> bytes:
        """The bytes to publish for ``command`` (a copy gets this
        controller's session, the next sequence, the followed robot
        session and the tag; ``command`` itself is not changed)."""
        msg = copy.copy(command)
        self.sequence += 1
        msg.session = self.session
        msg.sequence = self.sequence
        msg.robot_session = (self.robot_session
                             if self.robot_session is not None else 0)
        return self.auth.sign_message(msg)

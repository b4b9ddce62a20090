"""An LCM serializer that never raises on a malformed message.

pydrake's ``PySerializer`` (what ``LcmSubscriberSystem.Make(...,
use_cpp_serializer=False)`` uses) calls ``lcm_type.decode`` inside the
subscriber's update event, so one message with a wrong fingerprint, a
truncated buffer or a negative array length raises ``ValueError`` /
``struct.error`` out of ``Simulator.AdvanceTo`` and stops the controller.
:class:`SafeSerializer` stores an :class:`UndecodableMessage` instead, which
the :class:`~exo_drake.hardware.decoder.StatusDecoder` reports as
``Fault.STATUS_INVALID`` (zero torque, outputs held).
"""

from __future__ import annotations

import dataclasses as dc

from pydrake.common.value import AbstractValue
from pydrake.systems.lcm import LcmSubscriberSystem, PySerializer


@dc.dataclass(frozen=True)
class UndecodableMessage:
    """Stand-in for a message whose bytes did not decode."""

    type_name: str
    num_bytes: int
    error: str


class SafeSerializer(PySerializer):
    """``PySerializer`` whose ``Deserialize`` turns decode errors into an
    :class:`UndecodableMessage` value (serialisation is unchanged)."""

    def Deserialize(self, buffer, abstract_value: AbstractValue) -> None:
        try:
            message = self._lcm_type.decode(buffer)
        except Exception as e:  # ValueError (fingerprint), struct.error, ...
            message = UndecodableMessage(self._lcm_type.__name__,
                                         len(buffer), f"{type(e).__name__}: {e}")
        abstract_value.set_value(message)


def make_safe_subscriber(channel: str, lcm_type, lcm) -> LcmSubscriberSystem:
    """``LcmSubscriberSystem`` for a Python lcm-gen type using
    :class:`SafeSerializer`; ``lcm`` is a DrakeLcmInterface or an
    LcmInterfaceSystem."""
    return LcmSubscriberSystem(channel, SafeSerializer(lcm_type), lcm)


def message_key(msg, lcm_type) -> object:
    """Byte-exact identity of a received message (NaN-safe), so that "same
    key" means "no news": its encoding when it is an ``lcm_type``, its
    contents if that object cannot encode itself, else its repr."""
    if isinstance(msg, lcm_type):
        try:
            return msg.encode()
        except Exception:  # inconsistent hand-made object: compare contents
            return repr(tuple(getattr(msg, s, None) for s in msg.__slots__))
    return repr(msg)

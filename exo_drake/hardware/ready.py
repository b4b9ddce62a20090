"""The ready handshake of the two sides of the LCM loop (``EXO_READY``,
``exo_ready``).

The controller warms up on a copy of its Diagram (:func:`warm_up`: `exo-drake
hardware` runs 20 ticks, the robot side one),
prints ``ready`` and publishes ``exo_ready`` every ``HEARTBEAT_S`` until the
first status (:class:`Heartbeat`); the robot warms up likewise, announces
itself and waits for the controller (:func:`wait_for`, optionally bounded).
Started in either order, the first status meets a listening controller.
"""

from __future__ import annotations

import time
from typing import Callable

from pydrake.lcm import DrakeLcmInterface

from exo_drake.hardware.lcmtypes import exo_ready
from exo_drake.hardware.serializer import decode_message
from exo_drake.ports import READY_CHANNEL

ROLES = ("controller", "robot")
HEARTBEAT_S = 0.5


def ready_message(role: str, *, period: float, status_channel: str,
                  command_channel: str, utime: int = 0) -> exo_ready:
    """The ``exo_ready`` of ``role`` (one of ``ROLES``)."""
    if role not in ROLES:
        raise ValueError(f"role: one of {ROLES}, got {role!r}")
    m = exo_ready()
    m.utime = int(utime)
    m.role = role
    m.period_us = int(round(period * 1e6))
    m.status_channel = status_channel
    m.command_channel = command_channel
    return m


class ReadyBoard:
    """The ``exo_ready`` messages heard on ``lcm`` (the newest per role);
    undecodable messages on the channel are counted and ignored."""

    def __init__(self, lcm: DrakeLcmInterface, channel: str = READY_CHANNEL):
        self._lcm = lcm
        self.heard: dict[str, exo_ready] = {}
        self.undecodable = 0
        lcm.Subscribe(channel, self._receive)

    def _receive(self, data: bytes) -> None:
        m = decode_message(bytes(data), exo_ready)
        if isinstance(m, exo_ready) and m.role in ROLES:
            self.heard[m.role] = m
        else:
            self.undecodable += 1


def publish_ready(lcm: DrakeLcmInterface, message: exo_ready,
                  channel: str = READY_CHANNEL) -> None:
    lcm.Publish(channel, message.encode())


class Heartbeat:
    """Publishes ``message`` now and then every ``period_s`` while
    ``active()`` (the controller: until its first status); call
    :meth:`beat` often (the loop's idle hook)."""

    def __init__(self, lcm: DrakeLcmInterface, message: exo_ready, *,
                 active: Callable[[], bool], period_s: float = HEARTBEAT_S,
                 channel: str = READY_CHANNEL,
                 clock: Callable[[], float] = time.monotonic):
        self._lcm, self._m, self._active = lcm, message, active
        self._period, self._channel, self._clock = period_s, channel, clock
        self._t0 = clock()
        self._last: float | None = None
        self.sent = 0
        self.beat()

    def beat(self) -> None:
        now = self._clock()
        if not self._active():
            return
        if self._last is not None and now - self._last < self._period:
            return
        self._m.utime = int((now - self._t0) * 1e6)
        publish_ready(self._lcm, self._m, self._channel)
        self._last = now
        self.sent += 1


def wait_for(lcm: DrakeLcmInterface, board: ReadyBoard, role: str, *,
             timeout: float | None,
             say: Callable[[str], None] = lambda s: print(s, flush=True),
             waiting_text: str = "",
             idle: Callable[[], None] | None = None,
             clock: Callable[[], float] = time.monotonic) -> exo_ready | None:
    """Wait until ``board`` has heard ``role``'s ``exo_ready``; says
    ``waiting_text`` once if it has to wait; ``idle`` runs every 50 ms (a
    :class:`Heartbeat`'s ``beat``). ``timeout`` None: as long as it takes
    (Ctrl-C stops it); else at most that long, ``None`` if not heard (the
    caller warns)."""
    end = None if timeout is None else clock() + timeout
    said = False
    while role not in board.heard:
        if idle is not None:
            idle()
        if end is not None and clock() >= end:
            return None
        if not said and waiting_text:
            say(waiting_text)
            said = True
        lcm.HandleSubscriptions(50)
    return board.heard[role]


def warm_up(step: Callable[[], None]) -> float:
    """Run ``step`` (ticks of a throwaway copy of a side's Diagram) and
    return its wall time [s]: what the first real tick no longer costs."""
    t0 = time.perf_counter()
    step()
    return time.perf_counter() - t0

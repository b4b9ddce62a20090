"""The LCM bus the loops use: ``DrakeLcm`` in process, the ``lcm`` package
on a network.

The loops need ``Publish``, ``Subscribe``, ``HandleSubscriptions`` and every
message between two handle calls; on ``udpm://`` ``DrakeLcm`` keeps one per
subscription (queue capacity 1, tests/test_hardware_bus.py). :func:`open_bus`
gives ``DrakeLcm`` for ``memq://`` and :class:`LcmBus` (the ``lcm`` package,
a deep queue) for a network URL.
"""

from __future__ import annotations

from typing import Callable

import lcm as lcm_py
from pydrake.lcm import DrakeLcm

QUEUE_CAPACITY = 10_000   # messages per subscription (33 s at 300 Hz)


class LcmBus:
    """``Publish`` / ``Subscribe`` / ``HandleSubscriptions`` of
    ``DrakeLcmInterface`` over ``lcm.LCM(url)`` (module doc)."""

    def __init__(self, url: str, *, queue_capacity: int = QUEUE_CAPACITY
                 ) -> None:
        self._url = url
        self._lcm = lcm_py.LCM(url)
        self._capacity = int(queue_capacity)
        self._subscriptions = []

    def get_lcm_url(self) -> str:
        return self._url

    def Publish(self, channel: str, data: bytes) -> None:
        self._lcm.publish(channel, data)

    def Subscribe(self, channel: str, handler: Callable[[bytes], None]) -> None:
        sub = self._lcm.subscribe(channel, lambda _ch, data: handler(data))
        sub.set_queue_capacity(self._capacity)
        self._subscriptions.append(sub)

    def HandleSubscriptions(self, timeout_millis: int) -> int:
        """Dispatch every pending message, waiting up to ``timeout_millis``
        for the first; the number dispatched."""
        n = 0
        try:
            if self._lcm.handle_timeout(max(0, int(timeout_millis))) > 0:
                n = 1
                while self._lcm.handle_timeout(0) > 0:
                    n += 1
        except OSError:
            # the wait was interrupted by a signal (lcm returns -1 on
            # EINTR): Python raises KeyboardInterrupt for Ctrl-C right after
            pass
        return n


def open_bus(url: str):
    """``DrakeLcm(url)`` for ``memq://``, else :class:`LcmBus` (module
    doc)."""
    if url.startswith("memq://"):
        return DrakeLcm(url)
    return LcmBus(url)

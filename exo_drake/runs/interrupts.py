"""A run's stops: Ctrl-C, SIGTERM and the cluster's stop of a running
trial, all as KeyboardInterrupt, and how to tell one when a compiled
kernel wraps it."""

from __future__ import annotations

import signal


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a stop (KeyboardInterrupt: Ctrl-C, SIGTERM, the
    cluster's stop of a running trial) or wraps one: a KeyboardInterrupt
    that lands inside a Python callback of a compiled kernel comes back as
    ``SystemError(... returned a result with an exception set)`` caused by
    it."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


class SigtermAsInterrupt:
    """Within the block, SIGTERM raises KeyboardInterrupt (main thread only)."""

    def __enter__(self):
        self._old = None
        try:
            self._old = signal.signal(signal.SIGTERM, self._raise)
        except ValueError:  # not the main thread
            pass
        return self

    @staticmethod
    def _raise(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False

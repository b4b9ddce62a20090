"""The log of a walk, moved out of Drake's log sink as the walk runs.

A ``VectorLogSink`` keeps every sample in its context's ``VectorLog``, a
buffer it doubles as it fills (58 values per 3 ms tick: 10 MB at 65 s); a
log gathered from it at the end is a second copy while both exist, the
peak of a trial. :class:`LogDrain` moves the sink's rows after every chunk
of simulated time into one block allocated for the whole walk and clears
the sink, so the sink holds one chunk's rows and the log exists once: the
checkpoints and the final log are views of the block, which outlives the
simulator (docs/performance.md, "A trial without numba").

Columns logged one tick late (``late``: a fused controller's held
feedthrough, ``HELD_FEEDTHROUGH_PORT`` of :mod:`exo_drake.ports`, whose
value at t_k is the feedthrough of t_(k−1); a sensor sampler's at the
tick, which at the publish of t_k still holds the sample of t_(k−1)) are
moved one row up as they are drained, so every row holds the values of its
own tick; the last row's, not logged yet, are ``tail(t_last)``'s when the
rows are read."""

from __future__ import annotations

from typing import Callable

import numpy as np


class LogDrain:
    """The rows of ``sink``'s log in ``context`` (``width`` values each),
    in a block for ``rows`` samples (grown if a walk logs more); the
    columns ``late`` (a slice or indices) one tick late, their last row
    from ``tail``, in the order of ``late`` (module docstring)."""

    def __init__(self, sink, context, *, width: int, rows: int,
                 late: slice | np.ndarray | None = None,
                 tail: Callable[[float], np.ndarray] | None = None):
        if (late is None) != (tail is None):
            raise ValueError("LogDrain: late columns need their tail")
        self._log = sink.FindMutableLog(context)
        self._data = np.empty((max(int(rows), 1), int(width)))
        self._t = np.empty(self._data.shape[0])
        self._n = 0
        self._late, self._tail = late, tail

    def drain(self) -> int:
        """Move the sink's samples into the block and clear the sink;
        returns how many were moved."""
        k = self._log.num_samples()
        if k == 0:
            return 0
        end = self._n + k
        if end > self._data.shape[0]:
            grow = max(end, 2 * self._data.shape[0])
            self._data = np.concatenate(
                (self._data[:self._n], np.empty((grow - self._n,
                                                 self._data.shape[1]))))
            self._t = np.concatenate((self._t[:self._n],
                                      np.empty(grow - self._n)))
        new = self._log.data().T[:k]
        self._data[self._n:end] = new
        if self._late is not None:   # row j's late values belong to j − 1
            first = self._n - 1 if self._n > 0 else 0
            src = new[:, self._late] if self._n > 0 else new[1:, self._late]
            self._data[first:end - 1, self._late] = src
        self._t[self._n:end] = self._log.sample_times()[:k]
        self._n = end
        self._log.Clear()
        return k

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(the samples so far (n, width), their times (n)): views of the
        block (the last row's late columns set from ``tail``)."""
        data, t = self._data[:self._n], self._t[:self._n]
        if self._late is not None and self._n > 0:
            data[-1, self._late] = self._tail(float(t[-1]))
        return data, t


def held_tail(controller, *, live: list[str],
              held: str) -> Callable[[object, float], np.ndarray]:
    """A controller's held feedthrough in the row at ``t_last``, read from
    a root context: from the port ``held`` once the context's time is past
    that tick (its update has held them), else from the ports ``live``
    (the row's own feedthrough, concatenated)."""
    live_ports = port_reader(controller, live)
    held_port = port_reader(controller, [held])

    def read(root_context, t_last: float) -> np.ndarray:
        if root_context.get_time() > t_last:
            return held_port(root_context, t_last)
        return live_ports(root_context, t_last)
    return read


def late_tail(station, root_context,
              parts: list) -> Callable[[float], np.ndarray]:
    """:class:`LogDrain`'s ``tail`` of the late columns ``parts`` (readers
    ``(root context, t_last) -> values``, in column order): read on
    ``root_context``, or, while its time is the last row's tick and the
    station's sensors sample at the tick (the tick's sample not taken yet),
    on a clone holding that sample (``Station.take_sample``)."""
    def tail(t_last: float) -> np.ndarray:
        ctx = root_context
        if station.sensors_at_tick and root_context.get_time() <= t_last:
            ctx = root_context.Clone()
            station.take_sample(ctx)
        return np.concatenate([read(ctx, t_last) for read in parts])
    return tail


def port_reader(system, ports: list[str]) -> Callable[[object, float],
                                                       np.ndarray]:
    """The output ``ports`` of ``system`` (a subsystem of the root),
    concatenated, read from a root context."""
    out = [system.GetOutputPort(name) for name in ports]

    def read(root_context, t_last: float) -> np.ndarray:
        ctx = system.GetMyContextFromRoot(root_context)
        return np.concatenate([port.Eval(ctx) for port in out])
    return read

"""The log of a walk, moved out of Drake's log sink as the walk runs.

A ``VectorLogSink`` keeps every sample in its context's ``VectorLog``, a
buffer it doubles as it fills (58 values per 3 ms tick: 10 MB at 65 s); a
log gathered from it at the end is a second copy while both exist, the
peak of a trial. :class:`LogDrain` moves the sink's rows after every chunk
of simulated time into one block allocated for the whole walk and clears
the sink, so the sink holds one chunk's rows and the log exists once: the
checkpoints and the final log are views of the block, which outlives the
simulator (docs/performance.md, "A trial without numba")."""

from __future__ import annotations

import numpy as np


class LogDrain:
    """The rows of ``sink``'s log in ``context`` (``width`` values each),
    in a block for ``rows`` samples (grown if a walk logs more)."""

    def __init__(self, sink, context, *, width: int, rows: int):
        self._log = sink.FindMutableLog(context)
        self._data = np.empty((max(int(rows), 1), int(width)))
        self._t = np.empty(self._data.shape[0])
        self._n = 0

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
        self._data[self._n:end] = self._log.data().T[:k]
        self._t[self._n:end] = self._log.sample_times()[:k]
        self._n = end
        self._log.Clear()
        return k

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(the samples so far (n, width), their times (n)): views of the
        block."""
        data, t = self._data[:self._n], self._t[:self._n]
        return data, t

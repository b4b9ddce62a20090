"""Timing statistics of the LCM loops.

* :class:`AnswerStats` -- how the statuses of an LCM event log were
  answered: every status (by ``sequence``) against the commands whose
  ``status_sequence`` names it, and the status-to-command latency from the
  log's receive timestamps. The same function serves a log of
  ``lcm-logger`` (the bus as a third process saw it), the controller's own
  record (``exo-drake hardware --timing``: its receive and publish times)
  and the in-process recorder of the lockstep run (message clocks, latency
  0).
* :class:`TickTiming` -- wall-clock statistics of a tick loop (compute per
  tick, lateness against a schedule, overruns).
"""

from __future__ import annotations

import collections
import dataclasses as dc
import math
from typing import Iterable

import numpy as np

from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.lcm_log import LogEvent
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.serializer import decode_message


def _quantile(x: np.ndarray, p: float) -> float:
    return float(np.percentile(x, p)) if x.size else math.nan


def _jsonable(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in d.items()}


@dc.dataclass(frozen=True)
class AnswerStats:
    """Statuses and the commands answering them (module doc)."""

    statuses: int            # status messages (distinct sequences)
    commands: int            # command messages
    enabled_commands: int
    answered_once: int       # statuses named by exactly one enabled command
    answered_twice: int      # ... by two or more
    unanswered: int          # ... by none
    latency_median_us: float  # status -> first command naming it
    latency_p99_us: float
    latency_max_us: float
    late: int                # statuses answered later than one period
    undecodable: int         # messages on either channel that did not decode

    @staticmethod
    def from_events(events: Iterable[LogEvent], *, period: float,
                    status_channel: str = STATUS_CHANNEL,
                    command_channel: str = COMMAND_CHANNEL) -> "AnswerStats":
        counter = AnswerCounter(period=period, status_channel=status_channel,
                                command_channel=command_channel)
        for e in events:
            counter.add(e)
        return counter.stats()

    def as_dict(self) -> dict:
        return _jsonable(dc.asdict(self))

    def summary(self) -> str:
        return (f"{self.statuses} statuses: {self.answered_once} answered by "
                f"exactly one enabled command, {self.answered_twice} by two "
                f"or more, {self.unanswered} by none; status-to-command "
                f"latency median {self.latency_median_us:.0f} us, p99 "
                f"{self.latency_p99_us:.0f} us, max "
                f"{self.latency_max_us:.0f} us, {self.late} later than one "
                f"period")


class AnswerCounter:
    """:class:`AnswerStats` one event at a time (for a log read as a
    stream: it keeps one entry per status sequence, none per event)."""

    def __init__(self, *, period: float, status_channel: str = STATUS_CHANNEL,
                 command_channel: str = COMMAND_CHANNEL) -> None:
        self._period = period
        self._status, self._command = status_channel, command_channel
        self._received: dict[int, int] = {}   # sequence -> first timestamp
        self._answered: dict[int, int] = {}   # sequence -> first command ts
        self._enabled: collections.Counter = collections.Counter()
        self._commands = self._enabled_commands = self._undecodable = 0

    def add(self, e: LogEvent) -> None:
        if e.channel == self._status:
            m = decode_message(e.data, exo_status)
            if not isinstance(m, exo_status):
                self._undecodable += 1
                return
            self._received.setdefault(int(m.sequence), e.timestamp)
        elif e.channel == self._command:
            m = decode_message(e.data, exo_command)
            if not isinstance(m, exo_command):
                self._undecodable += 1
                return
            self._commands += 1
            seq = int(m.status_sequence)
            self._answered.setdefault(seq, e.timestamp)
            if m.enable:
                self._enabled_commands += 1
                self._enabled[seq] += 1

    def stats(self) -> AnswerStats:
        received, answered = self._received, self._answered
        lat = np.array([answered[s] - t for s, t in received.items()
                        if s in answered], dtype=float)
        counts = [self._enabled.get(s, 0) for s in received]
        return AnswerStats(
            statuses=len(received), commands=self._commands,
            enabled_commands=self._enabled_commands,
            answered_once=sum(c == 1 for c in counts),
            answered_twice=sum(c >= 2 for c in counts),
            unanswered=sum(c == 0 for c in counts),
            latency_median_us=_quantile(lat, 50),
            latency_p99_us=_quantile(lat, 99),
            latency_max_us=float(lat.max()) if lat.size else math.nan,
            late=int(np.count_nonzero(lat > self._period * 1e6)),
            undecodable=self._undecodable)


@dc.dataclass(frozen=True)
class TickTiming:
    """Wall-clock statistics of a tick loop (microseconds)."""

    ticks: int
    period_us: float
    wall_median_us: float        # wall time per tick (compute)
    wall_p99_us: float
    wall_max_us: float
    lateness_median_us: float    # start of a tick - its scheduled wall time
    lateness_p99_us: float       # (paced loops only, else NaN)
    lateness_max_us: float
    overruns: int                # paced: ticks later than one period;
                                 # unpaced: ticks slower than real time

    @staticmethod
    def from_samples(wall_s, lateness_s, period: float) -> "TickTiming":
        c = np.asarray(wall_s, float) * 1e6
        lt = np.asarray(lateness_s, float) * 1e6
        return TickTiming(
            ticks=int(c.size), period_us=period * 1e6,
            wall_median_us=_quantile(c, 50), wall_p99_us=_quantile(c, 99),
            wall_max_us=float(c.max()) if c.size else math.nan,
            lateness_median_us=_quantile(lt, 50),
            lateness_p99_us=_quantile(lt, 99),
            lateness_max_us=float(lt.max()) if lt.size else math.nan,
            overruns=int(np.count_nonzero(
                (lt if lt.size else c) > period * 1e6)))

    def as_dict(self) -> dict:
        return _jsonable(dc.asdict(self))

    def summary(self) -> str:
        s = (f"{self.ticks} ticks of {self.period_us:.0f} us: wall per tick "
             f"median {self.wall_median_us:.0f} us, p99 "
             f"{self.wall_p99_us:.0f} us, max {self.wall_max_us:.0f} us")
        if math.isfinite(self.lateness_median_us):
            s += (f"; lateness median {self.lateness_median_us:.0f} us, p99 "
                  f"{self.lateness_p99_us:.0f} us, max "
                  f"{self.lateness_max_us:.0f} us")
        s += f"; {self.overruns} overruns"
        return s

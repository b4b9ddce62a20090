"""The simulated robot's side of the loop: one status per tick, the newest
command latched.

:class:`RobotLoop` drives the simulated exo one tick t_k = k h at a time:
``publish_status`` (status k, the sensor holds at t_k, signed with the
gate's key), ``advance_to_latch`` (the updates and plant step of t_k), wait
for a valid answer (:func:`~exo_drake.hardware.link.answers_status`: a
forged message does not end the wait; lockstep: the controller runs here;
real time: up to ``command_wait``, 0.8 h), ``latch_newest`` (every message
received -> the gate's inbox), ``advance_to_next``. A late answer is latched
a tick later (``commands_late``). :class:`StatusFaults` inject jitter, late,
dropped and duplicated statuses and clock drift, reproducibly per status.
"""

from __future__ import annotations

import collections
import dataclasses as dc
import heapq
import math
import time
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcmInterface
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.interface import (COMMAND_CHANNEL, STATUS_CHANNEL,
                                          check_channels)
from exo_drake.hardware.link import CommandInbox, answers_status
from exo_drake.hardware.loop_stats import TickTiming
from exo_drake.hardware.sim_robot import SimRobot
from exo_drake.config.params import ParamError

COMMAND_WAIT_FRACTION = 0.8  # of the control period
MAX_COMMAND_WAIT = 1.0       # s


@dc.dataclass(frozen=True)
class StatusFaults:
    """Status timing faults injected by the simulated robot (module doc)."""

    jitter: float = 0.0                 # s, uniform extra delay [0, jitter]
    late_probability: float = 0.0
    late_by: float = 0.0                # s, extra delay of a late status
    drop_probability: float = 0.0
    duplicate_probability: float = 0.0
    clock_drift: float = 0.0            # robot clock rate - 1
    seed: int = 0

    def check(self, period: float) -> "StatusFaults":
        """Self, or ParamError naming the field and its range."""
        for name, hi in (("jitter", period), ("late_by", 100 * period)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= hi):
                raise ParamError(f"{name}: must be in [0, {hi:g}] s, got {v!r}")
        for name in ("late_probability", "drop_probability",
                     "duplicate_probability"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 0.5):
                raise ParamError(f"{name}: must be in [0, 0.5], got {v!r}")
        d = self.clock_drift
        if not (isinstance(d, (int, float)) and -0.1 <= d <= 0.1):
            raise ParamError(f"clock_drift: must be in [-0.1, 0.1], got {d!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ParamError(f"seed: must be a non-negative integer, "
                             f"got {self.seed!r}")
        return self

    @property
    def any(self) -> bool:
        return any((self.jitter, self.late_probability, self.drop_probability,
                    self.duplicate_probability, self.clock_drift))

    def delays(self, k: int) -> list[float]:
        """Send delays [s] of the copies of status k (empty: dropped)."""
        if not self.any:
            return [0.0]
        rng = np.random.default_rng([self.seed, k])
        u = rng.random(4)
        if u[0] < self.drop_probability:
            return []
        d = self.jitter * u[1]
        if u[2] < self.late_probability:
            d += self.late_by
        return [d, d] if u[3] < self.duplicate_probability else [d]


class RobotLoop:
    """The simulated exo on ``lcm``, one tick at a time (module doc).

    ``root``: a Diagram holding ``robot.diagram`` (e.g. with loggers;
    default the robot's own). ``clock``: the time base of ``base`` and
    the send queue (seconds).
    """

    def __init__(self, robot: SimRobot, *, lcm: DrakeLcmInterface,
                 root: Diagram | None = None,
                 status_channel: str = STATUS_CHANNEL,
                 command_channel: str = COMMAND_CHANNEL,
                 faults: StatusFaults | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        check_channels(status_channel, command_channel)
        self.robot = robot
        self.period = robot.params.control_period
        self.faults = (faults or StatusFaults()).check(self.period)
        self._lcm, self._clock = lcm, clock
        self._status_channel = status_channel
        self.simulator = Simulator(root if root is not None else robot.diagram)
        root_ctx = self.simulator.get_mutable_context()
        robot.set_initial_state(root_ctx, 0.0)
        self._ctx = robot.diagram.GetMyMutableContextFromRoot(root_ctx)
        d = robot.diagram
        self._command_in = d.GetInputPort("lcm_command")
        self._status_out = d.GetOutputPort("lcm_status")
        self._fixed_command = self._command_in.FixValue(
            self._ctx, AbstractValue.Make(CommandInbox()))
        self.simulator.Initialize()
        self._auth = robot.auth
        # statuses are signed with the gate's key (none: untagged, and the
        # gate never enables anyway)
        self._signer = self._auth or MessageAuth.insecure()
        self._inbox: collections.deque = collections.deque()
        lcm.Subscribe(command_channel, self._inbox.append)
        self._outbox: list = []     # heap of (due, n, bytes)
        self._n_out = 0
        self._received: list[bytes] = []   # since the last latch
        self._answered = False             # a valid answer to status k came
        self._batch = 0
        self.last_status: bytes | None = None   # as published
        self.k = 0
        self.statuses_sent = 0      # messages, duplicates included
        self.statuses_dropped = 0
        self.commands_on_time = 0   # answer to status k latched at tick k
        self.commands_late = 0      # tick k latched an older (or no) answer

    # -- the tick, in order --------------------------------------------------
    def publish_status(self, base: float) -> None:
        """Queue status k to leave at ``base`` (+ the faults' delays)."""
        data = self._signer.sign_message(self._status_out.Eval(self._ctx))
        self.last_status = data
        delays = self.faults.delays(self.k)
        if not delays:
            self.statuses_dropped += 1
        for d in delays:
            heapq.heappush(self._outbox, (base + d, self._n_out, data))
            self._n_out += 1
        self.send_due(base)

    def send_due(self, now: float) -> None:
        """Publish every queued status due at ``now``."""
        while self._outbox and self._outbox[0][0] <= now:
            _, _, data = heapq.heappop(self._outbox)
            self._lcm.Publish(self._status_channel, data)
            self.statuses_sent += 1

    def next_due(self) -> float:
        return self._outbox[0][0] if self._outbox else math.inf

    def advance_to_latch(self) -> None:
        """The first half of tick k, up to (not including) the latch."""
        self.simulator.AdvanceTo(self.k * self.period
                                 + 0.5 * self.robot.latch_offset)

    def pump(self, timeout_ms: int = 0) -> None:
        """Receive commands (``HandleSubscriptions``, waiting up to
        ``timeout_ms`` for one)."""
        self._lcm.HandleSubscriptions(int(timeout_ms))
        while self._inbox:
            data = bytes(self._inbox.popleft())
            self._received.append(data)
            if not self._answered and answers_status(
                    data, self.k, auth=self._auth,
                    robot_session=self.robot.robot_session):
                self._answered = True

    def answered(self) -> bool:
        """Whether a valid command answering status k was received."""
        return self._answered

    def latch_newest(self) -> None:
        """Give the gate every command message received since the last
        latch (the gate takes the newest valid one)."""
        self.pump(0)
        if self._answered:
            self.commands_on_time += 1
        else:
            self.commands_late += 1
        self._batch += 1
        self._fixed_command.GetMutableData().set_value(
            CommandInbox(self._batch, tuple(self._received)))
        self._received = []
        self._answered = False

    def advance_to_next(self) -> None:
        """The rest of tick k: latch, plant steps, sensor samples; k += 1."""
        self.k += 1
        self.simulator.AdvanceTo(self.k * self.period)

    # -- handles -------------------------------------------------------------
    @property
    def robot_context(self):
        """The robot Diagram's context (for its output ports)."""
        return self._ctx

    def set_dead_man(self, pressed: bool) -> None:
        self.robot.diagram.GetInputPort("dead_man").FixValue(
            self._ctx, [1.0 if pressed else 0.0])

    def set_e_stop(self, pressed: bool) -> None:
        self.robot.diagram.GetInputPort("e_stop").FixValue(
            self._ctx, [1.0 if pressed else 0.0])


@dc.dataclass(frozen=True)
class RobotRun:
    """What :func:`run_realtime` measured."""

    timing: TickTiming          # lateness = status send - its schedule
    statuses_sent: int
    statuses_dropped: int
    commands_on_time: int
    commands_late: int
    interrupted: bool


def _sleep_until(loop: RobotLoop, t: float, clock) -> None:
    while True:
        now = clock()
        if now >= t:
            return
        time.sleep(min(t, loop.next_due()) - now)
        loop.send_due(clock())


def run_realtime(loop: RobotLoop, *, duration: float,
                 command_wait: float | None = None,
                 on_tick: Callable[[int], None] | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> RobotRun:
    """``exo-drake sim-hardware``: ticks 0 .. floor(duration / h) on the
    wall clock (module doc). Ctrl-C ends the run (``interrupted``)."""
    h = loop.period
    if command_wait is None:
        command_wait = COMMAND_WAIT_FRACTION * h
    if not (isinstance(command_wait, (int, float))
            and 0 < command_wait <= MAX_COMMAND_WAIT):
        raise ParamError(f"command_wait: must be in (0, {MAX_COMMAND_WAIT:g}] "
                         f"s, got {command_wait!r}")
    wall_h = h / (1.0 + loop.faults.clock_drift)
    n = int(math.floor(duration / h + 1e-9))
    compute, late = [], []
    interrupted = False
    wall0 = clock()
    try:
        for k in range(loop.k, n + 1):
            schedule = wall0 + k * wall_h
            _sleep_until(loop, schedule, clock)
            base = clock()
            late.append(base - schedule)
            loop.publish_status(base)
            # a jittered status leaves on time; a later one at the robot's
            # first wait after its due time
            if loop.next_due() <= base + 0.5 * command_wait:
                _sleep_until(loop, loop.next_due(), clock)
            t0 = clock()
            loop.advance_to_latch()
            first_half = clock() - t0
            deadline = base + command_wait
            while not loop.answered():
                now = clock()
                if now >= deadline:
                    break
                loop.send_due(now)
                wait = min(deadline, loop.next_due()) - now
                loop.pump(max(1, int(math.ceil(wait * 1e3))))
            t1 = clock()
            loop.latch_newest()
            loop.advance_to_next()
            compute.append(first_half + clock() - t1)
            if on_tick is not None:
                on_tick(k)
        while loop.next_due() < math.inf:   # late statuses still queued
            _sleep_until(loop, loop.next_due(), clock)
    except KeyboardInterrupt:
        interrupted = True
    return RobotRun(TickTiming.from_samples(compute, late, h),
                    loop.statuses_sent, loop.statuses_dropped,
                    loop.commands_on_time, loop.commands_late, interrupted)

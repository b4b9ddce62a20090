"""The LCM-driven controller loop: every status answered once, at once.

dairlib's ``LcmDrivenLoop`` pattern: the controller Diagram has no clock of
its own. For each ``exo_status`` the loop decodes it (never raising), fixes
it on ``lcm_status``, advances the Diagram to the status's tick t_k = k h and
publishes ``lcm_command`` at once (``status_sequence`` names the status,
``utime`` = t_k): one command per status, a loop delay of one tick. The
controller clock is the robot's: against the last accepted status (sequence
s_ref, tick k_ref) a status d sequence numbers on is tick::

    k = max(k_now + 1, k_ref + min(d, max_gap))

a jumped one is k_now + 1 (:mod:`~exo_drake.hardware.stream`). Only the
robot's statuses tick (:class:`~exo_drake.hardware.link.ControllerLink`:
the HMAC tag verified, the followed robot session, no replayed sequence;
``docs/security.md``); undecodable, duplicate and overtaken statuses get no
tick (:attr:`ControllerLoop.num_ignored`). When several statuses wait, only
the newest is answered, in one tick (``num_skipped``, ``STATUS_SKIPPED``);
every command is signed. The watchdog publishes
:func:`~exo_drake.hardware.encoder.off_command` after ``watchdog`` s of
silence without touching the Diagram, so ``exo-drake replay`` computes the
online commands exactly. In full: docs/architecture.md, "The LCM-driven
loop".
"""

from __future__ import annotations

import collections
import copy
import math
import time
from typing import Callable

from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcmInterface
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.encoder import off_command
from exo_drake.hardware.interface import (COMMAND_CHANNEL, STATUS_CHANNEL,
                                          check_channels)
from exo_drake.hardware.lcm_log import LogEvent
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.link import ControllerLink
from exo_drake.hardware.stream import Continuity, classify
from exo_drake.config.params import ExoParams, ParamError
from exo_drake.ports import Fault

# The Diagram is advanced to t_k + TICK_EPSILON: past the events of t_k
# (Drake handles a time's update events at the start of the next step), and
# less than 0.5 us, so the command's utime (context time in us) is t_k.
TICK_EPSILON = 1e-7


class ControllerLoop:
    """Runs ``diagram`` (input ``lcm_status``; outputs ``lcm_command``,
    ``status_sequence``, ``status_utime``) driven by the statuses on
    ``lcm`` (module doc).

    ``auth``: the deployment's key (:class:`~exo_drake.hardware.auth.
    MessageAuth`; ``MessageAuth.insecure()``: no key, nothing checked).
    ``timeout``: the decoder's status timeout the Diagram was built with
    (default 3 control periods); ``max_gap`` defaults to its periods + 1.
    ``watchdog``: silence [s of the loop's clock] after which the zero
    command is sent (default ``timeout``).

    ``clock`` gives the loop's time in seconds for the watchdog and the
    receive/publish stamps (``time.perf_counter`` on a real bus; the
    robot's simulated time in lockstep). ``on_tick(k, root_context)`` runs
    after each tick, ``on_command(command)`` after each publish (ticks and
    watchdog). ``record=True`` keeps every received status and
    published command as a :class:`~exo_drake.hardware.lcm_log.LogEvent`
    stamped with the loop's clock (:attr:`events`, for
    :class:`~exo_drake.hardware.loop_stats.AnswerStats`).

    ``diagnostics_channel``: after each tick's command, publish the
    Diagram's ``lcm_diagnostics`` (the tick's ``exo_diagnostics``,
    :class:`~exo_drake.hardware.diagnostics.DiagnosticsEncoder`) there;
    ``None`` (default): no diagnostics. The watchdog's zero commands have
    none (no tick ran).
    """

    def __init__(self, diagram: Diagram, params: ExoParams, *,
                 lcm: DrakeLcmInterface, auth: MessageAuth,
                 status_channel: str = STATUS_CHANNEL,
                 command_channel: str = COMMAND_CHANNEL,
                 timeout: float | None = None,
                 watchdog: float | None = None,
                 max_gap: int | None = None,
                 clock: Callable[[], float] = time.perf_counter,
                 on_tick: Callable[[int, object], None] | None = None,
                 on_command: Callable[[exo_command], None] | None = None,
                 record: bool = False,
                 diagnostics_channel: str | None = None) -> None:
        check_channels(status_channel, command_channel)
        if diagnostics_channel is not None:
            if not (isinstance(diagnostics_channel, str)
                    and diagnostics_channel
                    and diagnostics_channel not in (status_channel,
                                                    command_channel)):
                raise ParamError(
                    f"diagnostics_channel: must be a non-empty string other "
                    f"than the status and command channels, got "
                    f"{diagnostics_channel!r}")
            if not diagram.HasOutputPort("lcm_diagnostics"):
                raise ParamError(
                    f"diagnostics_channel: the Diagram {diagram.get_name()!r}"
                    f" has no lcm_diagnostics output (its controller lacks "
                    f"the diagnostic outputs)")
        h = float(params.control_period)
        if timeout is None:
            timeout = 3.0 * h
        if watchdog is None:
            watchdog = timeout
        for name, v in (("timeout", timeout), ("watchdog", watchdog)):
            if not (isinstance(v, (int, float)) and math.isfinite(v)
                    and h <= v <= 10.0):
                raise ParamError(f"{name}: must be in [control_period={h:g}, "
                                 f"10] s, got {v!r}")
        if max_gap is None:
            max_gap = int(math.ceil(timeout / h - 1e-9)) + 1
        if not (isinstance(max_gap, int) and 1 <= max_gap <= 10_000):
            raise ParamError(f"max_gap: must be an integer in [1, 10000] "
                             f"periods, got {max_gap!r}")
        if not isinstance(auth, MessageAuth):
            raise ParamError("auth: must be a MessageAuth (a key file, or "
                             "MessageAuth.insecure() for none)")
        self._h, self._h_us = h, h * 1e6
        self._watchdog, self._max_gap = float(watchdog), max_gap
        self.link = ControllerLink(auth, silence=float(watchdog))
        self._stream = dict(period_us=h * 1e6, tolerance_us=timeout * 1e6,
                            window=max_gap)
        self._lcm, self._clock, self._on_tick = lcm, clock, on_tick
        self._on_command = on_command
        self._command_channel = command_channel
        self.diagram = diagram
        self.simulator = Simulator(diagram)
        self.context = self.simulator.get_mutable_context()
        self._status_in = diagram.GetInputPort("lcm_status")
        self._command_out = diagram.GetOutputPort("lcm_command")
        self._sequence_out = diagram.GetOutputPort("status_sequence")
        self._utime_out = diagram.GetOutputPort("status_utime")
        self._diagnostics_channel = diagnostics_channel
        self._diagnostics_out = (diagram.GetOutputPort("lcm_diagnostics")
                                 if diagnostics_channel is not None else None)
        # what the decoder sees before any status: "no message yet"; later
        # messages replace the fixed value in place (GetMutableData
        # invalidates what depends on it; FixValue would deep-copy)
        self._fixed_status = self._status_in.FixValue(
            self.context, AbstractValue.Make(exo_status()))
        self.simulator.Initialize()
        self._inbox: collections.deque = collections.deque()
        lcm.Subscribe(status_channel, self._receive)
        self.tick: int | None = None      # last tick run
        # (seq, utime, tick, session) of the status the decoder accepted last
        self._ref: tuple[int, int, int, int] | None = None
        self._t_tick: float | None = None  # loop clock of the last tick
        self._t_watchdog: float | None = None
        self._last_utime = 0
        self.num_received = 0
        self.num_ignored = 0
        self.num_answered = 0
        self.num_skipped = 0
        self.num_watchdog = 0
        self.compute_s: list[float] = []
        self.events: list[LogEvent] | None = [] if record else None
        self._status_channel = status_channel

    # -- receiving -----------------------------------------------------------
    def _receive(self, data: bytes) -> None:
        self._inbox.append((bytes(data), self._clock()))

    def poll(self, timeout_ms: int = 0) -> int:
        """``HandleSubscriptions(timeout_ms)`` (waits up to that long for a
        message), then answer the newest received status that ticks,
        skipping older ones (module doc); returns how many commands were
        sent (0 or 1)."""
        self._lcm.HandleSubscriptions(int(timeout_ms))
        ticking = []
        while self._inbox:
            data, t = self._inbox.popleft()
            msg = self._accept(data, t)
            if msg is None:
                self.num_ignored += 1
            else:
                ticking.append((msg, t))
        for i in range(len(ticking) - 1, -1, -1):
            msg, t = ticking[i]
            k = self.tick_of(msg)
            if k is None:
                continue
            skipped = sum(self.tick_of(m) is not None for m, _ in ticking[:i])
            ignored = len(ticking) - 1 - skipped
            self.num_skipped += skipped
            self.num_ignored += ignored
            if skipped:
                k = self.tick + 1 if self.tick is not None else k
            self._answer(msg, k, t, skipped)
            return 1
        self.num_ignored += len(ticking)
        return 0

    def tick_of(self, msg) -> int | None:
        """The tick of a received message by the rule of the module doc,
        ``None`` for no tick."""
        if not (isinstance(msg, exo_status) and isinstance(msg.utime, int)
                and isinstance(msg.sequence, int)):
            return None
        if self.tick is None:
            return 0
        if self._ref is None:
            return self.tick + 1
        s_ref, u_ref, k_ref, session_ref = self._ref
        kind, d = classify(msg.sequence, msg.utime, s_ref, u_ref,
                           **self._stream)
        if kind is Continuity.OLD:
            return None
        if kind is Continuity.JUMP:
            if d < 0 and msg.session != 0 and msg.session == session_ref:
                return None   # went back within its session: a replay
            return self.tick + 1
        return max(self.tick + 1, k_ref + min(d, self._max_gap))

    def _accept(self, data: bytes, received: float):
        """The received status if the link lets it through (module doc),
        else ``None`` (counted as ignored by the caller)."""
        self.num_received += 1
        if self.events is not None:
            self.events.append(LogEvent(int(round(received * 1e6)),
                                        self._status_channel, data))
        return self.link.accept_status(data, received)

    def handle_status(self, data: bytes, received: float, *,
                      skipped: bool = False) -> exo_command | None:
        """Answer one received status (module doc); the command sent, or
        ``None`` when the message gets no tick. ``skipped``: answer it as
        :meth:`poll` answers the newest after skipping older ones (one
        tick)."""
        msg = self._accept(data, received)
        k = self.tick_of(msg) if msg is not None else None
        if k is None:
            self.num_ignored += 1
            return None
        if skipped and self.tick is not None:
            k = self.tick + 1
        return self._answer(msg, k, received, int(skipped))

    def _answer(self, msg: exo_status, k: int, received: float,
                skipped: int) -> exo_command:
        """Run the ticks up to ``k`` on ``msg`` and publish the command."""
        t0 = time.perf_counter()
        if self.tick is not None and k > self.tick + 1:
            # the ticks of the lost statuses, with no news
            self.simulator.AdvanceTo((k - 1) * self._h + TICK_EPSILON)
        self._fixed_status.GetMutableData().set_value(msg)
        self.simulator.AdvanceTo(k * self._h + TICK_EPSILON)
        command = self._command_out.Eval(self.context)
        if skipped:
            command = copy.copy(command)
            command.fault_bits = int(command.fault_bits) | int(
                Fault.STATUS_SKIPPED)
        self._publish(command)
        self.compute_s.append(time.perf_counter() - t0)
        if self._diagnostics_out is not None:
            self._lcm.Publish(self._diagnostics_channel,
                              self._diagnostics_out.Eval(self.context).encode())
        self.tick, self._t_tick, self._t_watchdog = k, received, None
        self._last_utime = int(command.utime)
        if (self._utime_out.Eval(self.context)[0] == float(msg.utime)
                and self._sequence_out.Eval(self.context)[0]
                == float(msg.sequence)):
            # the decoder accepted it
            self._ref = (msg.sequence, msg.utime, k, msg.session)
        self.num_answered += 1
        if self._on_tick is not None:
            self._on_tick(k, self.context)
        return command

    # -- watchdog ------------------------------------------------------------
    def check_watchdog(self, now: float | None = None) -> exo_command | None:
        """Publish the zero command if statuses have stopped (module doc);
        the command sent, else ``None``."""
        if self._t_tick is None:
            return None
        now = self._clock() if now is None else now
        if now - self._t_tick < self._watchdog - 1e-9:
            return None
        if (self._t_watchdog is not None
                and now - self._t_watchdog < self._h - 1e-9):
            return None
        seq = self._sequence_out.Eval(self.context)[0]
        command = off_command(utime=self._last_utime,
                              status_sequence=int(seq),
                              fault_bits=int(Fault.STATUS_STALE))
        self._publish(command)
        self._t_watchdog = now
        self.num_watchdog += 1
        return command

    def next_deadline(self) -> float | None:
        """Loop-clock time at which the watchdog next fires if nothing
        arrives."""
        if self._t_tick is None:
            return None
        if self._t_watchdog is None:
            return self._t_tick + self._watchdog
        return self._t_watchdog + self._h

    def _publish(self, command: exo_command) -> None:
        data = self.link.sign_command(command)
        self._lcm.Publish(self._command_channel, data)
        if self.events is not None:
            self.events.append(LogEvent(int(round(self._clock() * 1e6)),
                                        self._command_channel, data))
        if self._on_command is not None:
            self._on_command(command)

    # -- real time -----------------------------------------------------------
    def run(self, duration: float | None, *,
            idle: Callable[[], None] | None = None) -> bool:
        """``exo-drake hardware``: wait for statuses and answer each, for
        ``duration`` s of the loop's clock (``None``: until Ctrl-C). Ctrl-C
        ends the loop normally; returns whether it did. ``idle`` runs
        between waits, at least every 0.1 s (the ready heartbeat,
        hardware/ready.py)."""
        end = math.inf if duration is None else self._clock() + duration
        try:
            while True:
                if idle is not None:
                    idle()
                now = self._clock()
                if now >= end:
                    return False
                wake = min(end, self.next_deadline() or math.inf, now + 0.1)
                # the watchdog only after a wait in which nothing ticked:
                # statuses that arrived during a tick are still queued
                if self.poll(max(1, int(math.ceil((wake - now) * 1e3)))) == 0:
                    self.check_watchdog()
        except KeyboardInterrupt:
            return True

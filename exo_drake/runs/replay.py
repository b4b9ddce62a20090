"""Replay an LCM log offline through the controller Diagram (``exo-drake replay``).

The ``exo_status`` messages of a log (``lcm-logger`` on a real bus, or a
lockstep run's ``exo.lcmlog``) go, in file order, through the online loop
and Diagram (:func:`~exo_drake.runs.lockstep.make_controller_side`) on a
private ``memq://``: each tick depends only on the statuses before it, so
the replayed commands equal the online ones exactly. Commands are matched by
``utime``. The output log has ``tau_int_true`` and ``human_joint_torque``
NaN (no ground truth on hardware).
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path
from typing import Iterable

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import Diagram

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.encoder import ControllerMode
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.lcm_log import LogEvent, LogFile
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.loop_stats import AnswerCounter, AnswerStats
from exo_drake.hardware.serializer import decode_message
from exo_drake.runs.lockstep import make_controller_side
from exo_drake.config.params import ExoParams
from exo_drake.ports import DIAGNOSTIC_PORTS, Fault


class ReplayError(ValueError):
    """The log cannot be replayed (no status messages, bad file)."""


@dc.dataclass
class ReplayResult:
    log: dict                  # log_schema keys (+ status_fault, ...)
    num_status: int            # status events in the log
    num_command: int           # command events in the log
    ticks: int                 # controller ticks run
    commands_matched: int      # logged commands with a replayed twin (utime)
    command_max_abs_diff: float | None  # Nm over the matched ones
    statuses_ignored: int      # no tick: not authentic, undecodable,
    #                            another robot session, duplicate, overtaken
    answers: AnswerStats       # how the log's statuses were answered online
    authenticated: bool = False  # the statuses' tags were checked (a key)
    statuses_rejected: dict = dc.field(default_factory=dict)  # by reason
    skipped_online: int = 0    # statuses the online controller skipped
    #                            (STATUS_SKIPPED), skipped here too


class _Columns:
    """Per-tick signals stacked into growing arrays (a few bytes per value,
    not a dict of arrays per tick)."""

    def __init__(self) -> None:
        self._data: dict[str, np.ndarray] = {}
        self.n = 0

    def append(self, row: dict) -> None:
        if not self._data:
            self._data = {k: np.empty((1024, np.asarray(v).size))
                          for k, v in row.items()}
        if self.n == len(next(iter(self._data.values()))):
            for k, v in self._data.items():
                self._data[k] = np.concatenate([v, np.empty_like(v)])
        for k, v in row.items():
            self._data[k][self.n] = np.ravel(v)
        self.n += 1

    def stack(self) -> dict[str, np.ndarray]:
        return {k: v[:self.n] for k, v in self._data.items()}


def _logged_commands(events, status_channel, command_channel, period):
    """First pass: the first logged command torques per utime, the
    (robot session, status sequence) answered online, whether the online
    loop skipped statuses, the online answer statistics and the counts."""
    logged: dict[int, np.ndarray] = {}
    answered: set[tuple[int, int]] = set()
    skipped: set[tuple[int, int]] = set()   # answered after skipping
    n_status = n_command = 0
    channels: set[str] = set()
    answers = AnswerCounter(period=period, status_channel=status_channel,
                            command_channel=command_channel)
    for e in events:
        channels.add(e.channel)
        answers.add(e)
        if e.channel == status_channel:
            n_status += 1
        elif e.channel == command_channel:
            n_command += 1
            m = decode_message(e.data, exo_command)
            if not isinstance(m, exo_command):
                continue
            logged.setdefault(int(m.utime), np.asarray(m.motor_torque, float))
            named = (int(m.robot_session), int(m.status_sequence))
            answered.add(named)
            if int(m.fault_bits) & Fault.STATUS_SKIPPED:
                skipped.add(named)
    return logged, answered, skipped, n_status, n_command, channels, \
        answers.stats()


def replay_events(events: Iterable[LogEvent], params: ExoParams, *,
                  controller: Diagram,
                  auth: MessageAuth | None = None,
                  status_channel: str = STATUS_CHANNEL,
                  command_channel: str = COMMAND_CHANNEL,
                  timeout: float | None = None,
                  controller_mode: ControllerMode = ControllerMode.TRANSPARENT,
                  max_ticks: int = 50_000_000) -> ReplayResult:
    """Run ``controller`` (behind the LCM interface, in the LCM-driven
    loop) over the statuses of ``events`` (module doc). ``events`` is
    iterated twice (a list, or a :class:`~exo_drake.hardware.lcm_log.
    LogFile`, which streams the file each time). ``auth``: the key the
    statuses were signed with (default: none, tags not checked)."""
    auth = auth if auth is not None else MessageAuth.insecure()
    h = params.control_period
    logged, answered, skipped_online, n_status, n_command, channels, \
        answers = _logged_commands(events, status_channel, command_channel, h)
    if not channels:
        raise ReplayError("no LCM events on the status or command channel "
                          "(an empty file, or not an LCM event log)")
    if not n_status:
        raise ReplayError(f"no messages on the status channel "
                          f"{status_channel!r} (channels in the log: "
                          f"{sorted(channels)})")
    if n_status > max_ticks:
        raise ReplayError(f"the log has {n_status} statuses "
                          f"(> max_ticks={max_ticks})")
    lcm = DrakeLcm("memq://")
    side = make_controller_side(params, controller=controller,
                                timeout=timeout,
                                controller_mode=controller_mode)
    rows = _Columns()
    ticks: list[int] = []

    def on_tick(k: int, context) -> None:
        rows.append(side.read_tick(context))
        ticks.append(k)
    loop = ControllerLoop(side.diagram, params, lcm=lcm, auth=auth,
                          status_channel=status_channel,
                          command_channel=command_channel, timeout=timeout,
                          on_tick=on_tick)
    replayed: dict[int, np.ndarray] = {}
    i = skipped = 0
    for e in events:
        if e.channel != status_channel:
            continue
        i += 1
        if i % 1000 == 0:
            lcm.HandleSubscriptions(0)  # drain the private bus's queue
        after_skip = False
        if skipped_online:
            # the online loop answered the newest of what was waiting, in
            # one tick: feed exactly the statuses it answered, as it did
            # (module doc)
            s = decode_message(e.data, exo_status)
            if isinstance(s, exo_status):
                named = (int(s.session), int(s.sequence))
                if named not in answered:
                    skipped += 1
                    continue
                after_skip = named in skipped_online
        m = loop.handle_status(e.data, e.timestamp * 1e-6,
                               skipped=after_skip)
        if m is not None:
            replayed.setdefault(int(m.utime),
                                np.asarray(m.motor_torque, float))
    if not rows.n:
        raise ReplayError("no status in the log could be replayed (none "
                          "decodes as an exo_status"
                          + (", or none is authentic with this key)"
                             if auth.secure else ")"))

    n = rows.n
    stack = rows.stack()
    log = {
        "t": np.array(ticks, dtype=float) * h,
        "q": np.column_stack([stack["backpack_pitch"], stack["joint_position"]]),
        "v": np.column_stack([stack["backpack_rate"], stack["joint_velocity"]]),
        "grf_left": stack["grf_left"], "grf_right": stack["grf_right"],
        "joint_torque_measured": stack["joint_torque_measured"],
        "tau_int_true": np.full((n, 5), np.nan),
        "human_joint_torque": np.full((n, 4), np.nan),
        "motor_torque": stack["motor_torque"],
    }
    for name, size in DIAGNOSTIC_PORTS.items():
        log[name] = stack[name][:, 0] if size == 1 else stack[name]
    for name in ("status_fault", "status_sequence", "valid", "enable"):
        log[name] = stack[name][:, 0]

    diffs = [float(np.max(np.abs(tau - replayed[u])))
             for u, tau in logged.items()
             if u in replayed and tau.size == replayed[u].size]
    return ReplayResult(log, n_status, n_command, n, len(diffs),
                        float(max(diffs)) if diffs else None,
                        loop.num_ignored, answers, auth.secure,
                        dict(loop.link.rejected), skipped)


def replay_log(path: str | Path, params: ExoParams, *, controller: Diagram,
               auth: MessageAuth | None = None,
               status_channel: str = STATUS_CHANNEL,
               command_channel: str = COMMAND_CHANNEL,
               timeout: float | None = None,
               controller_mode: ControllerMode = ControllerMode.TRANSPARENT
               ) -> ReplayResult:
    """:func:`replay_events` of the LCM log file ``path``, read as a stream
    (memory does not grow with the number of events)."""
    try:
        events = LogFile(path, (status_channel, command_channel))
        return replay_events(events, params, controller=controller, auth=auth,
                             status_channel=status_channel,
                             command_channel=command_channel, timeout=timeout,
                             controller_mode=controller_mode)
    except (FileNotFoundError, ValueError) as e:
        if isinstance(e, ReplayError):
            raise
        raise ReplayError(str(e)) from e


def estimate_only_metrics(metrics: dict) -> dict:
    """``metrics.json`` of a replay: ``"true"`` interaction torques and the
    estimator errors (which need ground truth) set to ``None``."""
    m = dict(metrics)
    itq = m.get("interaction_torque_nm_per_kg")
    if itq:
        m["interaction_torque_nm_per_kg"] = {
            j: {ph: {"true": None, "estimated": _finite_or_none(c["estimated"])}
                for ph, c in phases.items()} for j, phases in itq.items()}
    err = m.get("estimator_error_nm_per_kg")
    if err:
        m["estimator_error_nm_per_kg"] = {
            j: {ph: None for ph in phases} for j, phases in err.items()}
    m["ground_truth"] = False
    m["note"] = ("replayed from an LCM log: there is no ground-truth "
                 "interaction torque, so 'true' and the estimator errors are "
                 "null; 'estimated' is the replayed controller's estimate")
    return m


def _finite_or_none(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None

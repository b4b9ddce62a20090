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

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import Diagram

from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.encoder import ControllerMode
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.lcm_log import LogEvent, read_events
from exo_drake.hardware.lcmtypes import exo_command
from exo_drake.runs.lockstep import make_controller_side
from exo_drake.hardware.loop_stats import AnswerStats
from exo_drake.hardware.serializer import decode_message
from exo_drake.config.params import ExoParams
from exo_drake.ports import DIAGNOSTIC_PORTS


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
    statuses_ignored: int      # no tick: undecodable, duplicate, overtaken
    answers: AnswerStats       # how the log's statuses were answered online


def replay_events(events: list[LogEvent], params: ExoParams, *,
                  controller: Diagram,
                  status_channel: str = STATUS_CHANNEL,
                  command_channel: str = COMMAND_CHANNEL,
                  timeout: float | None = None,
                  controller_mode: ControllerMode = ControllerMode.TRANSPARENT,
                  max_ticks: int = 50_000_000) -> ReplayResult:
    """Run ``controller`` (behind the LCM interface, in the LCM-driven
    loop) over the statuses of ``events`` (module doc)."""
    statuses = [e for e in events if e.channel == status_channel]
    logged = [e for e in events if e.channel == command_channel]
    if not events:
        raise ReplayError("no LCM events on the status or command channel "
                          "(an empty file, or not an LCM event log)")
    if not statuses:
        raise ReplayError(f"no messages on the status channel "
                          f"{status_channel!r} (channels in the log: "
                          f"{sorted({e.channel for e in events})})")
    if len(statuses) > max_ticks:
        raise ReplayError(f"the log has {len(statuses)} statuses "
                          f"(> max_ticks={max_ticks})")
    lcm = DrakeLcm("memq://")
    side = make_controller_side(params, controller=controller,
                                timeout=timeout,
                                controller_mode=controller_mode)
    rows: list[dict] = []
    times: list[float] = []

    def on_tick(k: int, context) -> None:
        rows.append(side.read_tick(context))
        times.append(k * params.control_period)
    loop = ControllerLoop(side.diagram, params, lcm=lcm,
                          status_channel=status_channel,
                          command_channel=command_channel, timeout=timeout,
                          on_tick=on_tick)
    replayed: dict[int, np.ndarray] = {}
    for i, e in enumerate(statuses):
        if i % 1000 == 999:
            lcm.HandleSubscriptions(0)  # drain the private bus's queue
        m = loop.handle_status(e.data, e.timestamp * 1e-6)
        if m is not None:
            replayed.setdefault(int(m.utime),
                                np.asarray(m.motor_torque, float))
    if not rows:
        raise ReplayError("no status in the log could be replayed (none "
                          "decodes as an exo_status)")

    n = len(rows)
    stack = {name: np.array([r[name] for r in rows]) for name in rows[0]}
    log = {
        "t": np.array(times),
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

    diffs, seen = [], set()
    for e in logged:
        m = decode_message(e.data, exo_command)
        if not isinstance(m, exo_command) or int(m.utime) in seen:
            continue
        seen.add(int(m.utime))
        twin = replayed.get(int(m.utime))
        if twin is not None and len(m.motor_torque) == twin.size:
            diffs.append(np.max(np.abs(np.asarray(m.motor_torque) - twin)))
    answers = AnswerStats.from_events(events, period=params.control_period,
                                      status_channel=status_channel,
                                      command_channel=command_channel)
    return ReplayResult(log, len(statuses), len(logged), n, len(diffs),
                        float(max(diffs)) if diffs else None,
                        loop.num_ignored, answers)


def replay_log(path: str | Path, params: ExoParams, *, controller: Diagram,
               status_channel: str = STATUS_CHANNEL,
               command_channel: str = COMMAND_CHANNEL,
               timeout: float | None = None,
               controller_mode: ControllerMode = ControllerMode.TRANSPARENT
               ) -> ReplayResult:
    """:func:`replay_events` of the LCM log file ``path``."""
    try:
        events = read_events(path, (status_channel, command_channel))
    except (FileNotFoundError, ValueError) as e:
        raise ReplayError(str(e)) from e
    return replay_events(events, params, controller=controller,
                         status_channel=status_channel,
                         command_channel=command_channel, timeout=timeout,
                         controller_mode=controller_mode)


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

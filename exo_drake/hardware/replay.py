"""Replay an LCM log offline through the controller Diagram (``exo-drake replay``).

Input: an LCM event log with the ``exo_status`` (and optionally
``exo_command``) channels -- recorded by ``lcm-logger`` on a real bus, or
``exo.lcmlog`` of an ``exo-drake sim-hardware --lockstep`` run
(:class:`~exo_drake.hardware.lcm_log.LcmLogRecorder`).

The statuses are fed to the very controller Diagram that runs online,
behind the same LCM interface (:func:`~exo_drake.hardware.lockstep.
make_controller_side`: SafeSerializer -> StatusDecoder -> controller ->
CommandEncoder) on a private ``DrakeLcm("memq://")``, so every status is
validated as online and the estimator (WECC: StanceDynamics, the
GaitStateMachine's α and γ, InteractionTorqueEstimator, eqs. 15-19) runs
with the same state. Timing: the controller's clock starts at the first
status (t = 0) and ticks every control period; a status stamped ``tau``
(event timestamp, us) is delivered before the first tick at or after
``tau - tau_first`` -- the rule by which the lockstep run consumed it, so a
lockstep log replays **exactly** (the replayed estimate equals the online
one bit for bit, tests/test_hardware_lockstep.py). A hardware log, whose
timestamps are the logger's wall-clock reception times, replays on an
idealised tick grid: each status is used at most one period later or
earlier than the online controller did.

The replayed commands are compared with the logged ones where their
``utime`` (the controller clock) matches -- all of them for a lockstep log;
none for a hardware log (its controller clock started elsewhere), then the
comparison is reported as not available.

Output: the log dict of :mod:`~exo_drake.analysis.log_schema` keys, with
``tau_int_true`` and ``human_joint_torque`` all NaN: a hardware log has no
ground truth (so such a log does not pass ``validate_log``, whose required
keys must be finite).
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram

from exo_drake.hardware.encoder import ControllerMode
from exo_drake.hardware.interface import (COMMAND_CHANNEL,
                                          PUBLISH_OFFSET_FRACTION,
                                          STATUS_CHANNEL)
from exo_drake.hardware.lcm_log import LogEvent, read_events
from exo_drake.hardware.lcmtypes import exo_command
from exo_drake.hardware.lockstep import make_controller_side
from exo_drake.params import ExoParams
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


def replay_events(events: list[LogEvent], params: ExoParams, *,
                  controller: Diagram,
                  status_channel: str = STATUS_CHANNEL,
                  command_channel: str = COMMAND_CHANNEL,
                  timeout: float | None = None,
                  controller_mode: ControllerMode = ControllerMode.TRANSPARENT,
                  max_ticks: int = 50_000_000) -> ReplayResult:
    """Run ``controller`` (behind the LCM interface) over the statuses of
    ``events`` (module doc)."""
    statuses = sorted((e for e in events if e.channel == status_channel),
                      key=lambda e: e.timestamp)
    logged = [e for e in events if e.channel == command_channel]
    if not events:
        raise ReplayError("no LCM events on the status or command channel "
                          "(an empty file, or not an LCM event log)")
    if not statuses:
        raise ReplayError(f"no messages on the status channel "
                          f"{status_channel!r} (channels in the log: "
                          f"{sorted({e.channel for e in events})})")
    h = params.control_period
    tau0 = statuses[0].timestamp
    rel = [e.timestamp - tau0 for e in statuses]
    ticks_needed = int(np.ceil(rel[-1] / (h * 1e6) - 1e-9)) + 1
    if ticks_needed > max_ticks:
        raise ReplayError(f"the log spans {rel[-1] / 1e6:.0f} s "
                          f"({ticks_needed} ticks > max_ticks={max_ticks})")
    lcm = DrakeLcm("memq://")
    side = make_controller_side(params, controller=controller, lcm=lcm,
                                status_channel=status_channel,
                                command_channel=command_channel,
                                timeout=timeout,
                                controller_mode=controller_mode)
    replayed: dict[int, np.ndarray] = {}

    def on_command(data: bytes) -> None:
        m = exo_command.decode(data)
        replayed[int(m.utime)] = np.asarray(m.motor_torque, float)
    lcm.Subscribe(command_channel, on_command)
    sim = Simulator(side.diagram)
    i = 0
    while i < len(statuses) and rel[i] <= 0:
        lcm.Publish(status_channel, statuses[i].data)
        i += 1
    lcm.HandleSubscriptions(0)
    sim.Initialize()
    delta = PUBLISH_OFFSET_FRACTION * h
    rows, times = [], []
    for k in range(ticks_needed):
        t_us = int(round(k * h * 1e6))
        while i < len(statuses) and rel[i] <= t_us:
            lcm.Publish(status_channel, statuses[i].data)
            i += 1
        sim.AdvanceTo(k * h + delta)
        rows.append(side.read_tick(sim.get_context()))
        times.append(k * h)
    lcm.HandleSubscriptions(0)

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

    diffs = []
    for e in logged:
        try:
            m = exo_command.decode(e.data)
        except Exception:
            continue
        twin = replayed.get(int(m.utime))
        if twin is not None and len(m.motor_torque) == twin.size:
            diffs.append(np.max(np.abs(np.asarray(m.motor_torque) - twin)))
    return ReplayResult(log, len(statuses), len(logged), n, len(diffs),
                        float(max(diffs)) if diffs else None)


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

"""A user's own friction-identification recording (Section II-C) as
:class:`~exo_drake.analysis.friction_id.FrictionData`: a CSV with the
documented columns (:func:`~exo_drake.analysis.friction_id.load_friction_csv`)
or an LCM event log of the exo channels -- what ``lcm-logger`` records on
the bus of ``exo-drake hardware`` (``EXO_STATUS``, ``EXO_COMMAND``) while the
exo hangs by its backpack and the chirp torques of eq. 12 are commanded.

Pairing status and command (LCM log). Status j (sequence s_j, clock utime
u_j) carries the encoder angles and rates and the IMU pitch measured for
the controller's tick j; the command that answers it (``status_sequence`` =
s_j) is computed from it and acts on the drives until the next one. So the
motor torque acting when status j was measured is the command answering
status j−1, and sample j of the recording is

    t_j = u_j · 1e-6,  q_j, q̇_j, θ0_j from status j,
    τ_motor,j = the command answering s_{j−1} (0 where its ``enable`` is
                false: the drives are off), clipped to ±``torque_max``.

A sample whose previous status has no answer, a status whose sequence does
not follow its predecessor's, and a jump of the clock by more than 1.5
sample periods end a segment (derivatives never cross one, eq. 14 is fitted
over all of them). Messages that do not decode, or have the wrong joint
count or non-finite values, are dropped and counted in
:attr:`LogSummary.rejected`.
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np

from exo_drake.analysis.friction_id import FrictionData, load_friction_csv
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.lcm_log import LogEvent, read_events
from exo_drake.hardware.lcmtypes import exo_command, exo_status

NUM_JOINTS = 4
MIN_SAMPLES = 20


class FrictionLogError(ValueError):
    """The recording cannot be used for friction identification."""


@dc.dataclass
class LogSummary:
    """What reading an LCM log kept and dropped."""

    statuses: int = 0
    commands: int = 0
    rejected: int = 0          # undecodable / malformed / non-finite messages
    unanswered: int = 0        # samples dropped: no command for the previous status
    segments: int = 0
    first_error: str = ""


def _status(data: bytes):
    m = exo_status.decode(data)
    if int(m.num_joints) != NUM_JOINTS:
        raise ValueError(f"num_joints={m.num_joints}, expected {NUM_JOINTS}")
    q = np.asarray(m.joint_position, float)
    v = np.asarray(m.joint_velocity, float)
    th = float(m.backpack_pitch)
    if q.shape != (NUM_JOINTS,) or v.shape != (NUM_JOINTS,):
        raise ValueError("joint_position/joint_velocity must have 4 entries")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))
            and np.isfinite(th)):
        raise ValueError("NaN or inf in joint_position/joint_velocity/"
                         "backpack_pitch")
    return int(m.sequence), int(m.utime), q, v, th


def _command(data: bytes):
    m = exo_command.decode(data)
    if int(m.num_joints) != NUM_JOINTS:
        raise ValueError(f"num_joints={m.num_joints}, expected {NUM_JOINTS}")
    tau = np.asarray(m.motor_torque, float)
    if tau.shape != (NUM_JOINTS,) or not np.all(np.isfinite(tau)):
        raise ValueError("motor_torque must be 4 finite values")
    return int(m.status_sequence), tau if bool(m.enable) else np.zeros(4)


def friction_data_from_events(events: list[LogEvent], *,
                              status_channel: str = STATUS_CHANNEL,
                              command_channel: str = COMMAND_CHANNEL,
                              torque_max: float = 80.0, source: str = ""
                              ) -> tuple[FrictionData, LogSummary]:
    """The recording of an LCM log's events (module doc: pairing)."""
    summary = LogSummary()
    statuses = []                  # (sequence, utime, q, v, θ0), file order
    answers: dict[int, np.ndarray] = {}   # status sequence -> torque
    for ev in events:
        try:
            if ev.channel == status_channel:
                statuses.append(_status(ev.data))
                summary.statuses += 1
            elif ev.channel == command_channel:
                seq, tau = _command(ev.data)
                answers[seq] = np.clip(tau, -torque_max, torque_max)
                summary.commands += 1
        except Exception as e:  # lcm decode raises ValueError and others
            summary.rejected += 1
            if not summary.first_error:
                summary.first_error = f"{ev.channel}: {e}"
    if not statuses:
        raise FrictionLogError(
            f"{source or 'log'}: no usable {status_channel} message "
            f"({summary.rejected} rejected"
            + (f": {summary.first_error})" if summary.first_error else ")"))
    if not answers:
        raise FrictionLogError(
            f"{source or 'log'}: no usable {command_channel} message: the motor "
            "torques of eq. 14 are the commands (record both channels, e.g. "
            f"lcm-logger --channel=\"{status_channel}|{command_channel}\")")
    statuses.sort(key=lambda s: s[1])
    utimes = np.array([s[1] for s in statuses], float)
    period = float(np.median(np.diff(utimes))) if len(statuses) > 1 else 0.0
    rows, seg_ids, seg, prev = [], [], 0, None
    for s in statuses:
        seq, utime = s[0], s[1]
        tau = answers.get(seq - 1)
        if prev is not None and (seq != prev[0] + 1
                                 or utime - prev[1] > 1.5 * period):
            seg += 1
        prev = s
        if tau is None:
            summary.unanswered += 1
            seg += 1
            continue
        rows.append((utime * 1e-6, s[2], s[3], s[4], tau))
        seg_ids.append(seg)
    if len(rows) < MIN_SAMPLES:
        raise FrictionLogError(
            f"{source or 'log'}: {len(rows)} paired status/command samples, "
            f"need at least {MIN_SAMPLES}")
    _, seg_ids = np.unique(np.asarray(seg_ids), return_inverse=True)
    summary.segments = int(seg_ids.max()) + 1
    data = FrictionData(
        t=np.array([r[0] for r in rows]), q=np.array([r[1] for r in rows]),
        tau_motor=np.array([r[4] for r in rows]),
        v=np.array([r[2] for r in rows]), theta0=np.array([r[3] for r in rows]),
        segment=seg_ids, source=source)
    return data, summary


def load_friction_log(path: str | Path, *,
                      status_channel: str = STATUS_CHANNEL,
                      command_channel: str = COMMAND_CHANNEL,
                      torque_max: float = 80.0
                      ) -> tuple[FrictionData, LogSummary | None]:
    """A user's recording: ``*.csv`` (documented columns; no summary) or an
    LCM event log (any other name). Raises :class:`FrictionLogError` (or
    ``FileNotFoundError``) saying what is wrong with the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if path.suffix.lower() == ".csv":
        try:
            return load_friction_csv(path), None
        except ValueError as e:
            raise FrictionLogError(str(e)) from e
    try:
        events = read_events(path, (status_channel, command_channel))
    except ValueError as e:
        raise FrictionLogError(str(e)) from e
    return friction_data_from_events(
        events, status_channel=status_channel,
        command_channel=command_channel, torque_max=torque_max,
        source=str(path))

"""A user's own friction-identification recording (Section II-C) as
:class:`~exo_drake.experiments.friction.identification.FrictionData`: a CSV
(:func:`~exo_drake.experiments.friction.csv_log.load_friction_csv`), CORC's
X2 CSV (:mod:`~exo_drake.experiments.friction.corc_log`) or an LCM log of
``EXO_STATUS`` + ``EXO_COMMAND``.

LCM pairing: sample j = status j's angles, rates and pitch with the motor
torque of the command answering status j−1 (0 if not enabled, clipped to
±``torque_max``); a missing answer, a sequence gap or a clock jump > 1.5
periods ends a segment; undecodable or implausible messages are dropped and
counted in :attr:`LogSummary.rejected` and ``FrictionData.notes``.
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from exo_drake.experiments.friction.corc_log import (CorcSummary,
                                                     is_corc_header,
                                                     load_corc_csv,
                                                     split_header)
from exo_drake.experiments.friction.csv_log import load_friction_csv
from exo_drake.experiments.friction.identification import FrictionData
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.lcm_log import LogEvent, read_log
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.x2.config import X2Config
from exo_drake.config.params import ExoParams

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
    skipped_regions: int = 0   # corrupt regions of the file skipped
    skipped_bytes: int = 0

    def notes(self) -> list[str]:
        """What was dropped, for the report (empty if nothing)."""
        out = []
        if self.skipped_regions:
            out.append(f"{self.skipped_regions} corrupt region(s) of the log "
                       f"({self.skipped_bytes} bytes) skipped")
        if self.rejected:
            out.append(f"{self.rejected} malformed message(s) dropped"
                       + (f" (first: {self.first_error})"
                          if self.first_error else ""))
        if self.unanswered:
            out.append(f"{self.unanswered} status(es) without the command "
                       "that acted on them dropped")
        return out


def _plausible_range(params: ExoParams):
    """(q_min, q_max, speed, pitch) of params.plausibility: a status beyond
    them is a corrupt or faulty one (hardware/decoder.py holds such
    readings; here the sample is dropped)."""
    lim, pl = params.limits, params.plausibility
    m = math.radians(pl.angle_margin_deg)
    lo = np.radians([lim.hip_min_deg, lim.knee_min_deg] * 2) - m
    hi = np.radians([lim.hip_max_deg, lim.knee_max_deg] * 2) + m
    return lo, hi, pl.joint_speed_shutdown, pl.pitch_max


def _status(data: bytes, ranges):
    m = exo_status.decode(data)
    if int(m.num_joints) != NUM_JOINTS:
        raise ValueError(f"num_joints={m.num_joints}, expected {NUM_JOINTS}")
    q = np.asarray(m.joint_position, float)
    v = np.asarray(m.joint_velocity, float)
    th = float(m.backpack_pitch)
    if q.shape != (NUM_JOINTS,) or v.shape != (NUM_JOINTS,):
        raise ValueError("joint_position/joint_velocity must have 4 entries")
    fz = float(np.asarray(m.grf_left, float)[-1]
               + np.asarray(m.grf_right, float)[-1])
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))
            and np.isfinite(th) and np.isfinite(fz)):
        raise ValueError("NaN or inf in joint_position/joint_velocity/"
                         "backpack_pitch/grf")
    lo, hi, speed, pitch = ranges
    if (np.any(q < lo) or np.any(q > hi) or np.any(np.abs(v) >= speed)
            or abs(th) > pitch):
        raise ValueError("implausible joint angle, speed or pitch "
                         "(params.plausibility)")
    return int(m.sequence), int(m.utime), q, v, th, fz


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
                              torque_max: float = 80.0, source: str = "",
                              summary: LogSummary | None = None,
                              params: ExoParams | None = None
                              ) -> tuple[FrictionData, LogSummary]:
    """The recording of an LCM log's events (module doc: pairing);
    ``summary``: counts so far (the reader's skipped regions); ``params``:
    the joint ranges and ``plausibility`` a status must respect (default
    the X2's)."""
    summary = summary or LogSummary()
    ranges = _plausible_range(params or ExoParams())
    statuses = []                  # (sequence, utime, q, v, θ0, Fz), file order
    answers: dict[int, np.ndarray] = {}   # status sequence -> torque
    for ev in events:
        try:
            if ev.channel == status_channel:
                statuses.append(_status(ev.data, ranges))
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
        rows.append((utime * 1e-6, s[2], s[3], s[4], tau, s[5]))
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
        segment=seg_ids, source=source, load=np.array([r[5] for r in rows]),
        notes=tuple(summary.notes()))
    return data, summary


def load_friction_log(path: str | Path, *,
                      status_channel: str = STATUS_CHANNEL,
                      command_channel: str = COMMAND_CHANNEL,
                      torque_max: float = 80.0,
                      x2_config: X2Config | None = None
                      ) -> tuple[FrictionData, LogSummary | CorcSummary | None]:
    """A user's recording: ``*.csv`` -- CORC's own X2 log when its header
    names CORC's columns (:mod:`~exo_drake.experiments.friction.corc_log`,
    signs of ``x2_config``), else the documented columns (no summary) -- or
    an LCM event log (any other name). Raises :class:`FrictionLogError` (or
    ``FileNotFoundError``) saying what is wrong with the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if path.suffix.lower() == ".csv":
        with path.open() as f:
            corc = is_corc_header(split_header(f.readline()))
        try:
            if corc:
                return load_corc_csv(path, x2_config=x2_config)
            return load_friction_csv(path), None
        except ValueError as e:
            raise FrictionLogError(str(e)) from e
    try:
        log = read_log(path, (status_channel, command_channel))
    except ValueError as e:
        raise FrictionLogError(str(e)) from e
    return friction_data_from_events(
        log.events, status_channel=status_channel,
        command_channel=command_channel, torque_max=torque_max,
        source=str(path), summary=LogSummary(
            skipped_regions=log.skipped_regions,
            skipped_bytes=log.skipped_bytes))

"""Sagittal gait features of the person's joint angles (issue 11, item 1).

The features a gait laboratory reads off the mean cycle (0-100 % from heel
strike, degrees): stance fraction, hip flexion onset, range and terminal
retraction, knee at toe-off, swing knee peak and where, loading-response
knee flexion, peak joint speeds, mean swing hip acceleration.
:func:`gait_features` takes one leg's cycle-ordered curves;
:func:`log_gait_features` a walk's logged ``human_q`` (cycles from the force
plates). The list with units: docs/architecture.md, "Experiments and analysis".
"""

from __future__ import annotations

import dataclasses as dc
from typing import Mapping

import numpy as np

from exo_drake.logs.log_schema import LEGS, human_column
from exo_drake.logs.cycle_curves import normalized_cycle
from exo_drake.logs.segmentation import Segmentation, segment

LOADING_WINDOW = 0.25     # fraction of the cycle of the loading response
N_POINTS = 101


@dc.dataclass
class GaitFeatures:
    stance_fraction: float
    hip_flexion_onset: float
    hip_range_deg: float
    hip_retraction_deg: float
    knee_at_toe_off_deg: float
    swing_knee_peak_deg: float
    swing_knee_peak_at: float
    loading_knee_flexion_deg: float
    peak_speed: dict
    swing_hip_acc: float
    n_cycles: int = 1

    def as_dict(self) -> dict:
        return dc.asdict(self)


def gait_features(phi: np.ndarray, hip_deg: np.ndarray, knee_deg: np.ndarray,
                  stance_fraction: float, *, peak_speed: Mapping[str, float],
                  swing_hip_acc: float, n_cycles: int = 1) -> GaitFeatures:
    """Features of one cycle: ``phi`` in [0, 1) increasing, the hip and
    knee flexion [deg] at ``phi``; speeds and acceleration as measured."""
    phi = np.asarray(phi, dtype=float)
    hip = np.asarray(hip_deg, dtype=float)
    knee = np.asarray(knee_deg, dtype=float)
    if phi.ndim != 1 or phi.shape != hip.shape or phi.shape != knee.shape:
        raise ValueError("gait_features: phi, hip_deg and knee_deg must be "
                         "1-D arrays of one length")
    if not 0.0 < stance_fraction < 1.0:
        raise ValueError("gait_features: stance_fraction must be in (0, 1), "
                         f"got {stance_fraction}")
    swing = phi >= stance_fraction
    i_to = int(np.argmin(np.abs(phi - stance_fraction)))
    i_pk = int(np.argmax(np.where(swing, knee, -np.inf)))
    h_sw = np.where(swing, hip, -np.inf)
    return GaitFeatures(
        stance_fraction=float(stance_fraction),
        hip_flexion_onset=float(phi[np.argmin(hip)]),
        hip_range_deg=float(np.ptp(hip)),
        hip_retraction_deg=float(np.max(h_sw) - hip[-1]),
        knee_at_toe_off_deg=float(knee[i_to]),
        swing_knee_peak_deg=float(knee[i_pk]),
        swing_knee_peak_at=float(phi[i_pk]),
        loading_knee_flexion_deg=float(np.max(knee[phi <= LOADING_WINDOW])),
        peak_speed={k: float(v) for k, v in peak_speed.items()},
        swing_hip_acc=float(swing_hip_acc),
        n_cycles=int(n_cycles))


def log_gait_features(log: Mapping[str, np.ndarray], *,
                      seg: Segmentation | None = None,
                      discard_s: float = 2.0) -> GaitFeatures:
    """:func:`gait_features` of the person in a logged walk (``human_q``,
    plates ``grf_left``/``grf_right``): the mean normalised cycle of both
    legs; speeds and swing-hip accelerations from the samples of every
    cycle (central differences)."""
    t = np.asarray(log["t"], dtype=float)
    hq = np.asarray(log["human_q"], dtype=float)
    seg = seg if seg is not None else segment(log, discard_s=discard_s)
    cycles = [(leg, c) for leg in LEGS for c in seg.cycles_of(leg)]
    if not cycles:
        raise ValueError("log_gait_features: the log has no complete gait "
                         "cycle after the discarded start")
    v = np.gradient(hq, t, axis=0)
    a = np.gradient(v, t, axis=0)
    hips, knees, fr, acc = [], [], [], []
    speed = {j: 0.0 for j in ("hip", "knee", "ankle")}
    for leg, c in cycles:
        cols = {j: human_column(leg, j, hq.shape[1]) for j in speed}
        hips.append(normalized_cycle(np.degrees(hq[:, cols["hip"]]), c, N_POINTS))
        knees.append(normalized_cycle(-np.degrees(hq[:, cols["knee"]]), c, N_POINTS))
        fr.append(c.stance_fraction())
        for j, col in cols.items():
            speed[j] = max(speed[j], float(np.max(np.abs(v[c.whole, col]))))
        acc.append(np.abs(a[c.swing, cols["hip"]]))
    phi = np.linspace(0.0, 1.0, N_POINTS)
    return gait_features(phi, np.mean(hips, axis=0), np.mean(knees, axis=0),
                         float(np.mean(fr)), peak_speed=speed,
                         swing_hip_acc=float(np.mean(np.concatenate(acc))),
                         n_cycles=len(cycles))

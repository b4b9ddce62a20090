"""Synthetic trial logs with exactly known events and per-phase means.

For the analysis tests and ``exo-drake experiment --synthetic``; no physics.
A phase of ``n`` samples with level ``L`` carries ``x_i = L (1 + 0.5 sin(2π i / n))``
(mean |x| exactly ``L``); a stance GRF is ``W (0.3 + 0.7 sin(π i / n))``,
0 in swing; the right leg lags the left by half a cycle.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from exo_drake.logs.log_schema import JOINT_COLUMNS, LEGS, MOTOR_COLUMNS
from exo_drake.ports import GaitState

PH = ("stance", "swing")


@dc.dataclass
class Levels:
    """Per-(joint, phase) levels [Nm] of the synthetic signals; a dict
    ``{"hip": (stance, swing), "knee": (stance, swing)}`` each.

    ``tau_true``: mean |τ_int,true|. ``est_error``: mean |estimate − true|
    (same sign as the truth, so mean |estimate| = true + error).
    ``desired``: mean |τ_int*| (sign opposite to the truth, so mean
    |true − desired| = true + desired). ``human``: mean |person torque|,
    also used for the ankle (the knee's level).
    """

    tau_true: dict = dc.field(default_factory=lambda: {
        "hip": (8.0, 5.0), "knee": (6.0, 3.0)})
    est_error: dict = dc.field(default_factory=lambda: {
        "hip": (1.0, 0.5), "knee": (0.8, 0.4)})
    desired: dict = dc.field(default_factory=lambda: {
        "hip": (0.0, 0.0), "knee": (0.0, 0.0)})
    human: dict = dc.field(default_factory=lambda: {
        "hip": (30.0, 10.0), "knee": (20.0, 8.0)})


@dc.dataclass
class SyntheticTruth:
    """What a correct analysis must find in a :func:`synthetic_log`."""

    heel_strikes: dict[str, np.ndarray]
    toe_offs: dict[str, np.ndarray]
    cycle_len: int
    stance_len: int
    levels: Levels

    def phase_mean(self, quantity: str, joint: str, phase: str) -> float:
        """Exact per-cycle mean |.| [Nm] of ``quantity`` for ``phase``."""
        lv = getattr(self.levels, quantity)[joint]
        st, sw = lv
        if phase == "stance":
            return st
        if phase == "swing":
            return sw
        n_sw = self.cycle_len - self.stance_len
        return (self.stance_len * st + n_sw * sw) / self.cycle_len


def synthetic_log(*, duration: float = 20.0, step_time: float = 1.5,
                  stance_fraction: float = 0.6, rate: float = 1.0 / 0.003,
                  body_weight_n: float = 900.0, grf_noise_n: float = 0.0,
                  levels: Levels | None = None, first_heel_strike_s: float = 0.4,
                  smooth_loading: bool = False,
                  seed: int = 0) -> tuple[dict[str, np.ndarray], SyntheticTruth]:
    """A schema-valid log (``log_schema``) and its :class:`SyntheticTruth`.

    ``smooth_loading=True`` replaces the 30 % impact step by linear 60 ms
    loading and unloading ramps (the first stance sample carries 1/20 of
    the load), the hard case for event timing.
    """
    lv = levels or Levels()
    rng = np.random.default_rng(seed)
    n = int(round(duration * rate))
    idx = np.arange(n)
    t = idx / rate
    cycle_len = int(round(2 * step_time * rate))
    stance_len = int(round(stance_fraction * cycle_len))
    swing_len = cycle_len - stance_len
    s0 = int(round(first_heel_strike_s * rate))
    offs = {"left": s0, "right": s0 + cycle_len // 2}
    log: dict[str, np.ndarray] = {k: np.zeros((n, c)) for k, c in (
        ("q", 5), ("v", 5), ("grf_left", 2), ("grf_right", 2),
        ("tau_int_true", 5), ("tau_int_estimate", 5), ("tau_int_desired", 5),
        ("motor_torque", 4), ("human_joint_torque", 6))}
    hs, to, contact = {}, {}, {}
    for leg in LEGS:
        p = (idx - offs[leg]) % cycle_len
        stance = p < stance_len
        contact[leg] = stance
        local = np.where(stance, p, p - stance_len)
        length = np.where(stance, stance_len, swing_len)
        wave = 1.0 + 0.5 * np.sin(2 * np.pi * local / length)
        # Events: first sample of each contact / first sample after it. A
        # contact already running at sample 0 has no heel strike.
        d = np.diff(stance.astype(np.int8))
        hs[leg] = np.flatnonzero(d == 1) + 1
        to[leg] = np.flatnonzero(d == -1) + 1
        hump = np.sin(np.pi * local / stance_len)
        fz = body_weight_n * (0.3 + 0.7 * hump)
        if smooth_loading:  # linear loading / unloading ramps of 60 ms
            n_ramp = max(1, int(round(0.06 * rate)))
            fz = fz * np.minimum(1.0, np.minimum(local + 1, stance_len - local)
                                 / n_ramp)
        fz = np.where(stance, fz, 0.0)
        fz = fz + grf_noise_n * rng.standard_normal(n)
        grf = log[f"grf_{leg}"]
        grf[:, 1] = fz
        grf[:, 0] = np.where(stance, 0.1 * fz * np.cos(np.pi * local / stance_len), 0.0)
        phase_level = lambda d, j: np.where(stance, d[j][0], d[j][1])  # noqa: E731
        for j in ("hip", "knee"):
            c = JOINT_COLUMNS[leg][j]
            sign = 1.0 if j == "hip" else -1.0
            true = sign * phase_level(lv.tau_true, j) * wave
            log["tau_int_true"][:, c] = true
            log["tau_int_estimate"][:, c] = true + sign * phase_level(lv.est_error, j) * wave
            log["tau_int_desired"][:, c] = -sign * phase_level(lv.desired, j) * wave
            log["motor_torque"][:, MOTOR_COLUMNS[leg][j]] = 2.0 * true
        phi = 2 * np.pi * p / cycle_len
        w = 2 * np.pi / (cycle_len / rate)
        ch, ck = JOINT_COLUMNS[leg]["hip"], JOINT_COLUMNS[leg]["knee"]
        log["q"][:, ch] = 0.1 + 0.35 * np.cos(phi)
        log["v"][:, ch] = -0.35 * w * np.sin(phi)
        log["q"][:, ck] = -0.5 + 0.5 * np.cos(phi - 0.5)
        log["v"][:, ck] = -0.5 * w * np.sin(phi - 0.5)
        base = 0 if leg == "left" else 3
        for jj, j in enumerate(("hip", "knee", "ankle")):
            src = "knee" if j == "ankle" else j
            log["human_joint_torque"][:, base + jj] = phase_level(lv.human, src) * wave
    log["t"] = t
    fl, fr = log["grf_left"][:, 1], log["grf_right"][:, 1]
    tot = np.clip(fl, 0, None) + np.clip(fr, 0, None)
    log["alpha"] = np.where(tot > 1e-9, np.clip(fl, 0, None) / np.where(tot > 1e-9, tot, 1.0), 0.5)
    gs = np.full(n, float(GaitState.FLIGHT))
    gs[contact["left"] & ~contact["right"]] = GaitState.LEFT_STANCE
    gs[contact["right"] & ~contact["left"]] = GaitState.RIGHT_STANCE
    gs[contact["left"] & contact["right"]] = GaitState.DOUBLE_STANCE
    log["gait_state"] = gs
    log["fault"] = np.zeros(n)
    truth = SyntheticTruth(hs, to, cycle_len, stance_len, lv)
    return log, truth

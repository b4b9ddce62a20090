"""The simulated person's reference motion: slow treadmill walking (or a
standing posture), designed from kinematics so the stance foot cannot slide.

Treadmill equivalence. On the treadmill the hip stays put and the belt (with
the stance foot) moves backward at the belt speed v. Seen from the belt, the
hip moves forward at v over a fixed floor. The two are the same motion in
frames that differ by a constant velocity (a Galilean change of frame, no
acceleration), so the dynamics are identical; we simulate the second: fixed
ground, hip (on the hand rails) moving forward at v = speed_kmh / 3.6.

Construction (one stride T = 2 step_time; left heel strike at t = 0, right
heel strike at t = step_time, 40 bpm metronome -> step_time 1.5 s, Section
IV-A):

1. Foot trajectories in the world. Stance uses the three rockers of normal
   gait (Perry & Burnfield, *Gait Analysis*, 2nd ed., 2010): heel rocker
   (foot pivots about the fixed heel point from the heel-strike pitch to
   flat), foot flat (fixed), forefoot rocker (foot pivots about the fixed
   ball point until toe-off). Every pivot point is fixed on the ground, so
   the stance foot does not slide by construction. Swing moves the ankle and
   the foot pitch from the toe-off state (push-off still turning the foot)
   to the next heel-strike pose with quintic Hermite profiles plus an
   early-swing clearance bump; the heel comes down at ``heel_strike_speed``
   and stops on the ground (a small velocity step: the heel strike).
   Elsewhere the trajectory is C2.
2. Hip height. The highest hip allowed by both legs (each knee flexed at
   least ``min_knee_flexion_deg``) is computed along the stride; the hip
   height is the Fourier series (period step_time, ``height_harmonics``
   terms) with the largest mean that stays ``hip_height_margin`` below it
   (a small linear programme). The horizontal offset of the hip relative to
   the feet maximises the lowest allowed height.
3. Joint angles by planar two-link inverse kinematics (knee forward), in the
   X2 signs of DESIGN.md: hip = thigh - trunk, knee = shank - thigh (<= 0),
   ankle = foot - shank (positive = dorsiflexion).
4. A zero-phase Gaussian smoothing (sigma ``smoothing_time``, 10 ms)
   spreads the heel-strike velocity step; q, v, v̇ come from a periodic
   cubic spline through the smoothed samples.

Design parameters live in ``models/gait_reference.yaml``; their values are
chosen to match the qualitative changes reported for very slow walking
(longer double support, smaller knee flexion in loading and swing, smaller
heel-strike and push-off foot angles: Koopman et al., J. Biomech. 47:1447,
2014, 0.5-5 km/h; Smith, Lemaire & Nantel, PLoS ONE 13:e0203934, 2018,
0.2-0.8 m/s; Wu et al., Sci. Rep. 9:18079, 2019, 0.1-0.6 m/s). They are
not digitised from those papers. Step length is fixed by the experiment
(v x step_time = 0.46 m at 1.1 km/h and 40 bpm) and the segment lengths; the
hip and knee ranges follow from it.

Person coordinates (9, the order of the person's actuators):
``[pelvis_x, pelvis_z, trunk_pitch, left_hip, left_knee, left_ankle,
right_hip, right_knee, right_ankle]``; pelvis = the hip-axis point, trunk
pitch positive = reclining (the exo's θ0 sign).
"""


import dataclasses as dc
import math
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import linprog

from exo_drake.params import MODELS_DIR
from exo_drake.station.anthropometry import Anthropometry

DEFAULT_GAIT_FILE = MODELS_DIR / "gait_reference.yaml"
PERSON_COORDS = ("pelvis_x", "pelvis_z", "trunk_pitch",
                 "left_hip", "left_knee", "left_ankle",
                 "right_hip", "right_knee", "right_ankle")
MOTIONS = ("walk", "stand", "stand_left")


class GaitError(ValueError):
    """The gait design is infeasible or a design parameter is out of range."""


@dc.dataclass
class GaitDesign:
    """Kinematic design parameters (fractions are of the gait cycle, which
    starts at the heel strike of the leg)."""

    stance_fraction: float = 0.68       # toe-off
    foot_flat_fraction: float = 0.07    # end of the heel rocker
    heel_off_fraction: float = 0.40     # start of the forefoot rocker
    heel_strike_foot_pitch_deg: float = 8.0   # toes up at heel strike
    toe_off_foot_pitch_deg: float = -40.0     # heel up at toe-off
    toe_off_pitch_rate: float = 1.5     # end slope of the forefoot-rocker profile
    swing_clearance: float = 0.040      # m, ankle lift added in early swing
    heel_strike_speed: float = 0.05     # m/s, heel descent at contact
    min_knee_flexion_deg: float = 5.0   # stance knee never straighter
    hip_height_margin: float = 0.002    # m below the reachable height
    height_harmonics: int = 4
    trunk_pitch_deg: float = 0.0        # upright (hands on the rails)
    samples_per_stride: int = 1200
    smoothing_time: float = 0.01        # s, Gaussian sigma on the samples
    # Standing postures ("stand", "stand_left").
    stand_knee_flexion_deg: float = 5.0
    stand_ankle_behind_hip: float = 0.0   # m, stance ankle behind the hip
    stand_lifted_hip_deg: float = 25.0
    stand_lifted_knee_deg: float = -45.0


def load_gait_design(path: str | Path | None = None) -> GaitDesign:
    path = Path(path) if path else DEFAULT_GAIT_FILE
    if not path.is_file():
        raise GaitError(f"gait reference file: {path} does not exist")
    d = yaml_load_typed(schema=GaitDesign, filename=str(path),
                        defaults=GaitDesign())
    validate_design(d)
    return d


def validate_design(d: GaitDesign) -> GaitDesign:
    def chk(ok, field, msg):
        if not ok:
            raise GaitError(f"gait.{field}: {msg}")
    chk(0.5 < d.stance_fraction < 0.9, "stance_fraction",
        f"must be in (0.5, 0.9), got {d.stance_fraction}")
    chk(0 < d.foot_flat_fraction < d.heel_off_fraction < d.stance_fraction,
        "heel_off_fraction", "need 0 < foot_flat < heel_off < stance_fraction")
    chk(0 <= d.heel_strike_foot_pitch_deg <= 30, "heel_strike_foot_pitch_deg",
        "must be in [0, 30] deg")
    chk(-60 <= d.toe_off_foot_pitch_deg <= 0, "toe_off_foot_pitch_deg",
        "must be in [-60, 0] deg")
    chk(0 <= d.toe_off_pitch_rate <= 2.5, "toe_off_pitch_rate",
        "must be in [0, 2.5] (monotonic profile)")
    chk(0 <= d.heel_strike_speed <= 1.0, "heel_strike_speed",
        "must be in [0, 1] m/s")
    chk(0 <= d.swing_clearance <= 0.2, "swing_clearance", "must be in [0, 0.2] m")
    chk(0 < d.min_knee_flexion_deg < 40, "min_knee_flexion_deg",
        "must be in (0, 40) deg")
    chk(0 <= d.hip_height_margin < 0.05, "hip_height_margin",
        "must be in [0, 0.05) m")
    chk(1 <= d.height_harmonics <= 10, "height_harmonics", "must be in [1, 10]")
    chk(abs(d.trunk_pitch_deg) <= 30, "trunk_pitch_deg", "must be in [-30, 30]")
    chk(0 <= d.smoothing_time <= 0.05, "smoothing_time", "must be in [0, 0.05] s")
    chk(abs(d.stand_ankle_behind_hip) <= 0.3, "stand_ankle_behind_hip",
        "must be in [-0.3, 0.3] m")
    chk(100 <= d.samples_per_stride <= 5000, "samples_per_stride",
        "must be in [100, 5000]")
    return d


def _s5(s):
    """Minimum-jerk blend 0 -> 1 with zero 1st and 2nd derivatives at 0, 1."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _q5(s, r):
    """Quintic 0 -> 1 on [0, 1] with zero slope and curvature at 0, slope r
    and zero curvature at 1 (r = 0 gives the minimum-jerk blend)."""
    s = np.clip(s, 0.0, 1.0)
    c3, c4, c5 = 10.0 - 4.0 * r, -15.0 + 7.0 * r, 6.0 - 3.0 * r
    return s ** 3 * (c3 + s * (c4 + s * c5))


def _hermite5(s):
    """Quintic Hermite basis for p(0), p'(0), p''(0), p(1), p'(1)
    (p''(1) = 0)."""
    s2, s3 = s * s, s ** 3
    s4, s5 = s3 * s, s3 * s2
    return (1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5,
            0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5, 10 * s3 - 15 * s4 + 6 * s5,
            -4 * s3 + 7 * s4 - 3 * s5)


def _early_bump(s):
    """0 -> 1 -> 0 bump on [0, 1] peaking at s = 3/8 (early swing, when the
    knee flexes most), zero value, slope and curvature at both ends."""
    return s ** 3 * (1.0 - s) ** 5 / ((3 / 8) ** 3 * (5 / 8) ** 5)


def _rot(psi, r):
    """Rotate the foot-frame point r = (x, z) by foot pitch psi (toes up)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([r[0] * c - r[1] * s, r[0] * s + r[1] * c], axis=-1)


def leg_ik(hip_xz: np.ndarray, ankle_xz: np.ndarray, l1: float, l2: float):
    """Planar 2-link IK, knee forward. Returns absolute thigh angle (from
    straight down, positive forward) and knee angle (<= 0). Raises GaitError
    if the ankle is out of reach."""
    d = ankle_xz - hip_xz
    dist2 = np.sum(d * d, axis=-1)
    c = (dist2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if np.any(c > 1.0 + 1e-9) or np.any(c < -1.0):
        raise GaitError("the reference puts an ankle out of the leg's reach "
                        f"(max cos(knee) = {np.max(c):.4f}); lower the hip "
                        "or shorten the step (speed_kmh x step_time)")
    knee = -np.arccos(np.clip(c, -1.0, 1.0))
    beta = np.arctan2(d[..., 0], -d[..., 1])
    thigh = beta + np.arctan2(l2 * np.sin(-knee), l1 + l2 * np.cos(knee))
    return thigh, knee


@dc.dataclass
class FootPlan:
    """Per-sample stance information of one leg."""

    ankle: np.ndarray       # (N, 2) ankle [x, z]
    pitch: np.ndarray       # (N,) foot pitch, toes up positive
    phase: np.ndarray       # (N,) gait phase of this leg in [0, 1)
    stance: np.ndarray      # (N,) bool
    support: np.ndarray     # (N, 2) [x_min, x_max] of the foot's ground
                            # contact (heel, heel-ball or ball; NaN in swing)


class GaitReference:
    """Periodic reference of the person's 9 coordinates and the designed
    foot loading, for one subject, speed and step time.

    ``evaluate(t)`` returns (q, v, vdot) at time t. ``samples()`` gives the
    stride grid used by the feed-forward design in :mod:`person`.
    """

    def __init__(self, anthro: Anthropometry, design: GaitDesign, *,
                 speed: float, step_time: float, motion: str = "walk"):
        if motion not in MOTIONS:
            raise GaitError(f"motion: must be one of {MOTIONS}, got {motion!r}")
        validate_design(design)
        self.anthro, self.design, self.motion = anthro, design, motion
        # Standing postures do not move: speed 0 (step_time only sets the
        # period of the constant reference).
        self.speed = float(speed) if motion == "walk" else 0.0
        self.step_time = float(step_time)
        self.period = 2.0 * self.step_time
        n = design.samples_per_stride
        self.t = np.arange(n) * self.period / n
        if motion == "walk":
            self._design_walk()
        else:
            self._design_stand()
        # Periodic spline over one stride (pelvis x minus the v t ramp),
        # after a zero-phase Gaussian smoothing (``smoothing_time``) that
        # spreads the heel-strike velocity step over a few milliseconds.
        q = self.q_samples.copy()
        q[:, 0] -= self.speed * self.t
        if design.smoothing_time > 0:
            sigma = design.smoothing_time / (self.period / n)
            q = gaussian_filter1d(q, sigma, axis=0, mode="wrap")
            self.q_samples = q.copy()
            self.q_samples[:, 0] += self.speed * self.t
        tt = np.append(self.t, self.period)
        qq = np.vstack([q, q[:1]])
        self._spline = CubicSpline(tt, qq, axis=0, bc_type="periodic")
        self._dspline = self._spline.derivative(1)
        self._ddspline = self._spline.derivative(2)
        self.v_samples = self._dspline(self.t)
        self.v_samples[:, 0] += self.speed
        self.vdot_samples = self._ddspline(self.t)

    # ------------------------------------------------------------------ walk
    def _foot_world(self, phi: np.ndarray, heel_strike_x: np.ndarray):
        """Ankle position, foot pitch, stance flag and ground-contact extent
        [x_min, x_max] of one leg at its phases."""
        a, d = self.anthro, self.design
        stride = self.speed * self.period
        heel = np.array([-a.heel_back, -a.ankle_height])
        ball = np.array([a.ball_forward, -a.ankle_height])
        psi_hs = math.radians(d.heel_strike_foot_pitch_deg)
        psi_to = math.radians(d.toe_off_foot_pitch_deg)
        f_ff, f_ho, f_to = (d.foot_flat_fraction, d.heel_off_fraction,
                            d.stance_fraction)
        n = len(phi)
        ankle = np.zeros((n, 2))
        pitch = np.zeros(n)
        cop = np.zeros((n, 2))
        xh = heel_strike_x
        # Heel rocker.
        m = phi < f_ff
        pitch[m] = psi_hs * (1.0 - _s5(phi[m] / f_ff))
        piv = np.stack([xh[m], np.zeros(m.sum())], axis=-1)
        ankle[m] = piv - _rot(pitch[m], heel)
        cop[m] = piv[:, :1]
        # Foot flat: contact from heel to ball.
        m = (phi >= f_ff) & (phi < f_ho)
        ankle[m] = np.stack([xh[m] + a.heel_back,
                             np.full(m.sum(), a.ankle_height)], axis=-1)
        cop[m] = np.stack([xh[m], xh[m] + a.heel_back + a.ball_forward],
                          axis=-1)
        # Forefoot rocker: pitch profile ends with slope r (push-off still
        # under way at toe-off), zero curvature.
        m = (phi >= f_ho) & (phi < f_to)
        r = d.toe_off_pitch_rate
        pitch[m] = psi_to * _q5(((phi[m] - f_ho) / (f_to - f_ho)), r)
        piv = np.stack([xh[m] + a.heel_back + a.ball_forward,
                        np.zeros(m.sum())], axis=-1)
        ankle[m] = piv - _rot(pitch[m], ball)
        cop[m] = piv[:, :1]
        # Swing: quintic Hermite from the toe-off state (position, velocity,
        # acceleration of the ankle and the foot pitch) to the heel-strike
        # pose, the heel coming straight down at ``heel_strike_speed`` (the
        # heel rocker then starts from rest: a small velocity step, a heel
        # strike), plus a clearance bump with zero end derivatives.
        m = phi >= f_to
        s = (phi[m] - f_to) / (1.0 - f_to)
        k = m.sum()
        dur_r = (f_to - f_ho) * self.period
        dur_s = (1.0 - f_to) * self.period
        psi_d = psi_to * r / dur_r          # pitch rate at toe-off [rad/s]
        # d/dt(-R(psi) ball) = -R'(psi) ball psi_d; R' = R(psi + pi/2).
        v0 = -_rot(np.full(k, psi_to + np.pi / 2), ball) * psi_d
        a0 = _rot(np.full(k, psi_to), ball) * psi_d ** 2
        p0 = (np.stack([xh[m] + a.heel_back + a.ball_forward, np.zeros(k)],
                       axis=-1) - _rot(np.full(k, psi_to), ball))
        p1 = (np.stack([xh[m] + stride, np.zeros(k)], axis=-1)
              - _rot(np.full(k, psi_hs), heel))
        v1 = np.array([0.0, -d.heel_strike_speed])
        h0, h1, h2, h3, h4 = _hermite5(s)
        ankle[m] = (h0[:, None] * p0 + h1[:, None] * v0 * dur_s
                    + h2[:, None] * a0 * dur_s ** 2 + h3[:, None] * p1
                    + h4[:, None] * v1 * dur_s)
        ankle[m, 1] += d.swing_clearance * _early_bump(s)
        pitch[m] = h0 * psi_to + h1 * psi_d * dur_s + h3 * psi_hs
        cop[m] = np.nan
        return ankle, pitch, phi < f_to, cop

    def _legs(self, t: np.ndarray, x_off: float):
        """Foot plans of both legs; the hip is at x_off + v t... expressed
        with the left heel strike at x = -x_off... (hip x = v t)."""
        stride = self.speed * self.period
        plans = []
        for shift, x0 in ((0.0, 0.0), (self.step_time, stride / 2.0)):
            tau = t - shift
            phi = np.mod(tau / self.period, 1.0)
            k = np.floor(tau / self.period)
            xh = x0 + k * stride - x_off
            ankle, pitch, stance, sup = self._foot_world(phi, xh)
            plans.append(FootPlan(ankle, pitch, phi, stance, sup))
        return plans

    def _reach_height(self, t, x_off):
        a, d = self.anthro, self.design
        l1, l2 = a.thigh.length, a.shank.length
        kmin = math.radians(d.min_knee_flexion_deg)
        lmax = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(kmin))
        hx = self.speed * t
        best = np.full(len(t), np.inf)
        for p in self._legs(t, x_off):
            dx = hx - p.ankle[:, 0]
            h = p.ankle[:, 1] + np.sqrt(np.maximum(lmax ** 2 - dx ** 2, 0.0))
            h = np.where(np.abs(dx) < lmax, h, -np.inf)
            best = np.minimum(best, h)  # swing legs must reach too
        return best

    def _design_walk(self):
        from scipy.optimize import minimize_scalar
        a, d = self.anthro, self.design
        t = self.t
        stride = self.speed * self.period
        step = stride / 2.0
        if step > 0.8 * (a.thigh.length + a.shank.length):
            raise GaitError(
                f"speed_kmh/step_time: step length {step:.3f} m exceeds 0.8 "
                "leg lengths; lower the speed or the step time")
        res = minimize_scalar(lambda x: -np.min(self._reach_height(t, x)),
                              bounds=(-0.5 * stride, 0.5 * stride),
                              method="bounded", options={"xatol": 1e-5})
        x_off = float(res.x)
        reach = self._reach_height(t, x_off)
        if not np.all(np.isfinite(reach)) or np.min(reach) < 0.5 * (
                a.thigh.length + a.shank.length):
            raise GaitError("speed_kmh/step_time: no hip height lets both "
                            "stance legs reach the ground; shorten the step")
        # Fourier hip height below reach - margin, largest mean (LP).
        nh = d.height_harmonics
        w = 2 * np.pi / self.step_time
        basis = [np.ones_like(t)]
        for k in range(1, nh + 1):
            basis += [np.cos(k * w * t), np.sin(k * w * t)]
        B = np.stack(basis, axis=1)
        bound = reach - d.hip_height_margin
        c = np.zeros(B.shape[1])
        c[0] = -1.0
        lim = 0.05  # m, bound on each harmonic amplitude (keeps the LP bounded)
        bounds = [(None, None)] + [(-lim, lim)] * (2 * nh)
        lp = linprog(c, A_ub=B, b_ub=bound, bounds=bounds, method="highs")
        if not lp.success:
            raise GaitError(f"hip height design failed: {lp.message}")
        hip_z = B @ lp.x
        self.hip_height_coefficients = lp.x
        self.x_offset = x_off
        legs = self._legs(t, x_off)
        hip = np.stack([self.speed * t, hip_z], axis=-1)
        trunk = math.radians(d.trunk_pitch_deg)
        q = np.zeros((len(t), 9))
        q[:, 0], q[:, 1], q[:, 2] = hip[:, 0], hip[:, 1], trunk
        for i, p in enumerate(legs):
            thigh, knee = leg_ik(hip, p.ankle, a.thigh.length, a.shank.length)
            q[:, 3 + 3 * i] = thigh - trunk
            q[:, 4 + 3 * i] = knee
            q[:, 5 + 3 * i] = p.pitch - (thigh + knee)
        self.q_samples = q
        self.legs = legs

    # ----------------------------------------------------------------- stand
    def _design_stand(self):
        a, d = self.anthro, self.design
        l1, l2 = a.thigh.length, a.shank.length
        n = len(self.t)
        trunk = math.radians(d.trunk_pitch_deg)
        kn = -math.radians(d.stand_knee_flexion_deg)
        # Stance leg(s): ankle ``stand_ankle_behind_hip`` behind the hip, knee
        # slightly flexed, foot flat.
        leg = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(kn))
        dx = d.stand_ankle_behind_hip
        if abs(dx) >= 0.9 * leg:
            raise GaitError("gait.stand_ankle_behind_hip: too far from the hip")
        hip_z = a.ankle_height + math.sqrt(leg * leg - dx * dx)
        thigh, _ = leg_ik(np.array([0.0, hip_z]),
                          np.array([-dx, a.ankle_height]), l1, l2)
        thigh = float(thigh)
        stance_q = np.array([thigh - trunk, kn, -(thigh + kn)])
        q = np.zeros((n, 9))
        q[:, 1], q[:, 2] = hip_z, trunk
        q[:, 3:6] = stance_q
        if self.motion == "stand":
            q[:, 6:9] = stance_q
            stances = (True, True)
        else:  # stand_left: right foot lifted, sole level
            h, k = (math.radians(d.stand_lifted_hip_deg),
                    math.radians(d.stand_lifted_knee_deg))
            q[:, 6:9] = [h, k, -(trunk + h + k)]
            stances = (True, False)
        self.q_samples = q
        self.x_offset = 0.0
        self.legs = []
        for side, st in enumerate(stances):
            th = trunk + q[0, 3 + 3 * side]
            sh = th + q[0, 4 + 3 * side]
            an = np.array([l1 * math.sin(th) + l2 * math.sin(sh),
                           hip_z - l1 * math.cos(th) - l2 * math.cos(sh)])
            sup = np.tile([an[0] - a.heel_back, an[0] + a.ball_forward], (n, 1))
            self.legs.append(FootPlan(
                np.tile(an, (n, 1)), np.full(n, sh + q[0, 5 + 3 * side]),
                np.zeros(n), np.full(n, st),
                sup if st else np.full((n, 2), np.nan)))

    # ------------------------------------------------------------ evaluation
    def evaluate(self, t: float):
        """(q, v, vdot) of the 9 person coordinates at time t [s]."""
        tau = t % self.period
        q = self._spline(tau)
        v = self._dspline(tau)
        q[0] += self.speed * t
        v[0] += self.speed
        return q, v, self._ddspline(tau)

    def phase(self, t: float) -> np.ndarray:
        """Gait phase [left, right] in [0, 1) (0 = that leg's heel strike)."""
        return np.mod(np.array([t, t - self.step_time]) / self.period, 1.0)

    def in_stance(self, t: float) -> np.ndarray:
        """Reference stance flags [left, right] (1.0 = stance)."""
        if self.motion != "walk":
            return np.array([float(p.stance[0]) for p in self.legs])
        return (self.phase(t) < self.design.stance_fraction).astype(float)

"""The simulated person's reference motion: slow treadmill walking from
published kinematics (or a standing posture), stance feet that cannot slide.

Fixed ground, hip moving forward at v = speed_kmh / 3.6 (Galilean to the
treadmill). Data: the hip, knee and ankle curves of Moissenet, Leboeuf &
Armand (2019) at the scenario's Froude speed (``models/gait_reference.yaml``).
Construction per stride T = 2 step_time: 1. joint angles from the data
(knee kept ``min_knee_flexion_deg`` flexed); 2. the pelvis tilt making the
foot flat in mid-stance, three rockers; 3. the fit of
:mod:`exo_drake.station.gait_fit`; 4. Gaussian smoothing, a periodic cubic
spline. Person coordinates: ``[pelvis_x, pelvis_z, trunk_pitch, left_hip,
left_knee, left_ankle, right_hip, right_knee, right_ankle]``. Each step in
full: docs/architecture.md, "Simulation station, ...".
"""


import dataclasses as dc
import math

import numpy as np

from exo_drake.config.params import GRAVITY
from exo_drake.station.anthropometry import Anthropometry
from exo_drake.station.gait_design import (GaitDesign, GaitError, fourier,
                                           validate_design)
from exo_drake.station.periodic_smoothing import smooth_periodic
from exo_drake.station.periodic_spline import PeriodicCubicSpline
from exo_drake.station.gait_fit import (CORRECTION_HARMONICS, HIP_HARMONICS,
                                        OPT_SAMPLES, WalkFit, fit_key,
                                        fourier_basis, rot, s5, solve)

PERSON_COORDS = ("pelvis_x", "pelvis_z", "trunk_pitch",
                 "left_hip", "left_knee", "left_ankle",
                 "right_hip", "right_knee", "right_ankle")
MOTIONS = ("walk", "stand", "stand_left")
# The mid-stance window over which the foot is taken to be flat (step 2).
FLAT_WINDOW = (0.15, 0.40)
def leg_ik(hip_xz: np.ndarray, ankle_xz: np.ndarray, l1: float, l2: float):
    """Planar 2-link IK, knee forward. Returns absolute thigh angle (from
    straight down, positive forward) and knee angle (<= 0). Raises GaitError
    if the ankle is out of reach."""
    d = ankle_xz - hip_xz
    dist2 = np.sum(d * d, axis=-1)
    c = (dist2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if np.any(c > 1.0 + 1e-9) or np.any(c < -1.0):
        raise GaitError("the reference puts an ankle out of the leg's reach "
                        f"(max cos(knee) = {np.max(c):.4f}); shorten the step "
                        "(speed_kmh x step_time)")
    knee = -np.arccos(np.clip(c, -1.0, 1.0))
    beta = np.arctan2(d[..., 0], -d[..., 1])
    thigh = beta + np.arctan2(l2 * np.sin(-knee), l1 + l2 * np.cos(knee))
    return thigh, knee


def _soft_max(x, lo, width):
    """max(x, lo), smoothed over ``width`` (C1, exact away from lo)."""
    return lo + width * np.logaddexp(0.0, (x - lo) / width) - width * math.log(2.0) \
        * np.exp(-np.abs(x - lo) / width)


@dc.dataclass
class FootPlan:
    """Per-sample stance information of one leg."""

    ankle: np.ndarray       # (N, 2) ankle [x, z]
    pitch: np.ndarray       # (N,) foot pitch, toes up positive
    phase: np.ndarray       # (N,) gait phase of this leg in [0, 1)
    stance: np.ndarray      # (N,) bool
    support: np.ndarray     # (N, 2) [x_min, x_max] of the foot's ground
                            # contact (heel, heel-ball or ball; NaN in swing)


@dc.dataclass
class _LegShape:
    """One leg's angles over its cycle for a hip scale s (steps 1-2)."""

    thigh: np.ndarray       # absolute thigh angle [rad] (trunk + hip)
    knee: np.ndarray        # [rad], <= 0
    pitch: np.ndarray       # swing foot pitch (the data's) [rad]
    pitch_stance: np.ndarray  # stance foot pitch (dead band) [rad]
    tilt: float             # pelvis tilt against the trunk [rad]
    toe_off: float          # phase


class GaitReference:
    """Periodic reference of the person's 9 coordinates and the designed
    foot loading, for one subject, speed and step time.

    ``evaluate(t)`` returns (q, v, vdot) at time t. ``q_samples`` /
    ``v_samples`` / ``vdot_samples`` are the stride grid ``t`` used by the
    feed-forward design in :mod:`person`. Walking: ``stance_fraction``
    (toe-off), ``foot_flat_fraction`` and ``heel_off_fraction`` (the rocker
    boundaries), ``froude`` (and ``froude_in_range``: inside the data's
    speeds), ``pelvis_tilt`` [rad], ``stance_slip`` [m].
    """

    def __init__(self, anthro: Anthropometry, design: GaitDesign, *,
                 speed: float, step_time: float, motion: str = "walk",
                 sole_offset: float = 0.0, toe_forward: float | None = None):
        if motion not in MOTIONS:
            raise GaitError(f"motion: must be one of {MOTIONS}, got {motion!r}")
        validate_design(design)
        self.anthro, self.design, self.motion = anthro, design, motion
        # The foot rolls on the footplate's underside, ``sole_offset`` (the
        # plate thickness) below the person's sole, off its front edge
        # ``toe_forward`` ahead of the ankle (default: the ball).
        self.ankle_height = anthro.ankle_height + float(sole_offset)
        self.toe_forward = (anthro.ball_forward if toe_forward is None
                            else float(toe_forward))
        # Standing postures do not move: speed 0 (step_time only sets the
        # period of the constant reference).
        self.speed = float(speed) if motion == "walk" else 0.0
        self.step_time = float(step_time)
        self.period = 2.0 * self.step_time
        n = design.samples_per_stride
        self.t = np.arange(n) * self.period / n
        if motion == "walk":
            if not design.shapes:
                raise GaitError("gait.shapes: walking needs at least one "
                                "curve set of the data")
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
            q = smooth_periodic(q, sigma)
            self.q_samples = q.copy()
            self.q_samples[:, 0] += self.speed * self.t
        tt = np.append(self.t, self.period)
        qq = np.vstack([q, q[:1]])
        self._spline = PeriodicCubicSpline(tt, qq)
        self._dspline = self._spline.derivative(1)
        self._ddspline = self._spline.derivative(2)
        self.v_samples = self._dspline(self.t)
        self.v_samples[:, 0] += self.speed
        self.vdot_samples = self._ddspline(self.t)

    # ------------------------------------------------------------ the data
    @property
    def hip_height_nominal(self) -> float:
        """Hip (trochanter) height standing [m]: the leg length of the
        Froude speed."""
        a = self.anthro
        return a.thigh.length + a.shank.length + self.ankle_height

    def _curves(self, phi: np.ndarray):
        """Hip flexion, knee flexion, ankle dorsiflexion [deg] of the data
        at the scenario's Froude speed (linear in Froude between the stored
        sets, the end sets outside their range)."""
        shapes = self.design.shapes
        fr = np.array([s.froude for s in shapes])
        vf = self.speed / math.sqrt(GRAVITY * self.hip_height_nominal)
        self.froude = vf
        self.froude_in_range = bool(fr[0] - 1e-9 <= vf <= fr[-1] + 1e-9)
        i = int(np.clip(np.searchsorted(fr, vf) - 1, 0, max(len(fr) - 2, 0)))
        j = min(i + 1, len(fr) - 1)
        w = 0.0 if j == i else float(np.clip((vf - fr[i]) / (fr[j] - fr[i]),
                                             0.0, 1.0))
        out = []
        for name in ("hip", "knee", "ankle"):
            yi = fourier(getattr(shapes[i], name), phi)
            yj = fourier(getattr(shapes[j], name), phi)
            out.append((1.0 - w) * yi + w * yj)
        return out

    def _leg_shape(self, phi: np.ndarray) -> _LegShape:
        """Steps 1-2 on the phase grid ``phi``."""
        d = self.design
        hip_d, knee_d, ankle_d = self._curves(phi)
        kmin = d.min_knee_flexion_deg
        knee = -np.radians(_soft_max(knee_d, kmin, 1.5))
        trunk = math.radians(d.trunk_pitch_deg)
        raw = trunk + np.radians(hip_d) + knee + np.radians(ankle_d)
        flat = (phi >= FLAT_WINDOW[0]) & (phi <= FLAT_WINDOW[1])
        tilt = float(np.median(raw[flat]))
        thigh = trunk + np.radians(hip_d) - tilt
        pitch = raw - tilt
        band = math.radians(d.foot_flat_band_deg)
        # Soft shrinkage towards flat by ``band`` (the data's mid-stance
        # wobble of a few degrees becomes a nearly flat foot; the heel-strike
        # and push-off pitches lose ``band``); the same in swing, so the
        # foot's pitch is one smooth curve over the cycle.
        pitch_st = pitch * (1.0 - band / np.sqrt(pitch ** 2 + band ** 2))
        late = (phi > 0.5) & (phi < 0.95)
        k = np.flatnonzero(late)[np.argmin(pitch[late])]
        toe_off = float(phi[k])
        return _LegShape(thigh, knee, pitch, pitch_st, tilt, toe_off)

    # ---------------------------------------------------------- kinematics
    def _fk(self, thigh, knee, pitch):
        """Ankle, heel and toe pivot relative to the hip (N, 2) each."""
        a = self.anthro
        l1, l2 = a.thigh.length, a.shank.length
        shank = thigh + knee
        knee_p = l1 * np.stack([np.sin(thigh), -np.cos(thigh)], axis=-1)
        ankle = knee_p + l2 * np.stack([np.sin(shank), -np.cos(shank)], axis=-1)
        heel = ankle + rot(pitch, np.array([-a.heel_back, -self.ankle_height]))
        toe = ankle + rot(pitch, np.array([self.toe_forward,
                                            -self.ankle_height]))
        return ankle, heel, toe

    # ------------------------------------------------------------------ walk
    def _design_walk(self):
        """Steps 3-5 (module docstring): the fit of :mod:`exo_drake.station.
        gait_fit` on the data's leg shape, then the stride on the fine
        grid."""
        d, a = self.design, self.anthro
        L = self.speed * self.step_time
        if L > 0.8 * (a.thigh.length + a.shank.length):
            raise GaitError(
                f"speed_kmh/step_time: step length {L:.3f} m exceeds 0.8 "
                "leg lengths; lower the speed or the step time")
        m = OPT_SAMPLES
        phi = np.arange(m) / m
        shape = self._leg_shape(phi)
        ph_to = shape.toe_off
        if ph_to - 0.5 <= 0.02:
            raise GaitError("gait data: toe-off before mid-cycle leaves no "
                            "double support")
        stance = phi < ph_to
        flat_tol = math.radians(0.5)
        ps0 = shape.pitch_stance
        on_heel = stance & (ps0 > flat_tol)
        on_toe = stance & (ps0 < -flat_tol)
        on_flat = stance & ~on_heel & ~on_toe
        heel_pts, toe_pts = on_heel | on_flat, on_toe | on_flat
        swing = ~stance
        # Swing clearance: the footplate's heel and toe at least
        # ``swing_clearance`` above the ground, ramped in over the first and
        # out over the last tenth of swing (toe-off, heel strike).
        sig_sw = np.clip((phi - ph_to) / (1.0 - ph_to), 0.0, 1.0)
        clear = d.swing_clearance * (s5(sig_sw / 0.1) - s5((sig_sw - 0.9) / 0.1))
        ank, _, _ = self._fk(shape.thigh, shape.knee, shape.pitch_stance)
        problem = WalkFit(
            phi=phi, thigh=shape.thigh, knee=shape.knee, pitch=ps0,
            speed=self.speed, period=self.period, fk=self._fk,
            lengths=(a.thigh.length, a.shank.length),
            heel=np.array([-a.heel_back, -self.ankle_height]),
            toe=np.array([self.toe_forward, -self.ankle_height]),
            heel_pts=heel_pts, toe_pts=toe_pts, swing=swing,
            clear=clear[swing], knee_min=math.radians(d.min_knee_flexion_deg),
            z0=float(np.median(-ank[stance & on_flat, 1])) + self.ankle_height)
        sol_x, ok = solve(problem, fit_key(d, a, self.speed, self.step_time,
                                           self.ankle_height, self.toe_forward))
        th, kn, ps, hx, hz, x_fp = problem.unpack(sol_x)
        _, heel, toe = self._fk(th, kn, ps)
        hip = np.stack([hx, hz], axis=-1)
        slip = max(np.max(np.abs(hip[heel_pts] + heel[heel_pts]
                                 - [x_fp, 0.0])),
                   np.max(np.abs(hip[toe_pts] + toe[toe_pts]
                                 - [x_fp + a.heel_back + self.toe_forward, 0.0])))
        if not ok or slip > 5e-3:
            raise GaitError(
                "speed_kmh/step_time: no gait near the data keeps the stance "
                f"feet in place (largest slip {1000 * slip:.1f} mm); choose a "
                "speed and step time closer to slow walking")
        self.stance_slip = float(slip)
        self.stance_fraction = ph_to
        self.pelvis_tilt = shape.tilt
        self.foot_flat_fraction = float(phi[on_flat][0]) if on_flat.any() else 0.1
        self.heel_off_fraction = float(phi[on_flat][-1]) if on_flat.any() else 0.4
        self._stride(problem, sol_x, x_fp, ph_to, flat_tol, L)

    def _stride(self, problem: WalkFit, sol_x, x_fp, ph_to, flat_tol, L):
        """The fitted stride on the fine grid: ``q_samples`` and the feet's
        plans (both legs, the right half a stride later)."""
        d, a, sl = self.design, self.anthro, problem.sl
        n = len(self.t)
        grid = np.arange(n) / n
        Bcf = fourier_basis(grid, CORRECTION_HARMONICS, 1)
        Bhf = fourier_basis(grid, HIP_HARMONICS, 2)
        shape_f = self._leg_shape(grid)
        thigh = shape_f.thigh + Bcf @ sol_x[sl["th"]]
        knee = shape_f.knee + Bcf @ sol_x[sl["kn"]]
        pitch = shape_f.pitch_stance + Bcf @ sol_x[sl["ps"]]
        hip_x = self.speed * self.t + Bhf[:, 1:] @ sol_x[sl["x"]] - x_fp
        hip_z = Bhf @ sol_x[sl["z"]]
        self.x_offset = float(-x_fp)
        trunk = math.radians(d.trunk_pitch_deg)
        q = np.zeros((n, 9))
        q[:, 0], q[:, 1], q[:, 2] = hip_x, hip_z, trunk
        hipf = np.stack([hip_x, hip_z], axis=-1)
        half = n // 2
        self.legs = []
        for side, shift in ((0, 0), (1, half)):
            k = (np.arange(n) - shift) % n
            th_, kn_, ps_ = thigh[k], knee[k], pitch[k]
            q[:, 3 + 3 * side] = th_ - trunk
            q[:, 4 + 3 * side] = kn_
            q[:, 5 + 3 * side] = ps_ - (th_ + kn_)
            ankle_rel, _, _ = self._fk(th_, kn_, ps_)
            ph = grid[k]
            st = ph < ph_to
            stride_i = np.floor((np.arange(n) - shift) / n)
            heel_x = side * L + 2 * L * stride_i
            toe_x = heel_x + a.heel_back + self.toe_forward
            ps_d = shape_f.pitch_stance[k]
            support = np.full((n, 2), np.nan)
            for mask, lo_x, hi_x in ((st & (ps_d > flat_tol), heel_x, heel_x),
                                     (st & (np.abs(ps_d) <= flat_tol),
                                      heel_x, toe_x),
                                     (st & (ps_d < -flat_tol), toe_x, toe_x)):
                support[mask] = np.stack([lo_x[mask], hi_x[mask]], -1)
            self.legs.append(FootPlan(hipf + ankle_rel, ps_, ph, st, support))
        self.q_samples = q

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
        hip_z = self.ankle_height + math.sqrt(leg * leg - dx * dx)
        thigh, _ = leg_ik(np.array([0.0, hip_z]),
                          np.array([-dx, self.ankle_height]), l1, l2)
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
        self.stance_fraction = 1.0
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
        return (self.phase(t) < self.stance_fraction).astype(float)

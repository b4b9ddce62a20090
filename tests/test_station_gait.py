"""The person's reference gait and feed-forward (no simulation)."""

import dataclasses as dc

import numpy as np
import pytest

from exo_drake.station.anthropometry import make_anthropometry
from exo_drake.station.gait_reference import (GaitError, GaitReference,
                                              load_gait_design, _rot)
from exo_drake.station.person import design_feedforward, load_shares

V = 1.1 / 3.6


@pytest.fixture(scope="module")
def gait():
    a = make_anthropometry(71.6, 1.74)
    return a, GaitReference(a, load_gait_design(), speed=V, step_time=1.5)


def _foot_points(a, q):
    """Heel and ball of the left foot in the world from the reference
    joint angles (planar forward kinematics written out here)."""
    th = q[:, 2] + q[:, 3]
    sh = th + q[:, 4]
    ft = sh + q[:, 5]
    hip = q[:, :2]
    knee = hip + a.thigh.length * np.stack([np.sin(th), -np.cos(th)], -1)
    ankle = knee + a.shank.length * np.stack([np.sin(sh), -np.cos(sh)], -1)
    heel = ankle + _rot(ft, np.array([-a.heel_back, -a.ankle_height]))
    ball = ankle + _rot(ft, np.array([a.ball_forward, -a.ankle_height]))
    return heel, ball


def test_stance_pivots_stay_put(gait):
    a, g = gait
    heel, ball = _foot_points(a, g.q_samples)
    phi = g.legs[0].phase
    d = g.design
    # Heel on the ground and fixed from heel strike to heel-off; ball fixed
    # from foot flat to toe-off (rockers, gait_reference.py). The 10 ms
    # smoothing of the samples moves them by well under a millimetre.
    on_heel = (phi > 0.01) & (phi < d.heel_off_fraction)
    on_ball = (phi > d.foot_flat_fraction) & (phi < d.stance_fraction - 0.01)
    assert np.ptp(heel[on_heel, 0]) < 1e-3 and np.max(np.abs(heel[on_heel, 1])) < 1e-3
    assert np.ptp(ball[on_ball, 0]) < 1e-3 and np.max(np.abs(ball[on_ball, 1])) < 1e-3
    # One step on: the next heel strike is a stride (v * 3 s = 0.917 m) ahead.
    assert g.speed * g.period == pytest.approx(0.917, abs=0.001)


def test_swing_clears_the_ground_and_respects_x2_limits(gait):
    a, g = gait
    heel, ball = _foot_points(a, g.q_samples)
    phi = g.legs[0].phase
    d = g.design
    s = (phi - d.stance_fraction) / (1 - d.stance_fraction)
    mid = (s > 0.25) & (s < 0.75)
    assert np.min(np.minimum(heel[mid, 1], ball[mid, 1])) > 0.015  # > 1.5 cm
    # X2 velocity limit 3.0 rad/s (eq. 27) at hips and knees.
    assert np.max(np.abs(g.v_samples[:, [3, 4, 6, 7]])) < 3.0
    deg = np.degrees(g.q_samples)
    # Slow-walking ranges: hip ~ +30 / -15 deg, knee peak ~ -55 deg (X2 signs:
    # flexion positive at the hip, negative at the knee).
    assert 20 < deg[:, 3].max() < 35 and -25 < deg[:, 3].min() < -5
    assert -65 < deg[:, 4].min() < -45 and deg[:, 4].max() < -5


def test_reference_is_periodic(gait):
    _, g = gait
    for t in (0.2, 1.1, 2.7):
        q0, v0, _ = g.evaluate(t)
        q1, v1, _ = g.evaluate(t + g.period)
        np.testing.assert_allclose(q1 - q0, [V * g.period] + [0] * 8, atol=1e-9)
        np.testing.assert_allclose(v1, v0, atol=1e-9)
    # Right leg = left leg half a stride later.
    q, _, _ = g.evaluate(0.4)
    qr, _, _ = g.evaluate(0.4 + g.step_time)
    np.testing.assert_allclose(qr[6:9], q[3:6], atol=1e-6)


def test_feedforward_carries_the_designed_weight(gait):
    a, g = gait
    ff = design_feedforward(g, a, hip_width=0.4, rail_weight_support=0.1)
    shares = load_shares(g)
    np.testing.assert_allclose(shares.sum(axis=1), 1.0)
    # Feet carry 90% of body weight on average (rails 10%).
    fz = ff.grf[:, :, 1].sum(axis=1)
    assert np.mean(fz) == pytest.approx(0.9 * a.total_mass * 9.81, rel=0.01)
    # The pelvis-z "rail" feed-forward is the other 10%.
    assert np.mean(ff.tau[:, 1]) == pytest.approx(0.1 * a.total_mass * 9.81,
                                                  rel=0.05)
    # Push-off: a plantar-flexing ankle torque near 1 Nm/kg in late stance.
    assert -1.6 * 71.6 < ff.tau[:, 5].min() < -0.6 * 71.6


def test_step_too_long_is_rejected():
    a = make_anthropometry(71.6, 1.74)
    with pytest.raises(GaitError, match="speed_kmh/step_time"):
        GaitReference(a, load_gait_design(), speed=3.5 / 3.6, step_time=3.0)
    with pytest.raises(GaitError, match="stance_fraction"):
        GaitReference(a, dc.replace(load_gait_design(), stance_fraction=0.95),
                      speed=V, step_time=1.5)

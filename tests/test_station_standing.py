"""Standing still in the passive (no-drive) exo, no controller: the exo's
weight shows up in the ground-truth interaction torque as Appendix C says.

The person stands on the left leg (ankle 0.10 m behind the hip, knee 5 deg
flexed), right foot lifted (hip 25 deg, knee -45 deg). With no drive
τ_joint = 0, and at rest eq. (15) gives τ_int = g_ls(q): the true cuff
torque must equal the exo's gravity torque in left-stance coordinates. We
check it against a potential-energy derivative computed here by hand
(planar forward kinematics from the left ankle, model.link_inertials masses,
left foot = ground, right foot rigid at its ankle angle), and then the two
statements of Appendix C with the simplified model of exo_drake.dynamics.whole_body.
"""

import math

import numpy as np
import pytest

from _station_sim import run_station
from exo_drake.dynamics.simplified import SimplifiedDynamics
from exo_drake.dynamics.model import link_inertials
from exo_drake.config.params import GRAVITY, JOINT_NAMES

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

STAND_GAIT = """
stand_ankle_behind_hip: 0.10
stand_knee_flexion_deg: 5.0
stand_lifted_hip_deg: 25.0
stand_lifted_knee_deg: -45.0
"""


def _rot(phi, x, z):
    """Rotation about world -y by phi, applied to the point (x, z)."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([x * c - z * s, x * s + z * c])


def exo_potential(params, q, right_ankle):
    """V(q) of the exo without its left (stance) foot, left ankle at 0."""
    g = params.geometry
    li = link_inertials(params)
    th0, lh, lk, rh, rk = q
    ls, lt = g.shank_length, g.thigh_length
    a_l = np.zeros(2)
    knee_l = a_l - _rot(th0 + lh + lk, 0, -ls)
    hip = knee_l - _rot(th0 + lh, 0, -lt)
    parts = []
    bp = li["backpack"]
    parts.append((bp.mass, hip + _rot(th0, bp.com_x, bp.com_z)))
    th, sh, ft = li["thigh"], li["shank"], li["foot"]
    parts.append((th.mass, hip + _rot(th0 + lh, th.com_x, th.com_z)))
    parts.append((sh.mass, knee_l + _rot(th0 + lh + lk, sh.com_x, sh.com_z)))
    parts.append((th.mass, hip + _rot(th0 + rh, th.com_x, th.com_z)))
    knee_r = hip + _rot(th0 + rh, 0, -lt)
    parts.append((sh.mass, knee_r + _rot(th0 + rh + rk, sh.com_x, sh.com_z)))
    ankle_r = knee_r + _rot(th0 + rh + rk, 0, -ls)
    parts.append((ft.mass, ankle_r + _rot(th0 + rh + rk + right_ankle,
                                          ft.com_x, ft.com_z)))
    return sum(m * GRAVITY * p[1] for m, p in parts), hip, knee_l


def hand_gravity(params, q, right_ankle, h=1e-6):
    out = np.zeros(5)
    for i in range(5):
        dq = np.zeros(5)
        dq[i] = h
        out[i] = (exo_potential(params, q + dq, right_ankle)[0]
                  - exo_potential(params, q - dq, right_ankle)[0]) / (2 * h)
    return out


@pytest.fixture(scope="module")
def standing(tmp_path_factory):
    gait = tmp_path_factory.mktemp("gait") / "stand.yaml"
    gait.write_text(STAND_GAIT)
    station, logs = run_station(
        ["drive=no-drive", "controller=none", "person.motion=stand_left",
         "time_step=0.0015"], duration=1.5, gait_file=str(gait))
    plant = station.plant
    x = logs["plant_state"][-1]
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, x)
    exo = station.exo
    q = np.array([exo.planar.get_rotation(ctx)] +
                 [exo.joints[j].get_angle(ctx) for j in JOINT_NAMES])
    ra = exo.joints["right_ankle"].get_angle(ctx)
    return station, logs, q, ra


def test_exo_and_person_come_to_rest(standing):
    _, logs, _, _ = standing
    v = logs["plant_state"][-1][standing[0].plant.num_positions():]
    # At rest (static test of eq. 15 needs b = 0, q̈ = 0): every rate small.
    assert np.max(np.abs(v)) < 0.01
    # Right foot lifted: only the left foot carries load, alpha = 1 (eq. 8).
    assert logs["grf_true"][-1][3] < 1.0
    assert logs["alpha_true"][-1][0] == pytest.approx(1.0)


def test_truth_is_the_exo_gravity_torque_in_left_stance(standing):
    station, logs, q, ra = standing
    tau = logs["tau_int_true"][-1]
    g_hand = hand_gravity(station.params, q, ra)
    # Static, τ_joint = 0: τ_int = g_ls (eq. 15). Tolerance: residual cuff
    # damping/settling and contact compliance, well under 0.2 Nm.
    np.testing.assert_allclose(tau, g_hand, atol=0.2)
    # Size: the backpack (10.3 kg, 0.10 m behind the hip axis) and the lifted
    # right leg (forward of the hip) dominate the backpack entry; the stance
    # hip carries everything above it 0.10 m ahead of the ankle, about
    # (10.3 + 2.84 + 1.11 + 1.25) kg * 9.81 * 0.10 m = 15 Nm plus its own leg.
    assert 12.0 < tau[1] < 25.0


def test_appendix_c_backpack_and_swing_leg_weight(standing):
    station, logs, q, ra = standing
    params = station.params
    tau = logs["tau_int_true"][-1]
    simp = SimplifiedDynamics(params)
    g_st = simp.stance(q[1:3], np.zeros(2), theta0=q[0]).g
    g_sw = simp.swing(q[3:5], np.zeros(2), theta0=q[0]).g
    # Eq. (35): the swing-leg entries equal the simplified swing model. The
    # model lumps the foot at ankle angle 0; ours hangs at its real angle.
    li = link_inertials(params)
    foot_arm = li["foot"].mass * GRAVITY * 0.1  # foot weight x 0.1 m bound
    np.testing.assert_allclose(tau[3:5], g_sw, atol=foot_arm)
    # Eq. (36): the stance entries exceed the simplified stance model by the
    # weight of backpack + swing leg (n = 1, 4, 5) acting at the stance hip
    # (hip entry) or knee (knee entry), measured from the stance ankle.
    _, hip, knee = exo_potential(params, q, ra)
    m_above = li["backpack"].mass + li["thigh"].mass + li["shank"].mass \
        + li["foot"].mass
    hand = np.array([m_above * GRAVITY * hip[0], m_above * GRAVITY * knee[0]])
    assert hand[0] == pytest.approx(15.2, abs=1.5)  # 0.10 m lever, see above
    # The simplified stance model lumps the stance foot into the shank (it is
    # on the ground here): up to one foot weight x its CoM offset apart.
    foot = li["foot"].mass * GRAVITY * li["foot"].com_x
    np.testing.assert_allclose(tau[1:3] - g_st, hand, atol=foot + 0.2)
    assert np.all(tau[1:3] - g_st > 0)  # sign: the backpack loads the stance leg

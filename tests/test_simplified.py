"""SimplifiedController (Appendix A): eq. 20, eq. 21, eq. 10 by hand."""

import dataclasses as dc

import numpy as np
import pytest

from exo_drake.control.blocks.simplified import SimplifiedController
from exo_drake.dynamics.model import link_inertials
from exo_drake.config.params import GRAVITY
from exo_drake.ports import Fault, GaitState

FL, LS, RS, DS = (GaitState.FLIGHT, GaitState.LEFT_STANCE,
                  GaitState.RIGHT_STANCE, GaitState.DOUBLE_STANCE)


@pytest.fixture(scope="module")
def ctrl(params):
    """App. A as the paper has it: without the joint-stop gate, which would
    zero the measured residual of a straight (0 deg) knee's leg."""
    return SimplifiedController(dc.replace(params, conditioning=dc.replace(
        params.conditioning, joint_stop_margin_deg=0.0)))


def hanging_leg_by_hand(params):
    """M and g of a swing leg hanging straight down (hip 0, knee 0, θ0 = 0),
    from the link inertials: a point (x, z) of a link turning about −y has
    d(x, z)/dθ = (−z, x), so M = Σ I + m (r_a · r_b) and g = dV/dθ = Σ m g x."""
    ine = link_inertials(params)
    th, sh = ine["thigh"], ine["shank_foot"]
    lt = params.geometry.thigh_length
    r1 = np.array([th.com_x, th.com_z])            # thigh CoM from the hip
    r2_hip = np.array([sh.com_x, sh.com_z - lt])   # shank+foot CoM from hip
    r2_knee = np.array([sh.com_x, sh.com_z])       # ... from the knee
    M = np.array([
        [th.inertia + th.mass * r1 @ r1 + sh.inertia + sh.mass * r2_hip @ r2_hip,
         sh.inertia + sh.mass * r2_hip @ r2_knee],
        [sh.inertia + sh.mass * r2_hip @ r2_knee,
         sh.inertia + sh.mass * r2_knee @ r2_knee]])
    g = GRAVITY * np.array([th.mass * th.com_x + sh.mass * sh.com_x,
                            sh.mass * sh.com_x])
    return M, g


def test_swing_leg_matches_hand_computation(ctrl, params):
    M, g = hanging_leg_by_hand(params)
    # Only the foot's CoM (1.25 kg, 8.834 cm ahead of the ankle) is off the
    # leg axis: 1.25 * 0.08834 * 9.81 = 1.083 Nm at hip and knee.
    np.testing.assert_allclose(g, [1.0833, 1.0833], atol=1e-4)
    q = np.array([0.0, 0.2, -0.3, 0.0, 0.0])   # right leg hangs straight
    v = np.zeros(5)
    tau_joint = np.array([1.0, -2.0, 3.0, 1.5])
    tau_des = np.array([0.0, 0.0, 0.0, 0.4, -0.2])
    tau_f = np.array([0.0, 0.0, 0.7, -0.3])
    r = ctrl.compute(q, v, tau_joint, float(LS), tau_des, tau_f, np.zeros(5))
    # eq. 20 (sign of eq. 15): τ_int = b + g − τ_joint, b = 0 at rest.
    tau_int = g - tau_joint[2:]
    np.testing.assert_allclose(r.tau_int[3:], tau_int, atol=1e-9)
    # eq. 21 with the single-stance Table IV masses thigh 0.7, shank 0.5.
    qdd = (tau_int - tau_des[3:]) / np.array([0.7, 0.5])
    np.testing.assert_allclose(r.qdd[3:], qdd, atol=1e-9)
    # eq. 10 forward model with rotor inertia 1.87 kg m² and + τ_fc.
    ir = params.drive.apparent_inertia
    tau_motor = (M + ir * np.eye(2)) @ qdd + g - tau_int + tau_f[2:]
    np.testing.assert_allclose(r.tau_motor[2:], tau_motor, atol=1e-9)
    assert r.tau_int[0] == 0.0 and r.qdd[0] == 0.0
    assert r.fault == 0
    # With the default 0.3 deg joint-stop gate the straight right knee is at
    # its stop: that leg's measured residual is zero, τ_int used = b + g
    # (eq. 20 with τ_joint dropped), q̈ = (g − τ_des) / m_virt; the
    # diagnostic estimate stays eq. 20.
    gated = SimplifiedController(params).compute(
        q, v, tau_joint, float(LS), tau_des, tau_f, np.zeros(5))
    np.testing.assert_allclose(gated.tau_int[3:], tau_int, atol=1e-9)
    np.testing.assert_allclose(gated.qdd[3:], (g - tau_des[3:])
                               / np.array([0.7, 0.5]), atol=1e-9)
    np.testing.assert_allclose(gated.qdd[1:3], r.qdd[1:3], atol=1e-12)


def test_leg_phases_select_stance_or_swing_model(ctrl, params):
    simp = ctrl.simplified_dynamics
    q = np.array([0.1, 0.4, -0.5, -0.1, -0.2])
    v = np.array([0.2, 0.5, -0.4, 0.3, 0.1])
    tj = np.array([2.0, 1.0, -1.0, 0.5])
    z5, z4 = np.zeros(5), np.zeros(4)
    for state, (left_st, right_st) in ((LS, (1, 0)), (RS, (0, 1)),
                                       (DS, (1, 1)), (FL, (0, 0))):
        r = ctrl.compute(q, v, tj, float(state), z5, z4, z5)
        for (sl, tl), stance in ((((1, 3), (0, 2)), left_st),
                                 (((3, 5), (2, 4)), right_st)):
            f = simp.stance if stance else simp.swing
            d = f(q[sl[0]:sl[1]], v[sl[0]:sl[1]], q[0])
            np.testing.assert_allclose(r.tau_int[sl[0]:sl[1]],
                                       d.b + d.g - tj[tl[0]:tl[1]], atol=1e-9)
        # Double stance and flight use the double-stance masses (1.2, 0.87).
        m = (0.7, 0.5) if state in (LS, RS) else (1.2, 0.87)
        np.testing.assert_allclose(r.qdd[1:3], r.tau_int[1:3] / np.array(m))


def test_torque_and_power_clip(ctrl):
    q = np.zeros(5)
    v = np.array([0.0, 0.0, 2.0, 0.0, 0.0])
    # Huge measured torques -> a command far beyond the limits.
    r = ctrl.compute(q, v, np.array([-200.0, -200.0, 0.0, 0.0]), float(RS),
                     np.zeros(5), np.zeros(4), np.zeros(5))
    assert abs(r.tau_motor[0]) == pytest.approx(80.0)
    assert abs(r.tau_motor[1]) == pytest.approx(50.0)  # 100 W / 2 rad/s
    assert r.fault & Fault.COMMAND_CLIPPED


def test_invalid_inputs(ctrl):
    last = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    r = ctrl.compute(np.r_[np.nan, np.zeros(4)], np.zeros(5), np.zeros(4),
                     float(DS), np.zeros(5), np.zeros(4), last)
    np.testing.assert_array_equal(r.tau_motor, np.zeros(4))
    np.testing.assert_array_equal(r.tau_int, last)
    assert r.fault == Fault.SENSOR_INVALID
    r = ctrl.compute(np.zeros(5), np.zeros(5), [np.nan, 0.0, 0.0, 0.0],
                     float(DS), np.zeros(5), np.zeros(4), last)
    np.testing.assert_array_equal(r.tau_int[1:3], last[1:3])  # left held
    assert np.isfinite(r.tau_motor).all()
    assert r.fault == Fault.SENSOR_INVALID


def test_leaf_system_ports_and_update(ctrl, params):
    ctx = ctrl.CreateDefaultContext()
    vals = {"q": np.array([0.0, 0.2, -0.3, 0.0, 0.0]), "v": np.zeros(5),
            "joint_torque_measured": np.array([1.0, -2.0, 3.0, 1.5]),
            "gait_state": [float(LS)], "tau_int_desired": np.zeros(5),
            "tau_friction": np.zeros(4)}
    for name, val in vals.items():
        ctrl.GetInputPort(name).FixValue(ctx, val)
    est = ctrl.GetOutputPort("tau_int_estimate").Eval(ctx).copy()
    # Command is held state: zero until the first periodic update.
    np.testing.assert_array_equal(
        ctrl.GetOutputPort("motor_torque").Eval(ctx), np.zeros(4))
    ctx.SetDiscreteState(ctrl.EvalUniquePeriodicDiscreteUpdate(ctx))
    r = ctrl.compute(vals["q"], vals["v"], vals["joint_torque_measured"],
                     float(LS), np.zeros(5), np.zeros(4), np.zeros(5))
    np.testing.assert_allclose(est, r.tau_int)
    np.testing.assert_allclose(ctrl.GetOutputPort("motor_torque").Eval(ctx),
                               r.tau_motor)
    np.testing.assert_allclose(ctrl.GetOutputPort("qdd_command").Eval(ctx),
                               r.qdd)
    assert ctrl.GetOutputPort("fault").Eval(ctx)[0] == 0.0

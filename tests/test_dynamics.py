"""Whole-body and simplified dynamics against physics (issue: foundation)."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from scipy.linalg import null_space

from exo_drake.dynamics.whole_body import WholeBodyDynamics, blend
from exo_drake.dynamics.simplified import SimplifiedDynamics
from exo_drake.dynamics.kernels import planar_flight
from exo_drake.reference.dynamics import (stance_all_flight,
                                          stance_all_reference)
from exo_drake.config.params import GRAVITY
from conftest import random_posture

SIDES = ("left", "right")


def test_mass_matrices_symmetric_positive_definite(wbd, params, rng):
    simp = SimplifiedDynamics(params)
    for q in random_posture(rng, params, 40):
        v = rng.normal(size=5)
        mats = [wbd.stance(s, q, v).M for s in SIDES]
        mats.append(wbd.flight(np.r_[0.1, 0.9, q], np.r_[0.0, 0.0, v]).M)
        mats += [simp.stance(q[1:3], v[1:3], q[0]).M,
                 simp.swing(q[3:5], v[3:5], q[0]).M]
        for M in mats:
            np.testing.assert_array_equal(M, M.T)
            # Smallest eigenvalue stays well above zero: the lightest link
            # (shank+foot, 2.36 kg, ~0.05 kg m^2) bounds it from below.
            assert np.linalg.eigvalsh(M).min() > 1e-3


def _potential(wbd, side, q):
    m = wbd.stance_model(side)
    m.set_state(q, np.zeros(5))
    return m.plant.CalcPotentialEnergy(m.context)


@pytest.mark.parametrize("side", SIDES)
def test_gravity_is_gradient_of_potential_energy(wbd, params, rng, side):
    # g(q) = dV/dq (paper sign: g on the left-hand side of the EOM).
    h = 1e-6
    for q in random_posture(rng, params, 10):
        grad = np.array([(_potential(wbd, side, q + h * e)
                          - _potential(wbd, side, q - h * e)) / (2 * h)
                         for e in np.eye(5)])
        np.testing.assert_allclose(wbd.stance(side, q, np.zeros(5)).g, grad,
                                   atol=1e-6)


def test_flight_gravity_is_weight_on_vertical_coordinate(wbd):
    # Only z0 carries the total weight: 20.7 kg * 9.81 = 203.07 N.
    g = wbd.flight(np.zeros(7), np.zeros(7)).g
    assert g[1] == pytest.approx(20.7 * GRAVITY)
    assert g[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("side", SIDES)
def test_bias_is_christoffel_form_of_mass_matrix(wbd, params, rng, side):
    # b_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) v_j v_k, and b(q, 0) = 0.
    h = 1e-6
    for q in random_posture(rng, params, 5):
        v = rng.normal(size=5)
        np.testing.assert_allclose(wbd.stance(side, q, np.zeros(5)).b, 0.0,
                                   atol=1e-12)
        dM = np.array([(wbd.stance(side, q + h * e, v).M
                        - wbd.stance(side, q - h * e, v).M) / (2 * h)
                       for e in np.eye(5)])  # dM[k] = dM/dq_k
        b = (np.einsum("kij,j,k->i", dM, v, v)
             - 0.5 * np.einsum("ijk,j,k->i", dM, v, v))
        np.testing.assert_allclose(wbd.stance(side, q, v).b, b, atol=1e-6)


@pytest.mark.parametrize("side", SIDES)
def test_stance_equals_flight_projected_through_ankle_constraint(
        wbd, params, rng, side):
    # Hip position = ankle - r(q), so q_fly = T q + const with
    # T = [-J_theta; I]; M_s = T' M_f T, g_s = T' g_f and
    # b_s = T' (b_f + M_f a), a = [-Jdot v; 0] the hip bias acceleration.
    h = 1e-6
    for q in random_posture(rng, params, 5):
        v = rng.normal(size=5)
        hip = -wbd.ankle_position(side, q)
        q_fly = np.r_[hip, q]
        J = wbd.flight_ankle_jacobian(side, q_fly)[:, 2:]
        T = np.vstack([-J, np.eye(5)])
        v_fly = T @ v
        Jd_v = (wbd.flight_ankle_jacobian(side, q_fly + h * v_fly)
                - wbd.flight_ankle_jacobian(side, q_fly - h * v_fly)) / (2 * h) @ v_fly
        f = wbd.flight(q_fly, v_fly)
        s = wbd.stance(side, q, v)
        np.testing.assert_allclose(s.M, T.T @ f.M @ T, atol=1e-9)
        np.testing.assert_allclose(s.g, T.T @ f.g, atol=1e-9)
        a = np.r_[-Jd_v, np.zeros(5)]
        np.testing.assert_allclose(s.b, T.T @ (f.b + f.M @ a), atol=1e-5)


def test_free_ankle_jacobian_matches_finite_difference(wbd, params, rng):
    # In the left-stance model the right ankle is the free one (eq. 16).
    h = 1e-6
    for q in random_posture(rng, params, 5):
        def right_ankle_world(q):
            return wbd.ankle_position("right", q) - wbd.ankle_position("left", q)
        fd = np.column_stack([(right_ankle_world(q + h * e)
                               - right_ankle_world(q - h * e)) / (2 * h)
                              for e in np.eye(5)])
        np.testing.assert_allclose(wbd.free_ankle_jacobian("left", q), fd,
                                   atol=1e-7)
        np.testing.assert_allclose(wbd.free_ankle_jacobian("right", q), -fd,
                                   atol=1e-7)


def test_appendix_c_swing_gravity_equals_simplified(wbd, params, rng):
    # Eq. 35: g_ls[RH, RK] = g_sw(right leg) and g_rs[LH, LK] = g_sw(left).
    simp = SimplifiedDynamics(params)
    for q in random_posture(rng, params, 10):
        z = np.zeros(5)
        np.testing.assert_allclose(wbd.stance("left", q, z).g[3:5],
                                   simp.swing(q[3:5], [0, 0], q[0]).g, atol=1e-10)
        np.testing.assert_allclose(wbd.stance("right", q, z).g[1:3],
                                   simp.swing(q[1:3], [0, 0], q[0]).g, atol=1e-10)


def test_appendix_c_stance_rows_differ_by_backpack_and_swing_weight(
        wbd, params, rng):
    # Eq. 36: g_ls[LH, LK] - g_st = -sum_{n in backpack, swing thigh, swing
    # shank} J_y^n[LH, LK]' m_n g, with J_y^n the CoM height Jacobians.
    simp = SimplifiedDynamics(params)
    model = wbd.stance_model("left")
    pl = model.plant
    for q in random_posture(rng, params, 10):
        model.set_state(q, np.zeros(5))
        term = np.zeros(2)
        for name in ("backpack", "swing_thigh", "swing_shank"):
            body = model.bodies[name]
            com = body.default_com()
            J = pl.CalcJacobianTranslationalVelocity(
                model.context, JacobianWrtVariable.kV, body.body_frame(), com,
                pl.world_frame(), pl.world_frame())[2] @ model.P
            term -= -J[1:3] * body.default_mass() * GRAVITY
        diff = (wbd.stance("left", q, np.zeros(5)).g[1:3]
                - simp.stance(q[1:3], [0, 0], q[0]).g)
        np.testing.assert_allclose(diff, term, atol=1e-9)
    # By hand: backpack and swing leg (10.3 + 2.84 + 2.36 = 15.5 kg) ride on
    # the stance hip, whose height is L_s cos a + L_t cos t (a = θ0+θ1+θ2,
    # t = θ0+θ1), so the eq. 36 term (paper sign: g_row = dV/dq = m g dz/dq)
    # is -15.5 g [L_s sin a + L_t sin t, L_s sin a]. At θ1 = 0.2, θ2 = -0.4
    # (shank leaning back): [+0.3021, +12.083] Nm.
    q = np.array([0.0, 0.2, -0.4, 0.3, -0.2])
    diff = (wbd.stance("left", q, np.zeros(5)).g[1:3]
            - simp.stance(q[1:3], [0, 0], q[0]).g)
    a, t = -0.2, 0.2
    by_hand = -15.5 * GRAVITY * np.array([0.40 * np.sin(a) + 0.39 * np.sin(t),
                                         0.40 * np.sin(a)])
    np.testing.assert_allclose(diff, by_hand, atol=1e-9)
    np.testing.assert_allclose(by_hand, [0.3021, 12.083], atol=1e-3)


def test_appendix_d_double_stance_is_consistent(wbd, params, rng):
    # Eq. 38: H' X_ds = H' X_ls = H' X_rs, H spanning motions that keep both
    # ankles fixed (J H = 0). At v = 0 the identity holds for M q̈ and g
    # separately; with v != 0 for M q̈ + b (the split of the constraint
    # bias acceleration between M q̈ and b differs between the models).
    for q in random_posture(rng, params, 6):
        J = wbd.free_ankle_jacobian("left", q)
        H = null_space(J)
        assert H.shape == (5, 3)
        ls0, rs0 = wbd.stance("left", q, np.zeros(5)), wbd.stance("right", q, np.zeros(5))
        qdd = H @ rng.normal(size=3)  # J q̈ = 0 at v = 0
        for alpha in (0.0, 0.3, 0.77, 1.0):
            ds = blend(alpha, ls0, rs0)
            for X in ((lambda d: d.M @ qdd), (lambda d: d.g)):
                np.testing.assert_allclose(H.T @ X(ds), H.T @ X(ls0), atol=1e-9)
                np.testing.assert_allclose(H.T @ X(ds), H.T @ X(rs0), atol=1e-9)
        # Moving: v in null(J), q̈ with J q̈ + Jdot v = 0.
        v = H @ rng.normal(size=3)
        h = 1e-6
        Jd_v = (wbd.free_ankle_jacobian("left", q + h * v)
                - wbd.free_ankle_jacobian("left", q - h * v)) / (2 * h) @ v
        qdd = H @ rng.normal(size=3) - np.linalg.pinv(J) @ Jd_v
        ls, rs = wbd.stance("left", q, v), wbd.stance("right", q, v)
        for alpha in (0.2, 0.6):
            ds = wbd.double_stance(alpha, q, v)
            lhs = H.T @ (ds.M @ qdd + ds.b)
            np.testing.assert_allclose(lhs, H.T @ (ls.M @ qdd + ls.b), atol=1e-5)
            np.testing.assert_allclose(lhs, H.T @ (rs.M @ qdd + rs.b), atol=1e-5)


def test_double_stance_limits_and_bad_alpha(wbd, rng, params):
    q = random_posture(rng, params)[0]
    v = rng.normal(size=5)
    for alpha, side in ((1.0, "left"), (0.0, "right")):
        ds, s = wbd.double_stance(alpha, q, v), wbd.stance(side, q, v)
        np.testing.assert_array_equal(ds.M, s.M)
    with pytest.raises(ValueError, match="alpha"):
        wbd.double_stance(1.2, q, v)
    with pytest.raises(ValueError, match="side"):
        wbd.stance("middle", q, v)
    with pytest.raises(ValueError, match="q: expected 5"):
        wbd.stance("left", q[:4], v)


def test_fast_stance_all_equals_the_two_stance_plants(wbd, rng, params):
    # stance_all evaluates the flight plant ONCE (hip at 0, hip velocity 0)
    # and projects through both ankle constraints; the reference evaluates
    # the two stance plants. They agree to rounding, also at fast motions
    # (the bias term is where a wrong hip velocity would show).
    for q in random_posture(rng, params, 40):
        v = rng.normal(size=5) * 3.0
        fast, ref = wbd.stance_all(q, v), stance_all_reference(wbd, q, v)
        for a, b in zip((*fast.ls, *fast.rs, fast.J_r_ls, fast.J_l_rs),
                        (*ref.ls, *ref.rs, ref.J_r_ls, ref.J_l_rs)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(fast.ls.M, fast.ls.M.T)  # symmetric


def test_compiled_flight_terms_equal_the_drake_flight_plant(wbd, rng,
                                                            params):
    # The compiled planar recursion behind stance_all evaluates the same
    # links as the Drake flight plant: M, b, CalcGravityGeneralizedForces,
    # both ankle Jacobians and bias accelerations agree to rounding.
    m = wbd.flight_model
    pl, ctx, W = m.plant, m.context, m.plant.world_frame()
    kV = JacobianWrtVariable.kV
    ankles = [(f, np.reshape(p, (3, 1))) for f, p in
              (m.ankles["left"], m.ankles["right"])]
    for q in random_posture(rng, params, 20):
        v = rng.normal(size=5) * 3.0
        pl.SetPositionsAndVelocities(ctx, np.r_[0.0, 0.0, q, 0.0, 0.0, v])
        ref = [pl.CalcMassMatrix(ctx), pl.CalcBiasTerm(ctx),
               pl.CalcGravityGeneralizedForces(ctx)]
        ref += [pl.CalcJacobianTranslationalVelocity(ctx, kV, f, p, W, W)
                for f, p in ankles]
        ref += [pl.CalcBiasTranslationalAcceleration(ctx, kV, f, p, W, W)
                for f, p in ankles]
        for got, want in zip(planar_flight(wbd.planar, q, v), ref):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        # And the Drake-flight-plant projection equals the stance plants.
        fl, st = stance_all_flight(wbd, q, v), stance_all_reference(wbd, q, v)
        for a, b in zip((*fl.ls, *fl.rs, fl.J_r_ls), (*st.ls, *st.rs,
                                                     st.J_r_ls)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_stance_all_equals_individual_calls(wbd, rng, params):
    q = random_posture(rng, params)[0]
    v = rng.normal(size=5)
    s = stance_all_reference(wbd, q, v)
    np.testing.assert_array_equal(s.ls.M, wbd.stance("left", q, v).M)
    np.testing.assert_array_equal(s.rs.g, wbd.stance("right", q, v).g)
    np.testing.assert_array_equal(s.J_r_ls, wbd.free_ankle_jacobian("left", q))
    np.testing.assert_array_equal(s.J_l_rs, wbd.free_ankle_jacobian("right", q))


def test_standing_straight_by_hand(wbd):
    # Straight on the left leg: the swing foot's CoM lies 0.08834 m ahead of
    # its leg axis, so each hip and knee holds 1.25 * 9.81 * 0.08834 = 1.083 Nm;
    # the backpack row: the whole exo pivots about the ankle with the
    # backpack CoM 0.10 m behind and both feet 0.08834 m ahead:
    # 9.81 * (-10.3 * 0.10 + 2 * 1.25 * 0.08834) = -7.938 Nm.
    g = wbd.stance("left", np.zeros(5), np.zeros(5)).g
    foot = 1.25 * GRAVITY * 0.08834
    np.testing.assert_allclose(g[1:], foot, atol=1e-12)
    assert g[0] == pytest.approx(GRAVITY * (-1.03 + 2 * 1.25 * 0.08834))


def test_subject_fit_moves_knee_and_changes_gravity(params):
    # Right hip flexed 90 deg, knee -90 deg (shank hanging): the right hip
    # holds the lower thigh (2.14 kg, fixed offset from the knee) and the
    # shank+foot (2.36 kg) at a lever that grows with the thigh length, so
    # lengthening the thigh by 0.06 m adds (2.14 + 2.36) * 9.81 * 0.06 Nm.
    q = np.array([0.0, 0.0, 0.0, np.pi / 2, -np.pi / 2])
    base = WholeBodyDynamics(params)
    long = WholeBodyDynamics(params.with_link_lengths(thigh=0.45, shank=0.40))
    np.testing.assert_allclose(long.ankle_position("left", np.zeros(5)),
                               [0.0, -0.85], atol=1e-12)
    dg = long.stance("left", q, np.zeros(5)).g[3] - base.stance("left", q, np.zeros(5)).g[3]
    assert dg == pytest.approx((2.14 + 2.36) * GRAVITY * 0.06, rel=1e-9)


def test_rotor_inertia_matrix(wbd):
    # Table II: 1.246e-4 * 122.5^2 = 1.8698 kg m^2 on each joint, none on θ0.
    np.testing.assert_allclose(np.diag(wbd.rotor_inertia_matrix()),
                               [0, 1.869778750, 1.869778750, 1.869778750,
                                1.869778750])


def test_simplified_stance_by_hand(params):
    # Ankle pinned; shank absolute angle a = θ1 + θ2, thigh t = θ1 (θ0 = 0).
    # Rotating (x, z) by a about -y gives height x sin a + z cos a, so
    # V = g [m_s (c_x sin a + c_z cos a) + m_t (L_s cos a + d_t cos t)]
    # with the shank+foot CoM (c_x, c_z) = (0.04679, 0.40 - 0.30496) above the
    # ankle and the thigh CoM d_t = 0.39 - 0.27194 above the knee.
    # g = [dV/da + dV/dt, dV/da].
    simp = SimplifiedDynamics(params)
    ms, mt, ls = 2.36, 2.84, 0.40
    cx, cz = 0.04679025423728814, 0.40 - 0.3049567796610169
    dt = 0.39 - 0.2719367605633803
    for th1, th2 in ((0.0, 0.0), (0.3, -0.5), (-0.2, -1.0)):
        a, t = th1 + th2, th1
        dVa = GRAVITY * (ms * (cx * np.cos(a) - cz * np.sin(a)) - mt * ls * np.sin(a))
        dVt = -GRAVITY * mt * dt * np.sin(t)
        np.testing.assert_allclose(simp.stance([th1, th2], [0, 0]).g,
                                   [dVa + dVt, dVa], atol=1e-10)

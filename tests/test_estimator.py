"""InteractionTorqueEstimator: eqs. 15-19 against inputs synthesised from
the whole-body dynamics for a chosen τ_int."""

import numpy as np
import pytest
from scipy.linalg import null_space

from exo_drake.control.blocks.estimator import (eq19_matrix, estimate,
                                                solve_double_stance,
                                                solve_eq19)
from exo_drake.control.blocks.estimator_system import (
    InteractionTorqueEstimator)
from exo_drake.control.blocks.stance_dynamics import compute_tick_dynamics
from exo_drake.config.params import GRAVITY
from exo_drake.ports import Fault, GaitState
from conftest import random_posture

FL, LS, RS, DS = (GaitState.FLIGHT, GaitState.LEFT_STANCE,
                  GaitState.RIGHT_STANCE, GaitState.DOUBLE_STANCE)


def tick(wbd, q, v, state, alpha=0.5):
    return compute_tick_dynamics(wbd, q, v, float(state), alpha)


@pytest.mark.parametrize("side,state", [("left", LS), ("right", RS)])
@pytest.mark.parametrize("use_acc", [False, True])
def test_single_stance_returns_true_interaction_torque(wbd, params, rng, side,
                                                       state, use_acc):
    for q in random_posture(rng, params, 5):
        v = rng.normal(size=5)
        qdd = rng.normal(size=5) * 3.0 if use_acc else np.zeros(5)
        d = wbd.stance(side, q, v)
        lhs = d.M @ qdd + d.b + d.g           # = Sᵀ τ_joint + τ_int (eq. 1)
        tau_true = rng.normal(size=5) * 10.0
        tau_true[0] = lhs[0]                  # backpack row: no actuator
        tau_joint = (lhs - tau_true)[1:]
        est = estimate(tick(wbd, q, v, state), tau_joint, 0.0,
                       qdd if use_acc else None)
        np.testing.assert_allclose(est.tau_int, tau_true, atol=1e-9)
        assert est.fault == 0


def static_double_stance(wbd, params, q, alpha, gamma, tau_joints_free):
    """Consistent static data: with no linear interaction force the feet
    carry the exo's weight, F_l + F_r = (0, m g); τ_int[1:] chosen,
    τ_int[0] from the backpack row, τ_joint from the left-stance model with
    F_r at the free right ankle (eq. 2)."""
    d = tick(wbd, q, np.zeros(5), DS, alpha)
    mg = params.exo_mass * GRAVITY  # 20.7 kg * 9.81
    F_l = np.array([gamma * alpha * mg, alpha * mg])
    F_r = np.array([-F_l[0], (1.0 - alpha) * mg])
    tau = np.r_[0.0, tau_joints_free]
    tau[0] = (d.ls.g - d.J_r_ls.T @ F_r)[0]
    tau_joint = (d.ls.g - tau - d.J_r_ls.T @ F_r)[1:]
    return d, tau, tau_joint, F_l, F_r


@pytest.mark.parametrize("alpha,gamma", [(0.2, 0.3), (0.5, 0.2), (0.5, -0.4),
                                         (0.8, 0.1), (0.8, -0.2)])
def test_double_stance_returns_true_interaction_torque(wbd, params, rng, alpha,
                                                       gamma):
    for q in random_posture(rng, params, 4):
        d, tau, tau_joint, F_l, F_r = static_double_stance(
            wbd, params, q, alpha, gamma, rng.normal(size=4) * 10.0)
        # Physics check of the synthesis: the right-stance model with F_l at
        # the free left ankle needs the very same joint torques (eq. 2 in
        # both models).
        rs_rows = d.rs.g - tau - d.J_l_rs.T @ F_l
        np.testing.assert_allclose(rs_rows, np.r_[0.0, tau_joint], atol=1e-9)
        # F_r is inside the friction cone, |F_rx| <= F_ry, for these (α, γ).
        assert abs(F_r[0]) <= F_r[1]
        for method in ("bounded", "eq19"):
            est = estimate(d, tau_joint, gamma, method=method)
            np.testing.assert_allclose(est.tau_int, tau, atol=1e-6)
        sol = solve_double_stance(
            d.ls.b + d.ls.g - np.r_[0.0, tau_joint],
            d.rs.b + d.rs.g - np.r_[0.0, tau_joint], d.J_r_ls, d.J_l_rs,
            alpha, gamma)
        np.testing.assert_allclose(sol.F_l, F_l, atol=1e-6)
        np.testing.assert_allclose(sol.F_r, F_r, atol=1e-6)


def test_double_stance_with_acceleration_from_flight_model(wbd, params, rng):
    """Moving double stance from the 7-DoF flight model (eq. 9) with both
    ankles fixed: q̈_fly in the null space of both ankle Jacobians (v = 0),
    forces from the base rows, τ_joint from the joint rows."""
    alpha, gamma = 0.6, 0.05
    q = np.array([0.05, 0.35, -0.3, -0.2, -0.15])
    hip = -wbd.ankle_position("left", q)  # left ankle at the origin
    q_fly = np.r_[hip, q]
    J = np.vstack([wbd.flight_ankle_jacobian(s, q_fly)
                   for s in ("left", "right")])
    qdd_fly = null_space(J) @ np.array([1.5, -2.0, 1.0])
    fl = wbd.flight(q_fly, np.zeros(7))
    lhs = fl.M @ qdd_fly + fl.g
    c = lhs[:2]  # base rows: F_l + F_r (no linear interaction force)
    F_l = np.array([gamma * alpha * c[1], alpha * c[1]])
    F_r = np.array([c[0] - F_l[0], (1 - alpha) * c[1]])
    assert abs(F_r[0]) <= F_r[1]  # inside the cone
    Jl, Jr = (wbd.flight_ankle_jacobian(s, q_fly) for s in ("left", "right"))
    rest = lhs - Jl.T @ F_l - Jr.T @ F_r  # = S_flyᵀ τ_joint + τ_int^fly
    np.testing.assert_allclose(rest[:2], 0.0, atol=1e-9)
    tau_true = np.r_[rest[2], rng.normal(size=4) * 8.0]
    tau_joint = rest[3:] - tau_true[1:]
    d = tick(wbd, q, np.zeros(5), DS, alpha)
    est = estimate(d, tau_joint, gamma, qdd_fly[2:])
    np.testing.assert_allclose(est.tau_int, tau_true, atol=1e-6)
    # Neglecting M q̈ (the paper's choice) is then visibly wrong.
    assert np.abs(estimate(d, tau_joint, gamma).tau_int - tau_true).max() > 0.1


def test_eq19_system_has_full_column_rank(wbd, params, rng):
    # 12 rows, 9 unknowns: the 10 block rows have rank 7 (Section III-A),
    # the α and γ rows make it 9 -- also at α = 0 and 1 (no division).
    q = random_posture(rng, params)[0]
    d = tick(wbd, q, np.zeros(5), DS)
    D = np.hstack([d.J_r_ls.T, -d.J_l_rs.T])
    assert np.linalg.matrix_rank(D) == 2
    for alpha in (0.0, 0.3, 1.0):
        K = eq19_matrix(d.J_r_ls, d.J_l_rs, alpha, 0.1)
        assert K.shape == (12, 9) and np.linalg.matrix_rank(K) == 9


def test_alpha_row_follows_eq8(wbd, params, rng):
    # ξ with F_l,y / (F_l,y + F_r,y) = α satisfies the α row exactly.
    d = tick(wbd, random_posture(rng, params)[0], np.zeros(5), DS)
    K = eq19_matrix(d.J_r_ls, d.J_l_rs, 0.7, 0.0)
    xi = np.r_[0.0, 30.0, 0.0, 70.0, np.zeros(5)]
    assert K[10] @ xi == pytest.approx(0.0, abs=1e-12)


def test_limits_equal_single_stance_for_any_data(wbd, params, rng):
    """Arbitrary (inconsistent) data: at α = 1 the double-stance estimate is
    eq. 15 for left stance, at α = 0 for right stance, and it converges to
    them continuously."""
    for q in random_posture(rng, params, 4):
        v = rng.normal(size=5)
        tau_joint = rng.normal(size=4) * 20.0
        gamma = 0.2
        ls = estimate(tick(wbd, q, v, LS), tau_joint, gamma).tau_int
        rs = estimate(tick(wbd, q, v, RS), tau_joint, gamma).tau_int
        def at(a):
            return estimate(tick(wbd, q, v, DS, a), tau_joint, gamma).tau_int

        np.testing.assert_allclose(at(1.0), ls, atol=1e-12)
        np.testing.assert_allclose(at(0.0), rs, atol=1e-12)
        for eps in (1e-3, 1e-6):
            # Error O(eps): the forces of the unloading foot scale with eps.
            assert np.abs(at(1.0 - eps) - ls).max() < 2e3 * eps
            assert np.abs(at(eps) - rs).max() < 2e3 * eps
        assert np.isfinite(at(1.0)).all() and np.isfinite(at(0.0)).all()


def test_literal_eq19_jumps_at_the_single_stance_switch(wbd, params, rng):
    """Why method "bounded": on consistent static data with γ = 0.1 the
    literal solve keeps F_r,x = −F_l,x as α -> 1, so at α = 1 it differs
    from left-stance eq. 15 by J_r,xᵀ F_r,x (≈ 16 Nm for |J_r,x| ≈ 0.8 m,
    γ m g ≈ 20 N); the bounded method does not."""
    q = np.array([0.05, 0.3, -0.2, -0.25, -0.1])
    d, tau, tau_joint, F_l, F_r = static_double_stance(
        wbd, params, q, 1.0, 0.1, np.zeros(4))
    ls = estimate(tick(wbd, q, np.zeros(5), LS), tau_joint, 0.1).tau_int
    m = d.ls.g - np.r_[0.0, tau_joint]
    lit = solve_eq19(m, d.rs.g - np.r_[0.0, tau_joint], d.J_r_ls, d.J_l_rs,
                     1.0, 0.1)
    assert lit.F_r[0] == pytest.approx(-0.1 * params.exo_mass * GRAVITY,
                                       rel=1e-6)
    assert np.abs(lit.tau_int - ls).max() > 5.0
    bounded = estimate(d, tau_joint, 0.1).tau_int
    np.testing.assert_allclose(bounded, ls, atol=1e-12)


def test_flight_is_double_stance_at_held_alpha(wbd, params, rng):
    q = random_posture(rng, params)[0]
    tau_joint = rng.normal(size=4)
    fl = estimate(tick(wbd, q, np.zeros(5), FL, 0.3), tau_joint, 0.1)
    ds = estimate(tick(wbd, q, np.zeros(5), DS, 0.3), tau_joint, 0.1)
    np.testing.assert_array_equal(fl.tau_int, ds.tau_int)


class Ticker:
    def __init__(self, system):
        self.s = system
        self.ctx = system.CreateDefaultContext()

    def set(self, dyn, tau_joint, gamma):
        self.s.GetInputPort("dynamics").FixValue(self.ctx, dyn)
        self.s.GetInputPort("joint_torque_measured").FixValue(
            self.ctx, np.asarray(tau_joint, float))
        self.s.GetInputPort("gamma").FixValue(self.ctx, [gamma])

    def tick(self):
        self.ctx.SetDiscreteState(self.s.EvalUniquePeriodicDiscreteUpdate(
            self.ctx))

    def out(self):
        return (self.s.GetOutputPort("tau_int_estimate").Eval(self.ctx),
                int(self.s.GetOutputPort("fault").Eval(self.ctx)[0]))


def test_system_ports_and_output(params, wbd, rng):
    s = InteractionTorqueEstimator(params)
    assert not s.HasInputPort("qdd")
    assert InteractionTorqueEstimator(
        params, use_acceleration=True).GetInputPort("qdd").size() == 5
    t = Ticker(s)
    q = random_posture(rng, params)[0]
    d = tick(wbd, q, np.zeros(5), LS)
    t.set(d, [1.0, 2.0, 3.0, 4.0], 0.0)
    tau, fault = t.out()
    # eq. 15: g_ls − Sᵀ τ_joint at rest.
    np.testing.assert_allclose(tau, d.ls.g - np.r_[0, 1.0, 2.0, 3.0, 4.0],
                               atol=1e-12)
    assert fault == 0


def test_non_finite_inputs_hold_last_estimate(params, wbd, rng):
    t = Ticker(InteractionTorqueEstimator(params))
    q = random_posture(rng, params)[0]
    d = tick(wbd, q, np.zeros(5), DS, 0.5)
    t.set(d, [1.0, 2.0, 3.0, 4.0], 0.1)
    good, _ = t.out()
    t.tick()  # the estimate is now held in discrete state
    t.set(d, [1.0, np.nan, 3.0, 4.0], 0.1)
    tau, fault = t.out()
    np.testing.assert_array_equal(tau, good)
    assert fault == Fault.SENSOR_INVALID
    t.tick()
    # Invalid dynamics (NaN sensors upstream): held as well.
    t.set(tick(wbd, np.full(5, np.nan), np.zeros(5), DS), [1, 2, 3, 4], 0.1)
    tau, fault = t.out()
    np.testing.assert_array_equal(tau, good)
    assert fault == Fault.SENSOR_INVALID
    # Non-finite γ: γ = 0 is used and GRF_INVALID reported.
    t.set(d, [1.0, 2.0, 3.0, 4.0], np.inf)
    tau, fault = t.out()
    np.testing.assert_allclose(
        tau, estimate(d, [1.0, 2.0, 3.0, 4.0], 0.0).tau_int, atol=1e-12)
    assert fault == Fault.GRF_INVALID


def test_before_any_valid_tick_the_estimate_is_zero(params, wbd):
    t = Ticker(InteractionTorqueEstimator(params))
    t.set(tick(wbd, np.zeros(5), np.zeros(5), LS), [np.nan] * 4, 0.0)
    tau, fault = t.out()
    np.testing.assert_array_equal(tau, np.zeros(5))
    assert fault == Fault.SENSOR_INVALID


def test_bad_arguments(params):
    with pytest.raises(ValueError, match="method"):
        InteractionTorqueEstimator(params, method="pinv")
    with pytest.raises(ValueError, match="friction_coefficient"):
        InteractionTorqueEstimator(params, friction_coefficient=-1.0)

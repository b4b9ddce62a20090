"""EstimateConditioning: the low-pass of the measured residual of the
interaction-torque estimate and its double-stance co-contraction channel
(exo_drake/control/blocks/estimate_conditioning.py; docs/architecture.md,
"Closed-loop stability")."""

import dataclasses as dc
import math

import numpy as np
import pytest

from exo_drake.control.blocks.estimate_conditioning import (EstimateConditioning,
                                                            channel_coefficient,
                                                            cocontraction_direction,
                                                            condition,
                                                            double_support_weight,
                                                            joint_stop_bounds,
                                                            joints_at_stop,
                                                            lowpass_coefficient)
from exo_drake.control.blocks.stance_dynamics import compute_tick_dynamics
from exo_drake.ports import GaitState

Q = np.array([0.02, 0.3, -0.2, -0.2, -0.1])   # a double-stance-like posture


def test_lowpass_coefficient_and_per_tick_stability_bound():
    a = lowpass_coefficient(10.0, 0.003)
    # exp(-2 pi 10 Hz 3 ms) = exp(-0.1885) = 0.8282.
    assert a == pytest.approx(0.8282, abs=1e-4)
    assert lowpass_coefficient(0.0, 0.003) == 0.0   # 0 Hz = off
    # The blocked-joint torque loop δτ' = λ δτ becomes z = a + (1 - a) λ:
    # stable for λ > -(1 + a)/(1 - a) = -10.6 (unfiltered: only λ > -1).
    # Table IV double stance, blended hip J = M_ds + I_r ~ 7.6 kg m², thigh
    # 1.2 kg m²: λ = 1 - 7.6/1.2 = -5.3 -> z = 0.828 - 0.172 * 5.3 = -0.08.
    lam = 1.0 - 7.6 / 1.2
    assert abs(a + (1 - a) * lam) < 1.0 < abs(lam)
    assert (1 + a) / (1 - a) == pytest.approx(10.6, abs=0.05)


def test_cocontraction_direction_moves_nothing(wbd):
    ss = wbd.stance_all(Q, np.zeros(5))
    n = cocontraction_direction(ss.J_r_ls)
    assert n[0] == 0.0 and np.linalg.norm(n) == pytest.approx(1.0)
    # It is the generalized force of a right-ankle force F in the
    # left-stance model (n ∈ range J_r,lsᵀ) with no backpack-row moment,
    # i.e. F along the ankle-to-ankle line (⟂ ∂ankle/∂θ0).
    F, *_ = np.linalg.lstsq(ss.J_r_ls.T, n, rcond=None)
    np.testing.assert_allclose(ss.J_r_ls.T @ F, n, atol=1e-12)
    assert F @ ss.J_r_ls[:, 0] == pytest.approx(0.0, abs=1e-12)
    # The same pattern seen from the right-stance model (left-ankle force,
    # the other member of the pair): parallel to n.
    m = ss.J_l_rs.T @ F
    assert abs(m @ n) == pytest.approx(np.linalg.norm(m), rel=1e-9)


def test_double_support_weight():
    # 0 in single stance (α = 1 / 0), 1 at an even load, linear in between.
    for alpha, w in ((1.0, 0.0), (0.0, 0.0), (0.5, 1.0), (0.25, 0.5),
                     (0.9, 0.2), (float("nan"), 0.0)):
        assert double_support_weight(alpha) == pytest.approx(w)


def test_condition_filters_the_residual_only(wbd):
    J = wbd.stance_all(Q, np.zeros(5)).J_r_ls
    b, g = np.full(5, 0.5), np.array([3.0, 10.0, 5.0, -4.0, 2.0])
    a = 0.8
    tau1 = g + b + np.array([0.0, 4.0, -2.0, 1.0, 3.0])
    # First tick: the filter starts at the residual -> unchanged.
    used, held = condition(tau1, b, g, J, 1.0, np.zeros(7), a, 0.95)
    np.testing.assert_allclose(used, tau1)
    np.testing.assert_allclose(held, np.r_[tau1 - b - g, 1.0, 0.0])
    # Second tick (single stance, α = 1: w = 0, no co-contraction part): the
    # model part b + g passes at once, the residual by y = a y0 + (1 - a) r.
    g2 = g + 1.0
    tau2 = g2 + b + np.array([0.0, 14.0, -2.0, 1.0, 3.0])
    used, _ = condition(tau2, b, g2, J, 1.0, held, a, 0.95)
    r0, r1 = tau1 - b - g, tau2 - b - g2
    np.testing.assert_allclose(used, b + g2 + a * r0 + (1 - a) * r1)
    # LH: 0.8 * 4 + 0.2 * 14 = 6.0 of residual.
    assert used[1] - b[1] - g2[1] == pytest.approx(6.0)
    # a = 0: no filtering at all.
    used, _ = condition(tau2, b, g2, J, 1.0, held, 0.0, 0.95)
    np.testing.assert_allclose(used, tau2)


def test_cocontraction_channel_in_double_stance(wbd):
    J = wbd.stance_all(Q, np.zeros(5)).J_r_ls
    n = cocontraction_direction(J)
    z5 = np.zeros(5)
    other = np.array([7.0, 1.0, -2.0, 0.5, 3.0])
    other -= (other @ n) * n                      # a component ⟂ n
    a, a_n = 0.8, 0.95
    # Steady state at 0, then a step of 20 along n and of `other` ⟂ n at
    # an even load (α = 0.5, w = 1): the n part follows at (1 - a_n) = 0.05
    # per tick, the rest at (1 - a) = 0.2.
    _, held = condition(z5, z5, z5, J, 0.5, np.zeros(7), a, a_n)
    used, held = condition(20.0 * n + other, z5, z5, J, 0.5, held, a, a_n)
    np.testing.assert_allclose(used, 1.0 * n + 0.2 * other, atol=1e-12)
    assert held[6] == pytest.approx(1.0)
    # α = 0.25 (w = 0.5): half of the n part goes the slow way, half the
    # fast way: 0.05 * 10 + 0.2 * 10 = 2.5 along n.
    _, h0 = condition(z5, z5, z5, J, 0.25, np.zeros(7), a, a_n)
    used, _ = condition(20.0 * n, z5, z5, J, 0.25, h0, a, a_n)
    np.testing.assert_allclose(used, 2.5 * n, atol=1e-12)
    # a_n >= 1 removes the n part; a_n < 0 (off) treats it like the rest.
    used, _ = condition(20.0 * n + other, z5, z5, J, 0.5, held, 0.0, 1.0)
    np.testing.assert_allclose(used, other, atol=1e-12)
    used, _ = condition(20.0 * n + other, z5, z5, J, 0.5, np.zeros(7), 0.0,
                        -1.0)
    np.testing.assert_allclose(used, 20.0 * n + other, atol=1e-12)
    # Single stance (w = 0): nothing is split off.
    used, _ = condition(20.0 * n, z5, z5, J, 1.0, np.zeros(7), 0.0, a_n)
    np.testing.assert_allclose(used, 20.0 * n, atol=1e-12)


def test_channel_coefficient_from_params(params):
    c = params.conditioning
    # Defaults: 2 Hz -> exp(-2 pi 2 Hz 3 ms) = 0.9630.
    assert channel_coefficient(params) == pytest.approx(0.9630, abs=1e-4)
    p0 = dc.replace(params, conditioning=dc.replace(c, cocontraction_cutoff_hz=0.0))
    assert channel_coefficient(p0) == 1.0          # removed
    p1 = dc.replace(params, conditioning=dc.replace(c, cocontraction_cutoff_hz=c.cutoff_hz))
    assert channel_coefficient(p1) == -1.0         # off


def test_invalid_estimate_passes_through_and_holds_the_filter(wbd):
    J = wbd.stance_all(Q, np.zeros(5)).J_r_ls
    held = np.r_[np.arange(5.0), 1.0, 2.0]
    tau = np.array([0.0, np.nan, 1.0, 2.0, 3.0])
    used, new = condition(tau, np.zeros(5), np.zeros(5), J, 0.5, held, 0.8,
                          0.95)
    assert math.isnan(used[1]) and used[2] == 1.0
    np.testing.assert_array_equal(new, held)


def test_leaf_system_matches_the_pure_function(params, wbd):
    sys_ = EstimateConditioning(params)
    assert sys_.coefficient == pytest.approx(lowpass_coefficient(
        params.conditioning.cutoff_hz, params.control_period))
    assert sys_.channel_coefficient == channel_coefficient(params)
    ctx = sys_.CreateDefaultContext()
    dyn = compute_tick_dynamics(wbd, Q, np.zeros(5),
                                float(GaitState.DOUBLE_STANCE), 0.4)
    sys_.GetInputPort("dynamics").FixValue(ctx, dyn)
    sys_.GetInputPort("q").FixValue(ctx, Q)   # no joint near a stop
    held = np.zeros(7)
    rng = np.random.default_rng(3)
    for _ in range(3):
        tau = dyn.current.b + dyn.current.g + rng.normal(0.0, 5.0, 5)
        sys_.GetInputPort("tau_int_estimate").FixValue(ctx, tau)
        want, held = condition(tau, dyn.current.b, dyn.current.g,
                               dyn.J_r_ls, dyn.alpha, held,
                               sys_.coefficient, sys_.channel_coefficient)
        out = sys_.GetOutputPort("tau_int_conditioned").Eval(ctx)
        np.testing.assert_allclose(out, want, atol=1e-12)
        ctx.SetDiscreteState(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
    np.testing.assert_allclose(ctx.get_discrete_state(0).get_value(), held)
    # Invalid dynamics (NaN sensors): the estimate passes unchanged.
    sys_.GetInputPort("dynamics").FixValue(
        ctx, compute_tick_dynamics(wbd, np.full(5, np.nan), np.zeros(5),
                                   1.0, 1.0))
    sys_.GetInputPort("tau_int_estimate").FixValue(ctx, np.ones(5))
    np.testing.assert_array_equal(
        sys_.GetOutputPort("tau_int_conditioned").Eval(ctx), np.ones(5))


def test_joint_stop_bounds_from_the_x2_ranges(params):
    lo, hi = joint_stop_bounds(params)
    # hip -40..120 deg, knee -120..0 deg narrowed by the 0.3 deg margin.
    assert params.conditioning.joint_stop_margin_deg == 0.3
    np.testing.assert_allclose(np.degrees(hi[1:]), [119.7, -0.3, 119.7, -0.3])
    np.testing.assert_allclose(np.degrees(lo[1:]), [-39.7, -119.7, -39.7,
                                                    -119.7])
    assert lo[0] == -np.inf and hi[0] == np.inf   # θ0 has no stop
    # A leg is gated as a whole; NaN is not "at a stop".
    q = np.radians([3.0, 20.0, 0.1, 20.0, -5.0])
    assert joints_at_stop(lo, hi, q).tolist() == [False, True, True, False,
                                                  False]
    q = np.radians([3.0, -39.8, -30.0, 20.0, -0.31])
    assert joints_at_stop(lo, hi, q).tolist() == [False, True, True, False,
                                                  False]
    q[1] = np.nan
    assert not joints_at_stop(lo, hi, q).any()
    p0 = dc.replace(params, conditioning=dc.replace(
        params.conditioning, joint_stop_margin_deg=0.0))
    lo0, hi0 = joint_stop_bounds(p0)
    assert np.all(np.isinf(lo0)) and np.all(np.isinf(hi0))


def test_residual_of_a_leg_at_its_knee_stop_is_zeroed(params, wbd):
    """Left knee 0.1 deg past its 0 deg stop: the left hip's and knee's
    measured residuals (here 50 and 200 Nm, a stop impact) are replaced by
    zero, so τ_used = b + g there; the right leg keeps its residual (the
    filter's first tick passes it whole); with the gate off all pass."""
    q = np.array([0.02, 0.3, math.radians(0.1), -0.2, -0.1])
    dyn = compute_tick_dynamics(wbd, q, np.zeros(5),
                                float(GaitState.LEFT_STANCE), 1.0)
    bg = dyn.current.b + dyn.current.g
    resid = np.array([0.0, 50.0, 200.0, 7.0, -3.0])

    def first_tick(p):
        sys_ = EstimateConditioning(p)
        ctx = sys_.CreateDefaultContext()
        sys_.GetInputPort("dynamics").FixValue(ctx, dyn)
        sys_.GetInputPort("q").FixValue(ctx, q)
        sys_.GetInputPort("tau_int_estimate").FixValue(ctx, bg + resid)
        return sys_.GetOutputPort("tau_int_conditioned").Eval(ctx) - bg

    np.testing.assert_allclose(first_tick(params), [0.0, 0.0, 0.0, 7.0, -3.0],
                               atol=1e-9)
    off = dc.replace(params, conditioning=dc.replace(
        params.conditioning, joint_stop_margin_deg=0.0))
    np.testing.assert_allclose(first_tick(off), resid, atol=1e-9)

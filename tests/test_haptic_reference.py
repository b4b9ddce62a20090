"""HapticReference: eq. (28) with Table V gains, the 5 Hz low-pass, and
transparency."""

import math

import numpy as np
import pytest
import scipy.signal

from exo_drake.control.blocks.haptic_reference import (HapticReference,
                                                       leg_phases,
                                                       spring_damper_torque)
from exo_drake.config.params import load_params
from exo_drake.ports import GaitState

Q = np.array([0.1, 0.5, -0.6, 0.2, -1.0])   # [θ0, LH, LK, RH, RK] rad
V = np.array([0.3, 1.0, -2.0, 0.5, 0.4])    # rad/s
HIP_STAR = math.radians(25.0)                # Table V q* hip 25 deg
KNEE_STAR = math.radians(-45.0)              # Table V q* knee -45 deg

# Hand computation of eq. 28 for Q, V with Table V (k, c):
# stance hip (50, 10), swing hip (30, 6), stance knee (30, 6), swing knee (25, 5)
LH_ST = 50 * (0.5 - HIP_STAR) + 10 * 1.0      # 13.183384
LK_ST = 30 * (-0.6 - KNEE_STAR) + 6 * -2.0    # -6.438055
RH_ST = 50 * (0.2 - HIP_STAR) + 10 * 0.5      # -6.816616
RK_ST = 30 * (-1.0 - KNEE_STAR) + 6 * 0.4     # -4.038055
LH_SW = 30 * (0.5 - HIP_STAR) + 6 * 1.0       # 7.910031
LK_SW = 25 * (-0.6 - KNEE_STAR) + 5 * -2.0    # -5.365046
RH_SW = 30 * (0.2 - HIP_STAR) + 6 * 0.5       # -4.089969
RK_SW = 25 * (-1.0 - KNEE_STAR) + 5 * 0.4     # -3.365046
EXPECTED = {
    GaitState.LEFT_STANCE: [0.0, LH_ST, LK_ST, RH_SW, RK_SW],
    GaitState.RIGHT_STANCE: [0.0, LH_SW, LK_SW, RH_ST, RK_ST],
    GaitState.DOUBLE_STANCE: [0.0, LH_ST, LK_ST, RH_ST, RK_ST],
    GaitState.FLIGHT: [0.0, LH_SW, LK_SW, RH_SW, RK_SW],
}
TAU = 1.0 / (2.0 * math.pi * 5.0)  # first-order time constant, 31.83 ms


@pytest.fixture(scope="module")
def params():
    return load_params()


def make(params, mode="haptic", **kw):
    s = HapticReference(params, mode=mode, **kw)
    return s, s.CreateDefaultContext()


def tick(s, ctx, k, q, v, gait):
    ctx.SetTime(k * s.period)
    s.GetInputPort("q").FixValue(ctx, np.asarray(q, dtype=float))
    s.GetInputPort("v").FixValue(ctx, np.asarray(v, dtype=float))
    s.GetInputPort("gait_state").FixValue(ctx, [float(gait)])
    ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    return s.GetOutputPort("tau_int_desired").Eval(ctx).copy()


def step_response(s, ctx, n, amplitude=1.0):
    """Drives τ*_LH to a constant `amplitude` Nm from t = 0 (flight -> swing
    hip gains k = 30, c = 0 contribution with v = 0) and returns y_LH[0..n)."""
    q = np.array([0.0, HIP_STAR + amplitude / 30.0, KNEE_STAR, HIP_STAR,
                  KNEE_STAR])
    return np.array([tick(s, ctx, k, q, np.zeros(5), GaitState.FLIGHT)[1]
                     for k in range(n)])


def test_ports(params):
    s, ctx = make(params)
    assert s.GetInputPort("q").size() == 5
    assert s.GetInputPort("v").size() == 5
    assert s.GetInputPort("gait_state").size() == 1
    assert s.GetOutputPort("tau_int_desired").size() == 5
    assert not s.HasAnyDirectFeedthrough()
    # Starts at rest.
    np.testing.assert_array_equal(
        s.GetOutputPort("tau_int_desired").Eval(ctx), np.zeros(5))


def test_leg_phases():
    assert leg_phases(GaitState.LEFT_STANCE) == (True, False)
    assert leg_phases(GaitState.RIGHT_STANCE) == (False, True)
    assert leg_phases(GaitState.DOUBLE_STANCE) == (True, True)
    assert leg_phases(GaitState.FLIGHT) == (False, False)
    assert leg_phases(float("nan")) == (False, False)  # unknown -> swing
    assert leg_phases(7.0) == (False, False)


@pytest.mark.parametrize("gait", list(GaitState))
def test_eq28_values_per_leg_phase(params, gait):
    raw = spring_damper_torque(Q, V, float(gait), params.haptic)
    np.testing.assert_allclose(raw, EXPECTED[gait], atol=1e-12)
    # The LeafSystem: with constant inputs the filter's DC gain is 1, so the
    # output converges to eq. 28 (first order: error ~ e^{-t/τ}, 1 s ≈ 31 τ).
    s, ctx = make(params)
    for k in range(334):
        y = tick(s, ctx, k, Q, V, gait)
    np.testing.assert_allclose(y, EXPECTED[gait], atol=1e-9)


def test_first_tick_is_b0_times_eq28(params):
    # Filter from rest: y_0 = b0 * x_0 with b0 = tan(π fc/fs) / (1 +
    # tan(π fc/fs)) = 0.0450350 for fc = 5 Hz, fs = 333.3 Hz.
    s, ctx = make(params)
    b, a = s.filter_coefficients
    assert b[0] == pytest.approx(0.0450350, abs=1e-7)
    assert a[1] == pytest.approx(-0.9099300, abs=1e-7)
    y0 = tick(s, ctx, 0, Q, V, GaitState.LEFT_STANCE)
    np.testing.assert_allclose(y0, b[0] * np.array(
        EXPECTED[GaitState.LEFT_STANCE]), atol=1e-12)
    assert y0[0] == 0.0  # backpack K0 = C0 = 0


def test_first_order_step_response_5hz(params):
    s, ctx = make(params)
    n = 200
    y = step_response(s, ctx, n)
    t = np.arange(n) * s.period
    # Same recursion as scipy's reference implementation.
    b, a = s.filter_coefficients
    np.testing.assert_allclose(y, scipy.signal.lfilter(b, a, np.ones(n)),
                               atol=1e-12)
    # After one time constant 1/(2π·5 Hz) = 31.8 ms: 1 - e^-1 = 63.2%. The
    # bilinear design leads the continuous filter by about half a sample
    # (y_0 = b0 = 0.045), giving 64.9%: tolerance 0.03.
    assert np.interp(TAU, t, y) == pytest.approx(1 - math.exp(-1), abs=0.03)
    # Three time constants: 95%.
    assert np.interp(3 * TAU, t, y) == pytest.approx(1 - math.exp(-3),
                                                     abs=0.01)
    # Monotone, no overshoot, DC gain 1.
    assert np.all(np.diff(y) > 0) and y.max() <= 1.0
    assert y[-1] == pytest.approx(1.0, abs=1e-6)


def _amplitude_at(s, ctx, f_hz, seconds=1.5):
    """Steady-state amplitude of y_LH for a unit sinusoid in τ*_LH."""
    n = int(round(seconds / s.period))
    ys = []
    for k in range(n):
        x = math.sin(2 * math.pi * f_hz * k * s.period)
        q = np.array([0.0, HIP_STAR + x / 30.0, KNEE_STAR, HIP_STAR,
                      KNEE_STAR])
        ys.append(tick(s, ctx, k, q, np.zeros(5), GaitState.FLIGHT)[1])
    return np.max(np.abs(ys[n // 2:]))  # transient gone after 0.75 s


@pytest.mark.parametrize("order", [1, 2])
def test_minus_3db_at_5hz(params, order):
    s, ctx = make(params, filter_order=order)
    # Butterworth designed with pre-warping: |H| = 1/√2 exactly at 5 Hz;
    # sampling the peak of a 5 Hz sine at 333 Hz loses < 0.3%.
    assert _amplitude_at(s, ctx, 5.0) == pytest.approx(1 / math.sqrt(2),
                                                       abs=0.005)


def test_second_order_step_response(params):
    s, ctx = make(params, filter_order=2)
    y = step_response(s, ctx, 200)
    b, a = s.filter_coefficients
    np.testing.assert_allclose(y, scipy.signal.lfilter(b, a, np.ones(200)),
                               atol=1e-12)
    # 2nd-order Butterworth (ζ = 1/√2): overshoot e^{-π ζ/√(1-ζ²)} = 4.3%.
    assert y.max() == pytest.approx(1 + math.exp(-math.pi), abs=0.005)
    assert y[-1] == pytest.approx(1.0, abs=1e-4)


def test_stance_swing_switch_is_smoothed(params):
    # Left stance -> right stance at k = 334 (filter settled): raw LH jumps
    # from 13.18 to 7.91 Nm. Settled, y = x_old, so y_k = b0 x_new + b1 x_old
    # - a1 x_old = x_old + b0 (x_new - x_old) (DC gain 1: b1 - a1 = 1 - b0):
    # the output moves by only 0.045 * -5.27 = -0.24 Nm in that tick.
    s, ctx = make(params)
    for k in range(334):
        y_before = tick(s, ctx, k, Q, V, GaitState.LEFT_STANCE)
    y_after = tick(s, ctx, 334, Q, V, GaitState.RIGHT_STANCE)
    b, _ = s.filter_coefficients
    assert y_after[1] - y_before[1] == pytest.approx(
        b[0] * (LH_SW - LH_ST), abs=1e-9)
    assert y_after[1] - y_before[1] == pytest.approx(-0.2373, abs=1e-3)


def test_transparent_is_exactly_zero(params):
    s, ctx = make(params, mode="transparent")
    for k, gait in enumerate([GaitState.LEFT_STANCE, GaitState.DOUBLE_STANCE,
                              GaitState.RIGHT_STANCE, GaitState.FLIGHT] * 5):
        y = tick(s, ctx, k, Q * (k + 1), V, gait)
        assert np.array_equal(y, np.zeros(5))
    y = tick(s, ctx, 99, [np.nan] * 5, [np.inf] * 5, np.nan)
    assert np.array_equal(y, np.zeros(5))
    assert s.mode == "transparent"


def test_nan_inputs_give_zero_for_that_joint(params):
    q = Q.copy()
    q[2] = np.nan  # LK
    v = V.copy()
    v[3] = np.inf  # RH
    raw = spring_damper_torque(q, v, GaitState.DOUBLE_STANCE, params.haptic)
    np.testing.assert_allclose(raw, [0.0, LH_ST, 0.0, 0.0, RK_ST], atol=1e-12)
    s, ctx = make(params)
    for k in range(5):
        y = tick(s, ctx, k, q, v, np.nan)  # unknown gait code: swing gains
    assert np.all(np.isfinite(y))
    assert y[2] == 0.0 and y[3] == 0.0 and y[1] > 0.0


def test_bad_mode_and_order(params):
    with pytest.raises(ValueError, match="mode.*transparent.*haptic"):
        HapticReference(params, mode="impedance")
    with pytest.raises(ValueError, match="filter_order"):
        HapticReference(params, mode="haptic", filter_order=3)

"""The measured-acceleration block (estimator inertia "measured"): backward
difference of q̇ + 10 Hz Butterworth, online and over a logged series."""

import math

import numpy as np
import pytest

from exo_drake.control.blocks.acceleration import (AccelerationConfig,
                                                   AccelerationEstimate,
                                                   acceleration_estimate,
                                                   group_delay)

H = 0.003  # the control period


def test_delay_of_the_default_and_first_order_filter():
    # Backward difference Δt/2 = 1.5 ms plus the Butterworth's group delay:
    # second order √2/(2π·10 Hz) = 22.5 ms, first order 1/(2π·10 Hz) =
    # 15.9 ms (analog prototypes; the bilinear transform at 333 Hz shifts
    # them by < 0.2 ms).
    two = group_delay(AccelerationConfig.make(H))
    one = group_delay(AccelerationConfig.make(H, order=1))
    assert two == pytest.approx(0.0015 + math.sqrt(2) / (2 * math.pi * 10),
                                abs=2e-4)
    assert one == pytest.approx(0.0015 + 1 / (2 * math.pi * 10), abs=2e-4)


def test_constant_acceleration_is_recovered_exactly():
    # q̇ = 2 + 5 t: the difference is 5 rad/s² from the second tick on; the
    # low-pass has unit DC gain, so after 0.5 s (> 20 delays) q̈ = 5.
    t = np.arange(400) * H
    v = np.column_stack([2.0 + 5.0 * t, -3.0 * t])
    a = acceleration_estimate(v, H)
    assert a[0, 0] == 0.0  # no previous rate at the first tick
    np.testing.assert_allclose(a[200:], np.tile([5.0, -3.0], (200, 1)),
                               rtol=1e-9)


def test_sinusoid_is_the_derivative_delayed_by_the_group_delay():
    # q̇ = sin(2π t) (1 Hz, gait-like): q̈ = 2π cos(2π (t − d)), d the group
    # delay at 1 Hz; the 10 Hz filter passes 1 Hz with gain 1 - 5e-5.
    t = np.arange(2000) * H
    v = np.sin(2 * np.pi * t)[:, None] * np.ones(5)
    a = acceleration_estimate(v, H)
    d = group_delay(AccelerationConfig.make(H), 1.0)
    want = 2 * np.pi * np.cos(2 * np.pi * (t - d))
    err = np.abs(a[500:, 0] - want[500:]).max()
    assert err < 0.01 * 2 * np.pi  # < 1 % of the amplitude
    # Without the delay the estimate is 2π · 2π·1 Hz · 24 ms ≈ 0.95 off.
    assert np.abs(a[500:, 0] - 2 * np.pi * np.cos(2 * np.pi * t[500:])
                  ).max() > 0.9


def test_high_frequency_noise_is_attenuated():
    # White noise of 0.01 rad/s on q̇: the difference alone would give
    # σ √2 / Δt = 4.7 rad/s²; the second-order 10 Hz filter leaves 0.15
    # (measured), the first order, flat above its cutoff, 0.41: the reason
    # for the default order 2.
    rng = np.random.default_rng(1)
    v = 0.01 * rng.standard_normal((6000, 1))
    assert np.diff(v[:, 0]).std() / H == pytest.approx(4.7, rel=0.05)
    two = acceleration_estimate(v, H)[100:, 0].std()
    one = acceleration_estimate(v, H, order=1)[100:, 0].std()
    assert two < 0.2 and one > 0.3


def test_leaf_system_equals_the_offline_estimate_and_survives_nan():
    rng = np.random.default_rng(2)
    t = np.arange(120) * H
    v = np.column_stack([np.sin(2 * np.pi * t + k) for k in range(5)])
    v += 0.002 * rng.standard_normal(v.shape)
    s = AccelerationEstimate(H)
    ctx = s.CreateDefaultContext()
    port = s.GetInputPort("v")
    assert s.HasDirectFeedthrough(0, 0)
    offline = acceleration_estimate(v[:60], H)
    out = []
    for k in range(120):
        vk = v[k].copy()
        if k == 80:
            vk[2] = np.nan
        port.FixValue(ctx, vk)
        ctx.SetTime(k * H)
        out.append(s.GetOutputPort("qdd").Eval(ctx).copy())
        ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    out = np.array(out)
    np.testing.assert_array_equal(out[:60], offline)  # the same step
    # A NaN rate: the last estimate is held, the next tick restarts the
    # difference (d = 0 there), no spike, never NaN.
    np.testing.assert_array_equal(out[80], out[79])
    assert np.isfinite(out).all()
    assert np.abs(out[81:]).max() < 3 * np.abs(out[:80]).max()


def test_bad_arguments():
    with pytest.raises(ValueError, match="cutoff_hz"):
        AccelerationConfig.make(H, cutoff_hz=200.0)  # above Nyquist
    with pytest.raises(ValueError, match="filter_order"):
        AccelerationConfig.make(H, order=3)
    with pytest.raises(ValueError, match="v_series"):
        acceleration_estimate(np.zeros(10), H)

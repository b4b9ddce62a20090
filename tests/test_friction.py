"""FrictionCompensation (eq. 11, Table III) and friction_torque."""

import dataclasses as dc
import math

import numpy as np
import pytest

from exo_drake.control.blocks.friction import (FrictionCompensation,
                                               friction_torque)
from exo_drake.config.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


def _eval(system, v):
    ctx = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(ctx, np.asarray(v, dtype=float))
    return system.GetOutputPort("tau_friction").Eval(ctx)


def test_ports(params):
    s = FrictionCompensation(params)
    assert s.num_input_ports() == 1 and s.num_output_ports() == 1
    assert s.GetInputPort("joint_velocity").size() == 4
    assert s.GetOutputPort("tau_friction").size() == 4
    # Stateless, direct feedthrough.
    ctx = s.CreateDefaultContext()
    assert ctx.num_total_states() == 0
    assert s.HasDirectFeedthrough(0, 0)


def test_values_against_hand_computation(params):
    s = FrictionCompensation(params)
    v = [0.5, -0.1, 0.05, 0.0]
    tau = _eval(s, v)
    # Table III in joint order [LH, LK, RH, RK]: c0 = [5.01, 4.30, 3.26, 4.45],
    # c1 = [4.58, 3.25, 4.67, 5.16]; band 0.05 rad/s.
    expected = [
        5.01 * math.tanh(10.0) + 4.58 * 0.5,   # 7.29999998: fully saturated
        -4.30 * math.tanh(2.0) - 3.25 * 0.1,   # -4.470319: 96% of c0
        3.26 * math.tanh(1.0) + 4.67 * 0.05,   # 2.716297: 76% of c0
        0.0,                                   # tanh(0) = 0, no viscous
    ]
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tau, [7.29999998, -4.470319, 2.716297, 0.0],
                               atol=1e-6)


def test_far_from_zero_equals_eq11_with_sign(params):
    s = FrictionCompensation(params)
    v = np.array([1.0, -2.0, 0.4, -0.3])  # all >= 6 bands: tanh = sign to 1e-5
    c0 = np.array(params.drive.coulomb)
    c1 = np.array(params.drive.viscous)
    np.testing.assert_allclose(_eval(s, v), c0 * np.sign(v) + c1 * v,
                               atol=5.01 * 2e-5)


def test_odd_symmetry(params):
    s = FrictionCompensation(params)
    for v in ([0.01, -0.03, 0.2, 2.5], [-1e-4, 0.07, -0.5, 0.049]):
        v = np.array(v)
        np.testing.assert_allclose(_eval(s, -v), -_eval(s, v), atol=1e-14)


def test_band_behaviour():
    c0, c1, band = [2.0], [0.0], 0.05
    # Documented: s(2*band) = tanh(2) = 0.964 -> 96% of c0.
    assert friction_torque(c0, c1, [2 * band], band)[0] == pytest.approx(
        2.0 * 0.9640276, abs=1e-6)
    # s(band) = tanh(1) = 0.7616.
    assert friction_torque(c0, c1, [band], band)[0] == pytest.approx(
        2.0 * 0.7615942, abs=1e-6)
    # Near zero it is linear with slope c0/band (smooth, no jump at 0).
    assert friction_torque(c0, c1, [1e-6], band)[0] == pytest.approx(
        2.0 / band * 1e-6, rel=1e-6)
    # A wider band gives less Coulomb torque at the same speed.
    assert (friction_torque(c0, c1, [0.05], 0.1)[0]
            < friction_torque(c0, c1, [0.05], 0.05)[0])
    with pytest.raises(ValueError, match="band"):
        friction_torque(c0, c1, [0.1], 0.0)


def test_band_comes_from_params(params):
    p = dc.replace(params, drive=dc.replace(params.drive, sign_band=0.2))
    s = FrictionCompensation(p)
    assert s.band == 0.2
    # LH at 0.2 rad/s: 5.01 * tanh(1) + 4.58 * 0.2 = 3.815587 + 0.916
    assert _eval(s, [0.2, 0, 0, 0])[0] == pytest.approx(
        5.01 * math.tanh(1.0) + 4.58 * 0.2, abs=1e-12)


def test_nan_and_inf_velocity_give_zero_for_that_joint(params):
    s = FrictionCompensation(params)
    tau = _eval(s, [np.nan, 0.5, np.inf, -np.inf])
    assert np.all(np.isfinite(tau))
    # Only LK (0.5 rad/s) is compensated: 4.30*tanh(10) + 3.25*0.5 = 5.925.
    np.testing.assert_allclose(
        tau, [0.0, 4.30 * math.tanh(10.0) + 3.25 * 0.5, 0.0, 0.0], atol=1e-12)

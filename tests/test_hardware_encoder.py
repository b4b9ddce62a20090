"""CommandEncoder: clipping, zero torque unless valid, fault bits, mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_drake.hardware.encoder import CommandEncoder, ControllerMode
from exo_drake.config.params import ParamError, load_params
from exo_drake.ports import Fault

PARAMS = load_params()
TMAX = PARAMS.limits.torque_max  # 80 Nm (Section II-A)


def command(tau, *, valid=1.0, status_fault=0.0, controller_fault=0.0,
            seq=12.0, utime=36_000.0, t=0.036, dut=None):
    dut = dut or CommandEncoder(PARAMS)
    ctx = dut.CreateDefaultContext()
    ctx.SetTime(t)
    dut.GetInputPort("motor_torque").FixValue(ctx, np.asarray(tau, float))
    for name, v in (("valid", valid), ("status_fault", status_fault),
                    ("status_sequence", seq), ("status_utime", utime)):
        dut.GetInputPort(name).FixValue(ctx, [v])
    if controller_fault is not None:
        dut.GetInputPort("controller_fault").FixValue(ctx, [controller_fault])
    return dut.GetOutputPort("lcm_command").Eval(ctx)


def test_valid_passes_torque_through():
    msg = command([10.0, -20.0, 30.0, -40.0])
    assert list(msg.motor_torque) == [10.0, -20.0, 30.0, -40.0]
    assert msg.enable is True and msg.num_joints == 4
    assert msg.controller_mode == ControllerMode.TRANSPARENT
    assert msg.fault_bits == 0
    assert msg.status_sequence == 12          # answers status 12
    assert msg.utime == 36_000                # 0.036 s of controller clock


def test_clipping_and_nan():
    msg = command([100.0, -100.0, 79.9, math.nan])
    # +-80 Nm limit (eq. 25); NaN replaced by zero; both flagged
    assert list(msg.motor_torque) == [80.0, -80.0, 79.9, 0.0]
    assert msg.fault_bits == Fault.COMMAND_CLIPPED
    assert msg.enable is True


@pytest.mark.parametrize("valid,status_fault", [
    (0.0, Fault.STATUS_STALE),
    (0.0, Fault.STATUS_INVALID),
    (0.0, Fault.DISABLED),
    (1.0, Fault.STATUS_STALE),     # inconsistent inputs: still blocked
    (0.5, 0.0),                    # valid must be exactly 1
    (math.nan, 0.0),
])
def test_not_valid_means_zero_torque(valid, status_fault):
    msg = command([50.0, 50.0, 50.0, 50.0], valid=valid,
                  status_fault=float(status_fault))
    assert list(msg.motor_torque) == [0.0, 0.0, 0.0, 0.0]
    assert msg.enable is False
    assert msg.controller_mode == ControllerMode.OFF
    assert msg.fault_bits == int(status_fault)  # passed through, not clipped


def test_controller_fault_safe_mode_and_or():
    msg = command([5.0, 5.0, 5.0, 500.0],
                  controller_fault=float(Fault.QP_FAILED | Fault.GRF_INVALID))
    # the controller's safe command is still sent (clipped), mode SAFE
    assert list(msg.motor_torque) == [5.0, 5.0, 5.0, 80.0]
    assert msg.controller_mode == ControllerMode.SAFE
    assert msg.fault_bits == (Fault.QP_FAILED | Fault.GRF_INVALID
                              | Fault.COMMAND_CLIPPED)


@pytest.mark.parametrize("bad", [math.nan, -1.0, 2.5, math.inf])
def test_unreadable_fault_disables(bad):
    for kw in ("status_fault", "controller_fault"):
        msg = command([5.0] * 4, **{kw: bad})
        assert list(msg.motor_torque) == [0.0] * 4 and msg.enable is False
        assert msg.fault_bits & Fault.SENSOR_INVALID


def test_controller_fault_optional():
    msg = command([1.0, 2.0, 3.0, 4.0], controller_fault=None)
    assert list(msg.motor_torque) == [1.0, 2.0, 3.0, 4.0]


def test_haptic_mode_and_bad_mode():
    dut = CommandEncoder(PARAMS, controller_mode=ControllerMode.HAPTIC)
    assert command([0.0] * 4, dut=dut).controller_mode == 2
    with pytest.raises(ParamError, match="controller_mode"):
        CommandEncoder(PARAMS, controller_mode=ControllerMode.OFF)


def test_never_beyond_limits_property():
    rng = np.random.default_rng(6)
    dut = CommandEncoder(PARAMS)
    ctx = dut.CreateDefaultContext()
    specials = np.array([math.nan, math.inf, -math.inf, 1e308, -1e308])
    for _ in range(400):
        tau = rng.normal(0.0, 200.0, 4)
        mask = rng.random(4) < 0.2
        tau[mask] = rng.choice(specials, mask.sum())
        valid = float(rng.choice([0.0, 1.0, math.nan, 0.3]))
        sfault = float(rng.choice([0, 0, 8, 16, 32, math.nan]))
        dut.GetInputPort("motor_torque").FixValue(ctx, tau)
        dut.GetInputPort("valid").FixValue(ctx, [valid])
        dut.GetInputPort("status_fault").FixValue(ctx, [sfault])
        dut.GetInputPort("controller_fault").FixValue(ctx, [0.0])
        dut.GetInputPort("status_sequence").FixValue(ctx, [1.0])
        dut.GetInputPort("status_utime").FixValue(ctx, [0.0])
        out = np.array(dut.GetOutputPort("lcm_command").Eval(ctx).motor_torque)
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= TMAX)
        if not (valid == 1.0 and sfault == 0):
            assert np.all(out == 0.0)

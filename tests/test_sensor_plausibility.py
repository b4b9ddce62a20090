"""Plausibility of the controllers' inputs (control/blocks/sensor_plausibility.py):
the ranges of params.plausibility, an implausible reading NaN with its
fault bit, and issue-13 item 1 replayed at a controller's own inputs: one
implausible but finite reading never drives the command to a limit."""

import dataclasses as dc
import math

import numpy as np
import pytest

from exo_drake.runs.bench import DiagramTicker, walking_stream
from exo_drake.config.controller import ControllerConfig
from exo_drake.control.diagrams import (make_simplified_controller,
                                        make_wecc_controller)
from exo_drake.control.blocks.sensor_plausibility import (PlausibilityConfig,
                                                          SensorPlausibility)
from exo_drake.ports import SENSOR_PORTS, Fault

NOMINAL = {"joint_position": [0.1, -0.2, 0.3, -0.4],
           "joint_velocity": [1.0, 2.0, 3.0, -4.0],
           "joint_torque_measured": [5.0, 6.0, 7.0, 8.0],
           "backpack_pitch": [0.05], "backpack_rate": [-0.01],
           "grf_left": [10.0, 300.0], "grf_right": [-5.0, 200.0]}


def _check(sys_, ctx, **changes):
    for name in SENSOR_PORTS:
        sys_.GetInputPort(name).FixValue(
            ctx, np.array(changes.get(name, NOMINAL[name]), dtype=float))
    out = {n: sys_.GetOutputPort(n).Eval(ctx).copy() for n in SENSOR_PORTS}
    return out, int(sys_.GetOutputPort("fault").Eval(ctx)[0])


def test_ranges_from_params(params):
    c = PlausibilityConfig.from_params(params)
    # X2 ranges hip -40..120, knee -120..0 deg, +-5 deg margin.
    np.testing.assert_allclose(np.degrees(c.q_lo), [-45, -125, -45, -125])
    np.testing.assert_allclose(np.degrees(c.q_hi), [125, 5, 125, 5])
    assert (c.v_max, c.tau_max, c.pitch_max, c.rate_max) == (4.5, 100.0, 1.2,
                                                             4.0)
    assert (c.fz_min, c.fz_max, c.mu, c.margin) == (-50.0, 3400.0, 1.0, 50.0)


@pytest.mark.parametrize("port, index, value, bit", [
    ("backpack_rate", 0, 10.0, Fault.SENSOR_INVALID),     # issue 13, item 1
    ("backpack_pitch", 0, -1.3, Fault.SENSOR_INVALID),
    ("joint_velocity", 2, 4.5, Fault.SENSOR_INVALID),      # CORC's shutdown
    ("joint_position", 0, math.radians(126.0), Fault.SENSOR_INVALID),
    ("joint_torque_measured", 0, 500.0, Fault.SENSOR_INVALID),
    ("grf_right", 1, 3500.0, Fault.GRF_INVALID),
    ("grf_left", 0, 400.0, Fault.GRF_INVALID),   # |Fx| > Fz + 50 N
])
def test_implausible_reading_is_nan_with_its_bit(params, port, index, value,
                                                 bit):
    sys_ = SensorPlausibility(params)
    ctx = sys_.CreateDefaultContext()
    out, fault = _check(sys_, ctx)
    assert fault == 0
    for n in SENSOR_PORTS:
        np.testing.assert_array_equal(out[n], NOMINAL[n])
    bad = list(NOMINAL[port])
    bad[index] = value
    out, fault = _check(sys_, ctx, **{port: bad})
    assert fault == bit
    nan = np.isnan(out[port])
    # a foot's force is rejected whole, any other reading alone
    assert nan.tolist() == ([True, True] if port.startswith("grf") else
                            [i == index for i in range(len(bad))])
    for n in SENSOR_PORTS:
        if n != port:
            np.testing.assert_array_equal(out[n], NOMINAL[n])
    # the checks off: everything passes
    off = SensorPlausibility(dc.replace(params, plausibility=dc.replace(
        params.plausibility, enabled=False)))
    out, fault = _check(off, off.CreateDefaultContext(), **{port: bad})
    assert fault == 0 and out[port][index] == value


def test_gauge_beyond_range_passes_on_a_leg_at_its_stop(params):
    """A 250 Nm knee gauge with the knee 0.2 deg past its 0 deg stop is the
    stop's impact (docs/architecture.md "Joint stops"): passed, no fault
    (the joint-stop gate ignores that leg's residual); the other leg's 250
    Nm is rejected."""
    sys_ = SensorPlausibility(params)
    ctx = sys_.CreateDefaultContext()
    out, fault = _check(sys_, ctx,
                        joint_position=[0.3, math.radians(0.2), 0.3, -0.4],
                        joint_torque_measured=[40.0, 250.0, 7.0, 250.0])
    assert fault == Fault.SENSOR_INVALID
    assert out["joint_torque_measured"][:2].tolist() == [40.0, 250.0]
    assert math.isnan(out["joint_torque_measured"][3])


@pytest.fixture(scope="module")
def walk(params):
    return walking_stream(params, 400)   # 1.2 s of the person's gait


@pytest.mark.parametrize("make", ["fused", "diagram", "simplified"])
@pytest.mark.parametrize("port, index, value", [
    ("backpack_rate", 0, 10.0),
    ("joint_torque_measured", 1, 500.0),
    ("joint_torque_measured", 0, 1e30),
])
def test_one_implausible_reading_never_drives_the_command_to_a_limit(
        params, walk, make, port, index, value):
    """Issue 13 item 1 at a controller's own inputs (before: backpack_rate
    10 rad/s turned [10.5, -13.2, 7.2, -23.2] into [-80, -80, -33, -34] Nm
    with no fault; a 500 Nm gauge gave +-80 Nm). Now, on a walking stream
    (clean commands up to 58 Nm), that tick is flagged SENSOR_INVALID; a
    rejected rate gives the safe zero command for that tick, a rejected
    gauge the command of the held estimate (within 1 Nm of the clean one:
    measured 0.06 WECC, 0.73 simplified); 30 ticks later the commands are
    the clean run's within 0.01 Nm (measured 0.003)."""
    ctrl = (make_simplified_controller(params) if make == "simplified" else
            make_wecc_controller(params, ControllerConfig(form=make)))
    runs = []
    for bad in (False, True):
        ticker = DiagramTicker(ctrl, period=params.control_period)
        cmds, faults = [], []
        for k in range(walk.n):
            r = {n: np.array(v, dtype=float) for n, v in walk.tick(k).items()}
            if bad and k == 300:
                r[port][index] = value
            cmds.append(ticker(r).copy())
            faults.append(int(ctrl.GetOutputPort("fault").Eval(
                ticker.context)[0]))
        runs.append((np.array(cmds), np.array(faults)))
    (clean, f_clean), (cmds, f_bad) = runs
    assert f_bad[300] & Fault.SENSOR_INVALID and not f_clean[300] & 2
    assert not np.any(f_bad[301:] & Fault.SENSOR_INVALID)
    if port == "backpack_rate":
        np.testing.assert_array_equal(cmds[300], np.zeros(4))
    else:
        np.testing.assert_allclose(cmds[300], clean[300], atol=1.0)
    np.testing.assert_allclose(cmds[301:330], clean[301:330], atol=2.0)
    np.testing.assert_allclose(cmds[330:], clean[330:], atol=0.01)
    assert np.max(np.abs(cmds[300:])) <= np.max(np.abs(clean[300:])) + 2.0

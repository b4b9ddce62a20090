"""SensorAssembly: q = [pitch, joints], v = [rate, joint rates], NaN check."""

import numpy as np
import pytest

from exo_drake.control.blocks.sensor_assembly import SensorAssembly
from exo_drake.ports import Fault, SENSOR_PORTS


def run(pos, vel, pitch, rate):
    s = SensorAssembly()
    ctx = s.CreateDefaultContext()
    for name, val in (("joint_position", pos), ("joint_velocity", vel),
                      ("backpack_pitch", pitch), ("backpack_rate", rate)):
        s.GetInputPort(name).FixValue(ctx, np.asarray(val, dtype=float))
    return (s.GetOutputPort("q").Eval(ctx), s.GetOutputPort("v").Eval(ctx),
            int(s.GetOutputPort("fault").Eval(ctx)[0]))


def test_ports_follow_contract():
    s = SensorAssembly()
    for name in ("joint_position", "joint_velocity", "backpack_pitch",
                 "backpack_rate"):
        assert s.GetInputPort(name).size() == SENSOR_PORTS[name]
    assert s.GetOutputPort("q").size() == 5 and s.GetOutputPort("v").size() == 5


def test_assembles_generalized_coordinates():
    q, v, fault = run([0.1, -0.2, 0.3, -0.4], [1, 2, 3, 4], [0.05], [-0.5])
    # θ0 first, then the contract's joint order LH, LK, RH, RK.
    np.testing.assert_array_equal(q, [0.05, 0.1, -0.2, 0.3, -0.4])
    np.testing.assert_array_equal(v, [-0.5, 1, 2, 3, 4])
    assert fault == 0


@pytest.mark.parametrize("which", range(4))
def test_non_finite_sensor_sets_fault_and_passes_through(which):
    vals = [np.zeros(4), np.zeros(4), np.zeros(1), np.zeros(1)]
    vals[which][0] = np.nan if which % 2 == 0 else np.inf
    q, v, fault = run(*vals)
    assert fault == Fault.SENSOR_INVALID
    assert not (np.isfinite(q).all() and np.isfinite(v).all())

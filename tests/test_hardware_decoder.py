"""StatusDecoder: validation, held outputs, watchdog and dead-man."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator

from exo_drake.hardware.decoder import StatusDecoder
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.serializer import UndecodableMessage
from exo_drake.params import ParamError, load_params
from exo_drake.ports import SENSOR_PORTS, Fault

PARAMS = load_params()
H = PARAMS.control_period

Q = [0.1, -0.2, 0.3, -0.4]


def status(seq: int, utime: int, **fields) -> exo_status:
    m = exo_status()
    m.utime, m.sequence, m.num_joints = utime, seq, 4
    m.joint_position = list(Q)
    m.joint_velocity = [1.0, 2.0, 3.0, 4.0]
    m.joint_torque = [5.0, 6.0, 7.0, 8.0]
    m.backpack_pitch, m.backpack_rate = 0.05, -0.01
    m.grf_left, m.grf_right = [10.0, 300.0], [-5.0, 200.0]
    m.has_horizontal_grf, m.enable = True, True
    for k, v in fields.items():
        setattr(m, k, v)
    return m


class Harness:
    """The decoder alone in a Simulator; ``send`` fixes the input between
    two ticks, ``tick(n)`` advances to the middle after n more ticks."""

    def __init__(self, **kwargs):
        self.dut = StatusDecoder(PARAMS, **kwargs)
        self.sim = Simulator(self.dut)
        self.ctx = self.sim.get_mutable_context()
        self.k = -1  # index of the last tick run
        self.send(exo_status())  # what a subscriber holds before any message

    def send(self, msg) -> None:
        self.dut.GetInputPort("lcm_status").FixValue(self.ctx, Value[object](msg))

    def tick(self, n: int = 1) -> None:
        self.k += n
        self.sim.AdvanceTo(self.k * H + 0.5 * H)

    def out(self, name: str) -> np.ndarray:
        return self.dut.GetOutputPort(name).Eval(self.ctx).copy()

    def fault(self) -> int:
        return int(self.out("fault")[0])

    def valid(self) -> float:
        return float(self.out("valid")[0])


def test_ports_match_sensor_contract():
    dut = StatusDecoder(PARAMS)
    for name, size in SENSOR_PORTS.items():
        assert dut.GetOutputPort(name).size() == size
    for name in ("enable", "fault", "valid", "status_sequence",
                 "status_utime", "has_horizontal_grf"):
        assert dut.GetOutputPort(name).size() == 1
    # the default timeout is 3 control periods (issue 6)
    assert dut.timeout == pytest.approx(3 * H)


def test_before_any_message_stale_and_zero():
    h = Harness()
    h.tick()
    # no status yet: watchdog fault only, outputs zero, not valid
    assert h.fault() == Fault.STATUS_STALE
    assert h.valid() == 0.0
    assert np.all(h.out("joint_position") == 0.0)
    assert h.out("status_sequence")[0] == -1.0


def test_valid_message_is_output():
    h = Harness()
    h.tick()
    h.send(status(7, 21_000))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0 and h.out("enable")[0] == 1.0
    np.testing.assert_array_equal(h.out("joint_position"), Q)
    np.testing.assert_array_equal(h.out("joint_velocity"), [1, 2, 3, 4])
    np.testing.assert_array_equal(h.out("joint_torque_measured"), [5, 6, 7, 8])
    np.testing.assert_array_equal(h.out("backpack_pitch"), [0.05])
    np.testing.assert_array_equal(h.out("backpack_rate"), [-0.01])
    np.testing.assert_array_equal(h.out("grf_left"), [10, 300])
    np.testing.assert_array_equal(h.out("grf_right"), [-5, 200])
    assert h.out("status_sequence")[0] == 7.0
    assert h.out("status_utime")[0] == 21_000.0


def test_fsr_mode_ignores_fx():
    h = Harness()
    h.send(status(1, 1000, has_horizontal_grf=False,
                  grf_left=[math.nan, 300.0], grf_right=[1e9, 200.0]))
    h.tick()
    # Fx is not used with FSR insoles: NaN / absurd Fx accepted, output 0
    assert h.fault() == 0 and h.valid() == 1.0
    np.testing.assert_array_equal(h.out("grf_left"), [0.0, 300.0])
    np.testing.assert_array_equal(h.out("grf_right"), [0.0, 200.0])
    assert h.out("has_horizontal_grf")[0] == 0.0


BAD = {
    "num_joints_3": dict(num_joints=3, joint_position=Q[:3],
                         joint_velocity=[0.0] * 3, joint_torque=[0.0] * 3),
    "num_joints_5": dict(num_joints=5, joint_position=Q + [0.0],
                         joint_velocity=[0.0] * 5, joint_torque=[0.0] * 5),
    "array_size": dict(joint_velocity=[0.0] * 3),  # hand-made, inconsistent
    "grf_size": dict(grf_left=[300.0]),
    "nan_velocity": dict(joint_velocity=[0.0, math.nan, 0.0, 0.0]),
    "inf_torque": dict(joint_torque=[0.0, 0.0, -math.inf, 0.0]),
    "nan_pitch": dict(backpack_pitch=math.nan),
    "nan_fx": dict(grf_right=[math.nan, 100.0]),  # Fx used: horizontal GRF
    # hip range -40..120 deg plus the 5 deg margin -> 126 deg is outside
    "hip_126deg": dict(joint_position=[math.radians(126), -0.2, 0.3, -0.4]),
    # knee range -120..0 deg plus 5 deg -> +6 deg (hyperextension) is outside
    "knee_plus_6deg": dict(joint_position=[0.1, -0.2, 0.3, math.radians(6)]),
    "pitch_1.3": dict(backpack_pitch=1.3),          # |pitch| > 1.2 rad
    "grf_6000": dict(grf_left=[10.0, 6000.0]),      # > 5000 N
    "fz_minus_60": dict(grf_right=[0.0, -60.0]),    # below -50 N
    "repeated_sequence": dict(sequence=1),          # same as the first
    "old_sequence": dict(sequence=0),
    "utime_backwards": dict(utime=500),             # first had 1000
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_message_faults_and_holds(case):
    h = Harness()
    h.send(status(1, 1000))
    h.tick()
    assert h.valid() == 1.0
    fields = {"sequence": 2, "utime": 4000}
    fields.update(BAD[case])
    bad = status(fields.pop("sequence"), fields.pop("utime"), **fields)
    h.send(bad)
    h.tick()
    assert h.fault() == Fault.STATUS_INVALID, h.dut.decoder_state(h.ctx)
    assert h.valid() == 0.0
    # outputs hold the first message's values, sequence/utime too
    np.testing.assert_array_equal(h.out("joint_position"), Q)
    np.testing.assert_array_equal(h.out("grf_left"), [10, 300])
    assert h.out("status_sequence")[0] == 1.0
    assert h.out("status_utime")[0] == 1000.0
    assert h.dut.decoder_state(h.ctx).num_rejected == 1
    # recovery: the next fresh valid message clears the fault at once
    h.send(status(3, 7000))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0
    assert h.out("status_sequence")[0] == 3.0


@pytest.mark.parametrize("msg", [
    UndecodableMessage("exo_status", 15, "ValueError: Decode error"),
    exo_command(),
    None,
], ids=["undecodable", "wrong_type", "none"])
def test_non_status_objects_fault(msg):
    h = Harness()
    h.send(msg)
    h.tick()
    assert h.fault() == Fault.STATUS_INVALID | Fault.STATUS_STALE
    assert h.valid() == 0.0


def test_angle_margin_accepts_slight_overrange():
    h = Harness()
    # 124 deg hip is past the 120 deg range but inside the 5 deg margin
    h.send(status(1, 1000, joint_position=[math.radians(124), -0.2, 0.3, -0.4]))
    h.tick()
    assert h.fault() == 0
    h2 = Harness(angle_margin=0.0)
    h2.send(status(1, 1000, joint_position=[math.radians(124), -0.2, 0.3, -0.4]))
    h2.tick()
    assert h2.fault() == Fault.STATUS_INVALID | Fault.STATUS_STALE


def test_sequence_wraparound_is_newer():
    h = Harness()
    h.send(status(2 ** 31 - 1, 1000))
    h.tick()
    h.send(status(-2 ** 31, 4000))  # int32 wraps: one step newer
    h.tick()
    assert h.fault() == 0 and h.out("status_sequence")[0] == -2 ** 31


def test_watchdog_stale_after_timeout_and_recovery():
    h = Harness()
    h.send(status(1, 1000))
    h.tick()                       # accepted at tick k0
    k0 = h.k
    # The message stays in the subscriber: byte-identical = no news.
    h.tick()                       # k0 + 1: 1 period without news
    assert h.valid() == 1.0
    h.tick()                       # k0 + 2
    assert h.valid() == 1.0 and h.fault() == 0
    h.tick()                       # k0 + 3: timeout (3 periods) reached
    assert h.k == k0 + 3
    assert h.fault() == Fault.STATUS_STALE and h.valid() == 0.0
    np.testing.assert_array_equal(h.out("joint_position"), Q)  # held
    assert h.dut.decoder_state(h.ctx).num_rejected == 0  # silence != invalid
    h.tick(5)
    assert h.fault() == Fault.STATUS_STALE
    # resume: the first fresh valid message clears STALE at its tick
    h.send(status(2, 30_000, joint_position=[0.2, -0.3, 0.4, -0.5]))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0
    np.testing.assert_array_equal(h.out("joint_position"), [0.2, -0.3, 0.4, -0.5])


def test_custom_timeout():
    h = Harness(timeout=10 * H)
    h.send(status(1, 1000))
    h.tick()
    h.tick(9)
    assert h.valid() == 1.0   # 9 periods < 10
    h.tick()
    assert h.fault() == Fault.STATUS_STALE


@pytest.mark.parametrize("timeout", [0.0, 0.5 * H, math.inf, math.nan, 11.0])
def test_bad_timeout_raises(timeout):
    with pytest.raises(ParamError, match="timeout"):
        StatusDecoder(PARAMS, timeout=timeout)


def test_dead_man_released_disables():
    h = Harness()
    h.send(status(1, 1000))
    h.tick()
    h.send(status(2, 4000, enable=False, joint_position=[0.2, -0.3, 0.4, -0.5]))
    h.tick()
    # a valid message with enable false: values update, but not valid
    assert h.fault() == Fault.DISABLED and h.valid() == 0.0
    assert h.out("enable")[0] == 0.0
    np.testing.assert_array_equal(h.out("joint_position"), [0.2, -0.3, 0.4, -0.5])
    h.send(status(3, 7000, enable=True))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0

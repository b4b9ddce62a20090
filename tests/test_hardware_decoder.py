"""StatusDecoder: validation, plausibility (held elements), sequence and
clock jumps (resync), held outputs, watchdog and dead-man."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator

from exo_drake.hardware.decoder import StatusDecoder
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.serializer import UndecodableMessage
from exo_drake.config.params import ParamError, load_params
from exo_drake.ports import LOAD_CELL_PORTS, SENSOR_PORTS, Fault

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

    def __init__(self, params=PARAMS, **kwargs):
        self.dut = StatusDecoder(params, **kwargs)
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


# Malformed: rejected as a whole (STATUS_INVALID, zero torque, all held).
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
    "repeated_sequence": dict(sequence=1),          # same as the first
    "old_sequence": dict(sequence=0),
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


# Finite but implausible (params.Plausibility): that element is held at its
# last plausible value, the rest of the message is taken, the status stays
# valid (the controller computes from the held value), and a fault bit says
# so. (port, index of the held elements, fault bit, message fields)
IMPLAUSIBLE = {
    # hip range -40..120 deg plus the 5 deg margin -> 126 deg is outside
    "hip_126deg": ("joint_position", [0], Fault.SENSOR_INVALID,
                   dict(joint_position=[math.radians(126), -0.25, 0.3, -0.4])),
    # knee range -120..0 deg plus 5 deg -> +6 deg (hyperextension) is outside
    "knee_plus_6deg": ("joint_position", [3], Fault.SENSOR_INVALID,
                       dict(joint_position=[0.1, -0.25, 0.3, math.radians(6)])),
    # the robot stack shuts down at 4.5 rad/s
    "speed_4.5": ("joint_velocity", [2], Fault.SENSOR_INVALID,
                  dict(joint_velocity=[1.0, 2.0, -4.5, 4.0])),
    # +-100 Nm range of the gauges; 500 Nm and 1e30 of the issue
    "torque_500": ("joint_torque_measured", [1], Fault.SENSOR_INVALID,
                   dict(joint_torque=[5.0, 500.0, 7.0, 8.0])),
    "torque_1e30": ("joint_torque_measured", [0, 3], Fault.SENSOR_INVALID,
                    dict(joint_torque=[1e30, 6.0, 7.0, -1e30])),
    # in range, but 66 Nm in one 3 ms period > 2e4 Nm/s x 3 ms = 60 Nm
    "torque_step_66": ("joint_torque_measured", [2], Fault.SENSOR_INVALID,
                       dict(joint_torque=[5.0, 6.0, 73.0, 8.0])),
    "pitch_1.3": ("backpack_pitch", [0], Fault.SENSOR_INVALID,
                  dict(backpack_pitch=1.3)),          # |pitch| > 1.2 rad
    # the backpack_rate = 10 rad/s (> 4 rad/s)
    "pitch_rate_10": ("backpack_rate", [0], Fault.SENSOR_INVALID,
                      dict(backpack_rate=10.0)),
    "fz_3500": ("grf_left", [0, 1], Fault.GRF_INVALID,
                dict(grf_left=[10.0, 3500.0])),       # > 3400 N
    "fz_minus_60": ("grf_right", [0, 1], Fault.GRF_INVALID,
                    dict(grf_right=[0.0, -60.0])),    # below -50 N
    # |Fx| <= 1.0 Fz + 50 N: 360 N of shear on 300 N of load would slip
    "fx_outside_cone": ("grf_left", [0, 1], Fault.GRF_INVALID,
                        dict(grf_left=[360.0, 300.0])),
}


@pytest.mark.parametrize("case", sorted(IMPLAUSIBLE))
def test_implausible_element_held_with_fault_bit(case):
    port, idx, bit, fields = IMPLAUSIBLE[case]
    h = Harness()
    h.send(status(1, 1000))
    h.tick()
    before = {n: h.out(n) for n in SENSOR_PORTS}
    new = dict(joint_position=[0.1, -0.25, 0.3, -0.4],
               joint_velocity=[1.5, 2.0, 3.0, 4.0],
               joint_torque=[5.0, 6.0, 7.0, 8.5], backpack_rate=-0.02,
               grf_right=[-5.0, 210.0])
    new.update(fields)
    msg = status(2, 4000, **new)
    h.send(msg)
    h.tick()
    s = h.dut.decoder_state(h.ctx)
    assert h.fault() == bit and h.valid() == 1.0, s
    assert s.num_accepted == 2 and s.num_held == len(idx)
    assert port in s.last_error
    expected = {n: v.copy() for n, v in StatusDecoder.parse(msg)[0].items()
                if n in SENSOR_PORTS}
    expected[port][idx] = before[port][idx]        # held
    for n in SENSOR_PORTS:
        np.testing.assert_array_equal(h.out(n), expected[n], err_msg=n)
    assert h.out("status_sequence")[0] == 2.0      # the message was taken
    # the next plausible reading clears the bit
    h.send(status(3, 7000))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0


def test_gauge_step_believed_when_it_persists():
    # a real 90 Nm step (6 -> 96 Nm) at the left knee: held one tick
    # (90 > 60 Nm), taken at the next (120 Nm allowed after two periods)
    h = Harness()
    h.send(status(1, 1000))
    h.tick()
    h.send(status(2, 4000, joint_torque=[5.0, 96.0, 7.0, 8.0]))
    h.tick()
    assert h.fault() == Fault.SENSOR_INVALID
    assert h.out("joint_torque_measured")[1] == 6.0
    h.send(status(3, 7000, joint_torque=[5.0, 96.0, 7.0, 8.0]))
    h.tick()
    assert h.fault() == 0 and h.out("joint_torque_measured")[1] == 96.0
    # a one-sample spike, by contrast, is never seen
    for k, tau in ((4, 30.0), (5, 96.0)):
        h.send(status(k, 1000 + 3000 * (k - 1),
                      joint_torque=[5.0, tau, 7.0, 8.0]))
        h.tick()
    assert h.out("joint_torque_measured")[1] == 96.0


def test_element_held_for_the_timeout_is_stale():
    h = Harness()
    h.send(status(1, 1000))
    h.tick()
    # a gauge stuck at 500 Nm: held twice, stale (zero torque) at the third
    for k in (2, 3, 4):
        h.send(status(k, 1000 + 3000 * (k - 1),
                      joint_torque=[5.0, 500.0, 7.0, 8.0]))
        h.tick()
        stale = k == 4
        assert h.valid() == (0.0 if stale else 1.0), k
        assert h.fault() == Fault.SENSOR_INVALID | (
            Fault.STATUS_STALE if stale else 0)
    assert h.out("joint_torque_measured")[1] == 6.0
    h.send(status(5, 13000))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0
    # an element implausible from the first message on has nothing to
    # hold: stale at once
    h2 = Harness()
    h2.send(status(1, 1000, backpack_rate=10.0))
    h2.tick()
    assert h2.fault() == Fault.SENSOR_INVALID | Fault.STATUS_STALE
    assert h2.valid() == 0.0


def test_end_stop_impact_on_the_gauge_is_held_fresh_without_fault():
    """The knee-stop impact of a simulated heel strike (knee gauge 13 -> 136
    -> 256 -> 247 -> 202 Nm over 4 ticks with the knee 0.1-0.3 deg past its
    0 deg stop, docs/architecture.md "Joint stops"): out of range (100 Nm)
    and rate (60 Nm a period), so held at 13 Nm, but the leg is at its stop:
    fresh, no fault, valid (the controllers ignore that leg's gauges there).
    The same readings with the knee 5 deg off its stop go stale at the third
    (test above)."""
    for knee, stale_at in ((math.radians(0.2), None), (-0.09, 4)):
        h = Harness()
        h.send(status(1, 1000, joint_torque=[5.0, 13.0, 7.0, 8.0]))
        h.tick()
        for k, tau in enumerate((136.0, 256.0, 247.0, 202.0), start=2):
            h.send(status(k, 1000 + 3000 * (k - 1),
                          joint_position=[0.3, knee, 0.3, -0.4],
                          joint_torque=[5.0, tau, 7.0, 8.0]))
            h.tick()
            assert h.out("joint_torque_measured")[1] == 13.0, (knee, k)
            if stale_at is None:
                assert h.fault() == 0 and h.valid() == 1.0, k
            else:
                assert h.fault() & Fault.SENSOR_INVALID
                assert h.valid() == (0.0 if k >= stale_at else 1.0), k


def test_plausibility_checks_can_be_disabled():
    p = dc.replace(PARAMS, plausibility=dc.replace(PARAMS.plausibility,
                                                   enabled=False))
    h = Harness(params=p)
    h.send(status(1, 1000, joint_torque=[500.0, 6.0, 7.0, 8.0],
                  backpack_rate=10.0))
    h.tick()
    assert h.fault() == 0 and h.out("joint_torque_measured")[0] == 500.0
    # finiteness is still checked
    h.send(status(2, 4000, joint_torque=[math.nan, 6.0, 7.0, 8.0]))
    h.tick()
    assert h.fault() == Fault.STATUS_INVALID


def test_angle_margin_from_params():
    h = Harness()
    # 124 deg hip is past the 120 deg range but inside the 5 deg margin
    h.send(status(1, 1000, joint_position=[math.radians(124), -0.2, 0.3, -0.4]))
    h.tick()
    assert h.fault() == 0
    p = dc.replace(PARAMS, plausibility=dc.replace(PARAMS.plausibility,
                                                   angle_margin_deg=0.0))
    h2 = Harness(params=p)
    h2.send(status(1, 1000))
    h2.tick()
    h2.send(status(2, 4000, joint_position=[math.radians(124), -0.2, 0.3, -0.4]))
    h2.tick()
    assert h2.fault() == Fault.SENSOR_INVALID
    np.testing.assert_array_equal(h2.out("joint_position"), Q)


# -- sequence and clock jumps: held, resync after 3 consistent messages ------
def _stream(h, k0, n, seq0, utime0):
    """Send n statuses continuing (seq0, utime0) one period apart."""
    for i in range(n):
        h.send(status(seq0 + i, utime0 + 3000 * i))
        h.tick()


@pytest.mark.parametrize("jump,n", [
    (dict(sequence=2, utime=2 ** 62), 2000),         # the 2^62 ...
    (dict(sequence=2 + 100_000, utime=4000), 2000),  # ... and sequence + 1e5
    (dict(sequence=2, utime=500), 100),              # clock backwards
    (dict(sequence=-2 ** 31 + 7, utime=4000), 100),  # sign bit flipped
])
def test_one_jump_is_held_and_the_stream_goes_on(jump, n):
    h = Harness()
    h.send(status(1, 1000))
    h.tick()
    h.send(status(jump["sequence"], jump["utime"],
                  joint_position=[0.5, -0.5, 0.5, -0.5]))
    h.tick()
    s = h.dut.decoder_state(h.ctx)
    # held like a lost status: not blocking, values and reference kept
    assert h.fault() == Fault.STATUS_RESYNC and h.valid() == 1.0, s
    np.testing.assert_array_equal(h.out("joint_position"), Q)
    assert h.out("status_sequence")[0] == 1.0 and s.num_jumps == 1
    # the real stream continues: taken at once, for as long as it goes on
    for k in range(2, 2 + n):
        h.send(status(k, 1000 + 3000 * (k - 1)))
        h.tick()
        assert h.fault() == 0 and h.valid() == 1.0, k
    assert h.dut.decoder_state(h.ctx).num_resyncs == 0


@pytest.mark.parametrize("restart_utime", [0, 30_000], ids=["clock_reset",
                                                            "clock_continues"])
def test_restarted_bridge_taken_over_after_three(restart_utime):
    h = Harness()
    _stream(h, 0, 5, 1000, 3_000_000)           # an old stream at seq 1000
    # the bridge restarts: sequence from 0 (clock reset to 0, or a wall
    # clock that goes on); first two held, the third taken
    for i in range(3):
        h.send(status(i, restart_utime + 3000 * i,
                      joint_position=[0.2, -0.3, 0.4, -0.5]))
        h.tick()
        s = h.dut.decoder_state(h.ctx)
        if i < 2:
            assert h.fault() == Fault.STATUS_RESYNC and h.valid() == 1.0
            assert h.out("status_sequence")[0] == 1004
        else:
            # taken before the watchdog went stale: no zero-torque tick
            assert h.fault() == 0 and h.valid() == 1.0
            assert h.out("status_sequence")[0] == 2 and s.num_resyncs == 1
            np.testing.assert_array_equal(h.out("joint_position"),
                                          [0.2, -0.3, 0.4, -0.5])


def test_interleaved_foreign_stream_never_taken():
    # a second bridge on the channel: its statuses continue each other, but
    # each accepted status of ours drops the candidate
    h = Harness()
    for k in range(1, 40):
        h.send(status(k, 1000 + 3000 * (k - 1)))
        h.tick()
        assert h.fault() == 0
        h.send(status(50_000 + k, 10 ** 9 + 3000 * k))
        h.tick()
        assert h.fault() == Fault.STATUS_RESYNC
    s = h.dut.decoder_state(h.ctx)
    assert s.num_resyncs == 0 and s.sequence == 39


def test_bad_resync_count_raises():
    with pytest.raises(ParamError, match="resync_count"):
        StatusDecoder(PARAMS, resync_count=0)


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
    # resume: the first fresh valid message clears STALE at its tick (its
    # sequence and clock both 9 periods on: 8 statuses were lost)
    h.send(status(10, 28_000, joint_position=[0.2, -0.3, 0.4, -0.5]))
    h.tick()
    assert h.fault() == 0 and h.valid() == 1.0
    np.testing.assert_array_equal(h.out("joint_position"), [0.2, -0.3, 0.4, -0.5])
    # a bridge that went silent for longer than the timeout without
    # counting (sequence +1, clock 30 ms on) resumes after 3 statuses
    h.tick(10)
    for i in range(3):
        h.send(status(11 + i, 58_000 + 3000 * i))
        h.tick()
        assert h.fault() == (Fault.STATUS_STALE | Fault.STATUS_RESYNC
                             if i < 2 else 0)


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


def test_load_cells_pass_when_the_status_has_them_and_are_nan_without():
    """has_load_cells true: the load_cell ports are the message's readings
    (NaN for a non-finite one, for the controller's fallback); false (the
    X2 as sold): NaN whatever the fields hold; neither is a fault."""
    h = Harness()
    h.send(status(1, 3000, has_load_cells=True,
                  load_cell_left=[5.0, -400.0], load_cell_right=[-3.0, -250.0]))
    h.tick()
    np.testing.assert_array_equal(h.out("load_cell_left"), [5.0, -400.0])
    np.testing.assert_array_equal(h.out("load_cell_right"), [-3.0, -250.0])
    assert h.fault() == 0
    h.send(status(2, 6000, has_load_cells=True,
                  load_cell_left=[np.nan, -400.0],
                  load_cell_right=[-3.0, -250.0]))
    h.tick()
    assert np.isnan(h.out("load_cell_left")[0])
    assert h.out("load_cell_left")[1] == -400.0 and h.fault() == 0
    h.send(status(3, 9000, has_load_cells=False, load_cell_left=[1.0, 2.0],
                  load_cell_right=[3.0, 4.0]))
    h.tick()
    assert np.isnan(h.out("load_cell_left")).all()
    assert np.isnan(h.out("load_cell_right")).all()
    assert h.fault() == 0 and h.valid() == 1.0
    for name, n in LOAD_CELL_PORTS.items():
        assert h.dut.GetOutputPort(name).size() == n

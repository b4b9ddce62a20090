"""Robot-side bridge LeafSystems (no station): the status encoder and the
command gate's own safety checks (dead-man, enable, watchdog,
status_sequence, +-80 Nm) and robot-side limits (speed and drive-torque
shutdowns, e-stop, joint position limits); the robot loop's status timing
faults."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.link import CommandInbox
from exo_drake.hardware.robot_loop import StatusFaults
from exo_drake.hardware.robot_safety import RobotCommandGate, RobotFault
from exo_drake.hardware.robot_status import (RobotStatusEncoder, status_tick,
                                             wrap_int32)
from exo_drake.config.params import ParamError, load_params
from exo_drake.ports import SENSOR_PORTS

PARAMS = load_params()
H = PARAMS.control_period


def command(seq: int, tau=(10.0, -20.0, 30.0, -40.0), enable=True,
            utime=None, **fields) -> exo_command:
    m = exo_command()
    m.utime = 1000 * seq + 30 if utime is None else utime
    m.status_sequence = seq
    m.num_joints = 4
    m.motor_torque = list(tau)
    m.enable = enable
    m.controller_mode = 1
    m.fault_bits = 0
    for k, v in fields.items():
        setattr(m, k, v)
    return m


class Gate:
    """The gate alone in a Simulator; the test plays bus and controller.
    Insecure by default (the gate's other checks; authentication:
    tests/test_hardware_auth.py)."""

    def __init__(self, **kwargs):
        kwargs.setdefault("auth", MessageAuth.insecure())
        self.gate = RobotCommandGate(PARAMS, **kwargs)
        self.sim = Simulator(self.gate)
        self.ctx = self.sim.get_mutable_context()
        self.port = self.gate.GetInputPort("lcm_command")
        self.port.FixValue(self.ctx, AbstractValue.Make(CommandInbox()))
        self.sim.Initialize()
        self.k = 0
        self.batch = 0
        self.sequence = 0

    def encode(self, msg) -> bytes:
        """Bytes as the controller would send them: a command's unset link
        fields filled (this robot's session, controller session 1, the
        next sequence), signed with the gate's key; bytes as they are."""
        if isinstance(msg, (bytes, bytearray)):
            return bytes(msg)
        msg = copy.copy(msg)
        if isinstance(msg, exo_command):
            if not msg.robot_session:
                msg.robot_session = self.gate.robot_session
            if not msg.session:
                msg.session = 1
            if not msg.sequence:
                self.sequence += 1
                msg.sequence = self.sequence
        return self.gate.auth.sign_message(msg)

    def tick(self, msg=None, dead_man=None):
        """Hand the gate the message(s) received (if any: one, or a list in
        arrival order), run to just after the latch of tick k; returns
        (torque, fault bits)."""
        if msg is not None:
            msgs = msg if isinstance(msg, list) else [msg]
            self.batch += 1
            self.port.FixValue(self.ctx, AbstractValue.Make(CommandInbox(
                self.batch, tuple(self.encode(m) for m in msgs))))
        if dead_man is not None:
            self.gate.GetInputPort("dead_man").FixValue(self.ctx, [dead_man])
        self.sim.AdvanceTo(self.k * H + 0.5 * H)
        self.k += 1
        tau = self.gate.GetOutputPort("motor_torque").Eval(self.ctx).copy()
        fault = int(self.gate.GetOutputPort("fault").Eval(self.ctx)[0])
        # (INSECURE is set on every tick of an insecure gate: not shown)
        return tau, fault & ~int(RobotFault.INSECURE)


def test_status_encoder_fields_clock_and_sequence():
    enc = RobotStatusEncoder(PARAMS, has_horizontal_grf=False)
    ctx = enc.CreateDefaultContext()
    # irrational values: every bit of the doubles must survive LCM
    values = {name: (np.arange(n) + 1.0) * math.pi / (7 + i)
              for i, (name, n) in enumerate(SENSOR_PORTS.items())}
    for name, v in values.items():
        enc.GetInputPort(name).FixValue(ctx, v)
    ctx.SetTime(7 * H)  # the 8th publish of a 333 Hz bridge
    m = enc.GetOutputPort("lcm_status").Eval(ctx)
    assert m.utime == 21000 and m.sequence == 7 and m.num_joints == 4
    assert list(m.joint_position) == list(values["joint_position"])
    assert list(m.joint_torque) == list(values["joint_torque_measured"])
    assert m.backpack_pitch == values["backpack_pitch"][0]
    assert list(m.grf_right) == list(values["grf_right"])
    assert m.has_horizontal_grf is False
    assert m.has_load_cells is False   # load_cell ports unconnected: none
    assert m.enable is True  # dead_man unconnected = pressed
    enc.GetInputPort("dead_man").FixValue(ctx, [0.0])
    assert enc.GetOutputPort("lcm_status").Eval(ctx).enable is False
    # exact doubles survive the LCM encoding
    back = exo_status.decode(m.encode())
    assert list(back.joint_velocity) == list(values["joint_velocity"])
    assert back.backpack_rate == values["backpack_rate"][0]
    # tick index robust to accumulated float error; int32 wraparound
    assert status_tick(sum([H] * 30), H) == 30
    assert status_tick(30 * H - 1e-15, H) == 30
    assert wrap_int32(2 ** 31) == -2 ** 31


def test_valid_command_applied_from_its_latch():
    g = Gate()
    tau, fault = g.tick()  # tick 0: nothing received yet
    assert list(tau) == [0.0] * 4 and fault == RobotFault.COMMAND_STALE
    # a command answering status 1 (the last one sent at tick 1) is applied
    tau, fault = g.tick(command(1))
    np.testing.assert_array_equal(tau, [10.0, -20.0, 30.0, -40.0])
    assert fault == 0 and g.gate.GetOutputPort("enabled").Eval(g.ctx)[0] == 1


def test_clip_to_torque_limit():
    g = Gate()
    g.tick()
    # beyond 80 Nm but below the 100 Nm drive-torque shutdown: clipped
    tau, fault = g.tick(command(1, tau=(95.0, -99.9, 79.0, -81.0)))
    np.testing.assert_array_equal(tau, [80.0, -80.0, 79.0, -80.0])
    assert fault == RobotFault.CLIPPED


def _set(g, **inputs):
    for name, v in inputs.items():
        g.gate.GetInputPort(name).FixValue(g.ctx, np.atleast_1d(v))


def _shut_down(g) -> float:
    return float(g.gate.GetOutputPort("shut_down").Eval(g.ctx)[0])


def test_runaway_command_shuts_down_until_reenabled():
    g = Gate()
    g.tick()
    g.tick(command(1))
    # a command asking 100 Nm of a drive (CORC's max_torque): zero at once
    tau, fault = g.tick(command(2, tau=(10.0, 100.0, 0.0, 0.0)))
    assert list(tau) == [0.0] * 4 and fault == RobotFault.OVERTORQUE
    assert _shut_down(g) == 1.0
    # latched: good commands change nothing while the dead-man stays pressed
    for _ in range(5):
        tau, fault = g.tick(command(g.k))
        assert list(tau) == [0.0] * 4 and fault == RobotFault.OVERTORQUE
    # re-enable: release the dead-man, press it again
    tau, fault = g.tick(command(g.k), dead_man=0.0)
    assert fault == RobotFault.OVERTORQUE | RobotFault.DEAD_MAN
    tau, fault = g.tick(command(g.k), dead_man=1.0)
    assert fault == 0 and tau[0] == 10.0 and _shut_down(g) == 0.0
    assert g.gate.gate_state(g.ctx).num_shutdowns == 1


def test_overspeed_shuts_down_and_rearms_only_when_slow():
    g = Gate()
    _set(g, joint_velocity=[0.0, 3.2, 0.0, 0.0])   # the hardware peak: fine
    g.tick()
    tau, fault = g.tick(command(1))
    assert fault == 0 and tau[0] == 10.0
    _set(g, joint_velocity=[0.0, 0.0, -4.5, 0.0])  # CORC's 4.5 rad/s
    tau, fault = g.tick(command(2))
    assert list(tau) == [0.0] * 4 and fault == RobotFault.OVERSPEED
    _set(g, joint_velocity=[0.0, 0.0, -1.0, 0.0])
    assert g.tick(command(3))[1] == RobotFault.OVERSPEED   # still latched
    # re-pressed while a joint is still too fast: stays down
    g.tick(command(4), dead_man=0.0)
    _set(g, joint_velocity=[0.0, 0.0, 5.0, 0.0])
    assert g.tick(command(5), dead_man=1.0)[1] == RobotFault.OVERSPEED
    _set(g, joint_velocity=[0.0, 0.0, 0.5, 0.0])
    assert g.tick(command(6))[1] == RobotFault.OVERSPEED  # needs a new press
    g.tick(command(7), dead_man=0.0)
    assert g.tick(command(8), dead_man=1.0)[1] == 0
    _set(g, joint_velocity=[math.nan, 0.0, 0.0, 0.0])  # NaN: fail safe
    assert g.tick(command(9))[1] == RobotFault.OVERSPEED


def test_e_stop_separate_from_dead_man():
    g = Gate()
    g.tick()
    g.tick(command(1))
    # the e-stop with the dead-man still pressed: zero, latched
    _set(g, e_stop=1.0)
    tau, fault = g.tick(command(2))
    assert list(tau) == [0.0] * 4 and fault == RobotFault.E_STOP
    _set(g, e_stop=0.0)                    # released: still down
    assert g.tick(command(3))[1] == RobotFault.E_STOP
    # a dead-man cycle with the e-stop pressed again does not re-enable
    _set(g, e_stop=1.0)
    g.tick(command(4), dead_man=0.0)
    assert g.tick(command(5), dead_man=1.0)[1] == RobotFault.E_STOP
    _set(g, e_stop=0.0)
    g.tick(command(6), dead_man=0.0)
    tau, fault = g.tick(command(7), dead_man=1.0)
    assert fault == 0 and tau[1] == -20.0


def test_joint_position_limits_remove_outward_torque():
    g = Gate()
    g.tick()
    # left knee 3 deg past its 0 deg stop, right hip 2 deg below -40 deg
    _set(g, joint_position=[0.3, math.radians(3), math.radians(-42), -0.5])
    tau, fault = g.tick(command(1, tau=(10.0, 20.0, -30.0, -40.0)))
    # the knee's extension torque and the hip's extension torque go; the
    # in-range joints keep theirs
    np.testing.assert_array_equal(tau, [10.0, 0.0, 0.0, -40.0])
    assert fault == RobotFault.POSITION_LIMIT
    # torque back into the range is applied
    tau, fault = g.tick(command(2, tau=(10.0, -20.0, 30.0, -40.0)))
    np.testing.assert_array_equal(tau, [10.0, -20.0, 30.0, -40.0])
    assert fault == 0


def test_robot_limits_off():
    g = Gate(limits=False)
    _set(g, e_stop=1.0, joint_velocity=[9.0] * 4,
         joint_position=[0.0, 0.5, 0.0, 0.5])
    g.tick()
    tau, fault = g.tick(command(1, tau=(200.0, 20.0, 0.0, 0.0)))
    np.testing.assert_array_equal(tau, [80.0, 20.0, 0.0, 0.0])
    assert fault == RobotFault.CLIPPED


def test_status_enable_false_while_shut_down():
    enc = RobotStatusEncoder(PARAMS)
    ctx = enc.CreateDefaultContext()
    for name, n in SENSOR_PORTS.items():
        enc.GetInputPort(name).FixValue(ctx, np.zeros(n))
    assert enc.GetOutputPort("lcm_status").Eval(ctx).enable is True
    enc.GetInputPort("shut_down").FixValue(ctx, [1.0])
    assert enc.GetOutputPort("lcm_status").Eval(ctx).enable is False


BAD = [  # made at the tick k they are received
    lambda k: command(k, tau=(math.nan, 0.0, 0.0, 0.0)),
    lambda k: command(k, num_joints=3, tau=(1.0, 2.0, 3.0)),
    lambda k: b"\x01\x02 not an lcm message",
    lambda k: exo_status().encode() + bytes(32),  # wrong type (fingerprint)
    lambda k: command(k + 1),          # answers a status not yet sent
    lambda k: command(k - 4),          # answers one 4 periods old
    lambda k: command(k, robot_session=12345),  # another robot's run
]


def test_malformed_commands_never_displace_the_valid_one():
    g = Gate()
    g.tick()
    g.tick(command(1))
    # each bad message arrives after the controller's answer of its tick:
    # the answer is applied, the bad one counted (COMMAND_INVALID, which
    # does not block)
    for make in BAD:
        good = command(g.k, tau=(11.0, -20.0, 30.0, -40.0))
        tau, fault = g.tick([good, make(g.k)])
        assert tau[0] == 11.0 and fault == RobotFault.COMMAND_INVALID
    s = g.gate.gate_state(g.ctx)
    assert s.num_rejected == len(BAD) and s.num_accepted == 1 + len(BAD)
    assert s.rejected == {"malformed": 2, "undecodable": 2,
                          "not a recent status": 2,
                          "other robot session": 1}
    tau, fault = g.tick(command(g.k - 3))  # lag 3 = max_status_lag: accepted
    assert fault == 0 and tau[0] == 10.0


def test_bad_messages_alone_hold_the_command_until_the_watchdog():
    # with no valid command, the last accepted one is held for the timeout
    # (3 periods) as when commands are lost, then the torque is zero
    g = Gate()
    g.tick()
    g.tick(command(1))
    faults = [g.tick(make(g.k))[1] for make in BAD[:3]]
    assert faults == [RobotFault.COMMAND_INVALID, RobotFault.COMMAND_INVALID,
                      RobotFault.COMMAND_INVALID | RobotFault.COMMAND_STALE]


def test_command_disabled_and_dead_man():
    g = Gate()
    g.tick()
    # the controller says enable = false: zero
    tau, fault = g.tick(command(1, enable=False, status_sequence=-1))
    assert list(tau) == [0.0] * 4 and fault == RobotFault.COMMAND_DISABLED
    g.tick(command(2))
    # dead-man released: zero at once although the commands stay enabled
    # (LCM is unauthenticated: the robot never trusts the controller alone)
    tau, fault = g.tick(command(3), dead_man=0.0)
    assert list(tau) == [0.0] * 4 and fault == RobotFault.DEAD_MAN
    tau, fault = g.tick(command(4), dead_man=math.nan)  # NaN = released
    assert fault == RobotFault.DEAD_MAN
    tau, fault = g.tick(command(5), dead_man=1.0)
    assert fault == 0 and tau[3] == -40.0


def test_watchdog_commands_stop():
    g = Gate()
    g.tick()
    g.tick(command(1))            # accepted at tick 1
    held = [g.tick() for _ in range(4)]  # the same message = no news
    # ticks 2, 3 (1 and 2 periods after acceptance) hold the torque; tick 4
    # (3 periods = the default timeout) zeroes it
    assert [h[1] for h in held] == [0, 0, RobotFault.COMMAND_STALE,
                                    RobotFault.COMMAND_STALE]
    assert held[1][0][0] == 10.0 and list(held[2][0]) == [0.0] * 4
    tau, fault = g.tick(command(g.k))  # commands resume: applied at once
    assert fault == 0 and tau[0] == 10.0


def test_bad_config_names_the_field():
    with pytest.raises(ParamError, match="timeout"):
        RobotCommandGate(PARAMS, timeout=0.0)
    with pytest.raises(ParamError, match="max_status_lag"):
        RobotCommandGate(PARAMS, max_status_lag=-1)
    with pytest.raises(ParamError, match="latch_offset"):
        RobotCommandGate(PARAMS, latch_offset=H)


def test_status_faults_draws_and_ranges():
    f = StatusFaults(jitter=0.001, drop_probability=0.01,
                     duplicate_probability=0.02, late_probability=0.01,
                     late_by=0.01, seed=3).check(H)
    plans = [f.delays(k) for k in range(20000)]
    assert plans == [f.delays(k) for k in range(20000)]  # reproducible
    dropped = sum(not p for p in plans)
    duplicated = sum(len(p) == 2 for p in plans)
    late = sum(bool(p) and p[0] > 0.001 for p in plans)
    # binomial: 1 % (sd 0.07 %), 2 % of the 99 % not dropped, 1 %
    assert 160 <= dropped <= 240 and 330 <= duplicated <= 460
    assert 150 <= late <= 250
    d = np.array([p[0] for p in plans if p and p[0] <= 0.001])
    assert 0.0 <= d.min() < 1e-5 and 0.00099 < d.max() <= 0.001
    assert StatusFaults().delays(7) == [0.0]  # no faults: sent at once
    for kw, field in ((dict(jitter=H * 1.01), "jitter"),
                      (dict(drop_probability=0.6), "drop_probability"),
                      (dict(clock_drift=0.2), "clock_drift"),
                      (dict(seed=-1), "seed")):
        with pytest.raises(ParamError, match=field):
            StatusFaults(**kw).check(H)


def test_status_encoder_carries_the_load_cells_a_robot_has():
    """Both load_cell ports connected and finite: has_load_cells and their
    values; NaN (a station without load cells) or one unconnected: false."""
    enc = RobotStatusEncoder(PARAMS)
    ctx = enc.CreateDefaultContext()
    for name, n in SENSOR_PORTS.items():
        enc.GetInputPort(name).FixValue(ctx, np.zeros(n))
    enc.GetInputPort("load_cell_left").FixValue(ctx, [4.0, -380.0])
    m = enc.GetOutputPort("lcm_status").Eval(ctx)
    assert m.has_load_cells is False                  # right unconnected
    enc.GetInputPort("load_cell_right").FixValue(ctx, [-2.0, -300.0])
    m = enc.GetOutputPort("lcm_status").Eval(ctx)
    assert m.has_load_cells is True
    assert list(m.load_cell_left) == [4.0, -380.0]
    assert list(m.load_cell_right) == [-2.0, -300.0]
    enc.GetInputPort("load_cell_right").FixValue(ctx, [np.nan, np.nan])
    assert enc.GetOutputPort("lcm_status").Eval(ctx).has_load_cells is False

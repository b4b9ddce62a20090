"""Hardware interface over LCM (memq:// only): the controller Diagram wired
to the exo only through real LCM encoding, watchdog, malformed messages,
dead-man, torque limits."""

from __future__ import annotations

import gc
import math

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from exo_drake.hardware.interface import (STATUS_PORTS, make_hardware_diagram,
                                          make_hardware_station)
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.params import load_params
from exo_drake.ports import SENSOR_PORTS, Fault

PARAMS = load_params()
H = PARAMS.control_period
STATUS, COMMAND = "EXO_STATUS", "EXO_COMMAND"


class FakeController(LeafSystem):
    """Test fixture with the controller port contract: torque =
    gain * joint_position + offset (direct feed-through), constant fault."""

    def __init__(self, gain: float, offset: float = 0.0, fault: float = 0.0):
        super().__init__()
        for name, n in SENSOR_PORTS.items():
            self.DeclareVectorInputPort(name, BasicVector(n))
        self.DeclareVectorOutputPort("motor_torque", BasicVector(4), self._tau)
        self.DeclareVectorOutputPort(
            "fault", BasicVector(1), lambda c, o: o.SetAtIndex(0, fault))
        self.DeclareVectorOutputPort(
            "alpha", BasicVector(1), lambda c, o: o.SetAtIndex(0, 0.5))
        self._gain, self._offset = gain, offset

    def _tau(self, context, output):
        q = self.GetInputPort("joint_position").Eval(context)
        output.SetFromVector(self._gain * np.asarray(q) + self._offset)


class DiscreteFakeController(LeafSystem):
    """Like FakeController but the torque is discrete state updated every
    control period (offset 0), as the real controllers are."""

    def __init__(self, gain: float):
        super().__init__()
        for name, n in SENSOR_PORTS.items():
            self.DeclareVectorInputPort(name, BasicVector(n))
        tau = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(H, 0.0, self._update)
        self.DeclareStateOutputPort("motor_torque", tau)
        self.DeclareVectorOutputPort(
            "fault", BasicVector(1), lambda c, o: o.SetAtIndex(0, 0.0))
        self._gain = gain

    def _update(self, context, discrete_state):
        q = self.GetInputPort("joint_position").Eval(context)
        discrete_state.set_value(0, self._gain * np.asarray(q))


def controller_diagram(discrete: bool = False, **kwargs):
    b = DiagramBuilder()
    if discrete:
        c = b.AddSystem(DiscreteFakeController(**kwargs))
        outputs = ("motor_torque", "fault")
    else:
        c = b.AddSystem(FakeController(**kwargs))
        outputs = ("motor_torque", "fault", "alpha")
    for name in SENSOR_PORTS:
        b.ExportInput(c.GetInputPort(name), name)
    for name in outputs:
        b.ExportOutput(c.GetOutputPort(name), name)
    d = b.Build()
    d.set_name("fake_controller")
    return d


def status(seq: int, q=(0.1, -0.2, 0.3, -0.4), **fields) -> exo_status:
    m = exo_status()
    m.utime, m.sequence, m.num_joints = 1000 * seq, seq, 4
    m.joint_position = list(q)
    m.joint_velocity = [0.0] * 4
    m.joint_torque = [0.0] * 4
    m.backpack_pitch, m.backpack_rate = 0.0, 0.0
    m.grf_left, m.grf_right = [0.0, 400.0], [0.0, 300.0]
    m.has_horizontal_grf, m.enable = True, True
    for k, v in fields.items():
        setattr(m, k, v)
    return m


class Loop:
    """One shared DrakeLcm("memq://"); the test plays the robot: it
    publishes exo_status and collects exo_command, one control period at a
    time (status published between ticks, answered 1% of a period after
    the next tick)."""

    def __init__(self, **ctrl_kwargs):
        self.lcm = DrakeLcm("memq://")
        self.diagram = make_hardware_diagram(
            PARAMS, controller=controller_diagram(**ctrl_kwargs), lcm=self.lcm)
        self.commands: list[exo_command] = []
        self.lcm.Subscribe(COMMAND, lambda b: self.commands.append(
            exo_command.decode(b)))
        self.sim = Simulator(self.diagram)
        self.sim.Initialize()
        self.k = 0
        self.seq = 0
        self.sim.AdvanceTo(0.5 * H)  # tick 0: no status yet
        self.lcm.HandleSubscriptions(0)
        first = self.commands.pop()
        assert not self.commands and first.fault_bits & Fault.STATUS_STALE

    def step(self, msg=None, raw: bytes | None = None) -> exo_command:
        """Publish (optionally) then run one tick; the command it caused."""
        if msg is not None:
            self.lcm.Publish(STATUS, msg.encode())
        if raw is not None:
            self.lcm.Publish(STATUS, raw)
        self.k += 1
        n = len(self.commands)
        self.sim.AdvanceTo(self.k * H + 0.5 * H)
        self.lcm.HandleSubscriptions(0)
        assert len(self.commands) == n + 1  # one command per period
        return self.commands[-1]

    def next_status(self, **fields) -> exo_status:
        self.seq += 1
        return status(self.seq, **fields)

    def out(self, name):
        return self.diagram.GetOutputPort(name).Eval(
            self.sim.get_context()).copy()


def assert_within_limits(cmd: exo_command):
    tau = np.array(cmd.motor_torque)
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= 80.0)


def test_valid_stream_commands_controller_torque():
    loop = Loop(gain=100.0)
    for i in range(5):
        q = (0.1 + 0.01 * i, -0.2, 0.3, -0.4)
        cmd = loop.step(loop.next_status(q=q))
        # answered in the same period: torque = 100 * q of *this* status
        np.testing.assert_allclose(cmd.motor_torque,
                                   100.0 * np.array(q), rtol=1e-12)
        assert cmd.status_sequence == loop.seq and cmd.enable
        assert cmd.fault_bits == 0 and cmd.controller_mode == 1
    # the exported ports carry the station names and the diagnostics
    np.testing.assert_allclose(loop.out("joint_position"), q)
    np.testing.assert_array_equal(loop.out("grf_left"), [0.0, 400.0])
    assert loop.out("alpha")[0] == 0.5 and loop.out("valid")[0] == 1.0


def test_discrete_controller_answers_same_period():
    # Decoder (unrestricted update) runs before the controller's discrete
    # update at the same tick, and the publisher is offset after both.
    loop = Loop(discrete=True, gain=100.0)
    for i in range(3):
        q = (0.1 * (i + 1), -0.2, 0.3, -0.4)
        cmd = loop.step(loop.next_status(q=q))
        np.testing.assert_allclose(cmd.motor_torque, 100.0 * np.array(q),
                                   rtol=1e-12)
        assert cmd.status_sequence == loop.seq


def test_watchdog_silence_then_recovery():
    loop = Loop(gain=0.0, offset=10.0)
    for _ in range(3):
        cmd = loop.step(loop.next_status())
    assert list(cmd.motor_torque) == [10.0] * 4
    # silence: 2 missed periods tolerated, the 3rd (= 3 control periods
    # after the last status) gives zero torque and STATUS_STALE
    silent = [loop.step() for _ in range(6)]
    assert [c.enable for c in silent] == [True, True] + [False] * 4
    for c in silent[2:]:
        assert list(c.motor_torque) == [0.0] * 4
        assert c.fault_bits == Fault.STATUS_STALE and c.controller_mode == 0
    assert loop.out("status_fault")[0] == Fault.STATUS_STALE
    # resume: the first fresh valid status restores torque in its period
    cmd = loop.step(loop.next_status())
    assert list(cmd.motor_torque) == [10.0] * 4 and cmd.fault_bits == 0
    assert cmd.status_sequence == loop.seq


def test_malformed_messages_fault_no_crash():
    loop = Loop(gain=0.0, offset=10.0)
    loop.step(loop.next_status())
    bad_cases = [
        dict(raw=b"\x00garbage that is no exo_status"),       # undecodable
        dict(raw=status(99).encode()[:40]),                   # truncated
        dict(raw=exo_command().encode()),                     # wrong type
        dict(msg=status(loop.seq + 1, num_joints=3, joint_position=[0.0] * 3,
                        joint_velocity=[0.0] * 3, joint_torque=[0.0] * 3)),
        dict(msg=status(loop.seq + 2, joint_velocity=[math.nan] * 4)),
        dict(msg=status(loop.seq + 3, q=(0.1, -0.2, 0.3, math.radians(30)))),
        dict(msg=status(loop.seq, utime=10**9)),             # repeated seq
    ]
    for case in bad_cases:
        cmd = loop.step(**case)
        assert list(cmd.motor_torque) == [0.0] * 4, case
        assert cmd.fault_bits & Fault.STATUS_INVALID and not cmd.enable
        # the controller still sees the last valid status
        np.testing.assert_allclose(loop.out("joint_position"),
                                   (0.1, -0.2, 0.3, -0.4))
    loop.seq += 3
    cmd = loop.step(loop.next_status())
    assert list(cmd.motor_torque) == [10.0] * 4 and cmd.fault_bits == 0


def test_dead_man_released_zero_torque():
    loop = Loop(gain=0.0, offset=-30.0)
    assert loop.step(loop.next_status()).motor_torque == (-30.0,) * 4
    cmd = loop.step(loop.next_status(enable=False))
    assert list(cmd.motor_torque) == [0.0] * 4 and not cmd.enable
    assert cmd.fault_bits == Fault.DISABLED
    cmd = loop.step(loop.next_status(enable=True))
    assert cmd.motor_torque == (-30.0,) * 4


def test_command_never_beyond_80nm():
    # a runaway controller: 1000 Nm/rad * q, and q = 0.3 rad -> 300 Nm
    loop = Loop(gain=1000.0, fault=float(Fault.QP_FAILED))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform([-0.6, -2.0, -0.6, -2.0], [2.0, 0.0, 2.0, 0.0])
        cmd = loop.step(loop.next_status(q=q))
        assert_within_limits(cmd)
        assert cmd.fault_bits & Fault.QP_FAILED  # controller fault passed on
        assert cmd.controller_mode == 3          # SAFE
    assert np.max(np.abs(cmd.motor_torque)) == 80.0
    assert cmd.fault_bits & Fault.COMMAND_CLIPPED


def test_default_url_no_network_and_lifetime():
    # The DrakeLcm made inside must outlive the builder (memq://null).
    d = make_hardware_diagram(PARAMS, controller=controller_diagram(gain=1.0))
    gc.collect()
    sim = Simulator(d)
    sim.AdvanceTo(5 * H)
    ctx = sim.get_context()
    assert d.GetOutputPort("status_fault").Eval(ctx)[0] == Fault.STATUS_STALE
    assert list(d.GetOutputPort("lcm_command").Eval(ctx).motor_torque) == [0.0] * 4


def test_station_ports_and_contract_check():
    station = make_hardware_station(PARAMS, lcm=DrakeLcm("memq://"))
    outs = {station.get_output_port(i).get_name()
            for i in range(station.num_output_ports())}
    assert set(SENSOR_PORTS) | set(STATUS_PORTS) | {"lcm_command"} == outs
    for name, n in SENSOR_PORTS.items():
        assert station.GetOutputPort(name).size() == n
    assert station.GetInputPort("motor_torque").size() == 4
    b = DiagramBuilder()
    b.AddSystem(FakeController(gain=1.0))
    with pytest.raises(ValueError, match="joint_position"):
        make_hardware_diagram(PARAMS, controller=b.Build())

"""Hardware interface over LCM (memq:// only): the controller Diagram in
the LCM-driven loop, wired to the exo only through real LCM encoding: one
command per status, the tick rule (robot clock, lost, duplicated, late
statuses, jitter, drift), watchdog, malformed messages, dead-man, torque
limits."""

from __future__ import annotations

import gc
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.interface import (STATUS_PORTS, make_hardware_diagram,
                                          make_hardware_station)
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.config.params import ParamError, load_params
from exo_drake.config.scenario import load_scenario
from exo_drake.control.factory import make_controller
from exo_drake.ports import LOAD_CELL_PORTS, SENSOR_PORTS, Fault

PARAMS = load_params()
INSECURE = MessageAuth.insecure()   # the loop's logic; auth: test_hardware_auth
H = PARAMS.control_period
H_US = int(round(H * 1e6))
STATUS, COMMAND = "EXO_STATUS", "EXO_COMMAND"
SCENARIOS = Path(__file__).resolve().parents[1] / "models" / "scenarios"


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
    """Status ``seq`` of a robot publishing every control period from
    utime 0 (as the simulated exo does)."""
    m = exo_status()
    m.utime, m.sequence, m.num_joints = H_US * seq, seq, 4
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
    """The LCM-driven controller loop on a shared DrakeLcm("memq://");
    the test plays the robot: it publishes statuses and collects the
    commands. ``now`` is the loop's clock (seconds), set by the test."""

    def __init__(self, controller=None, **ctrl_kwargs):
        self.lcm = DrakeLcm("memq://")
        self.now = 0.0
        self.diagram = make_hardware_diagram(
            PARAMS, controller=controller if controller is not None
            else controller_diagram(**ctrl_kwargs))
        self.loop = ControllerLoop(self.diagram, PARAMS, lcm=self.lcm,
                                   auth=MessageAuth.insecure(),
                                   clock=lambda: self.now)
        self.commands: list[exo_command] = []
        self.lcm.Subscribe(COMMAND, lambda b: self.commands.append(
            exo_command.decode(b)))
        self.seq = -1

    def send(self, msg=None, raw: bytes | None = None, dt: float = H
             ) -> list[exo_command]:
        """Advance the clock by ``dt``, publish, let the loop answer; the
        commands it sent."""
        self.now += dt
        if msg is not None:
            self.lcm.Publish(STATUS, msg.encode())
        if raw is not None:
            self.lcm.Publish(STATUS, raw)
        n = len(self.commands)
        self.loop.poll(0)
        self.lcm.HandleSubscriptions(0)
        return self.commands[n:]

    def step(self, msg=None, raw: bytes | None = None) -> exo_command:
        """``send`` expecting exactly one command."""
        out = self.send(msg, raw)
        assert len(out) == 1, out
        return out[0]

    def next_status(self, **fields) -> exo_status:
        self.seq += 1
        return status(self.seq, **fields)

    def out(self, name):
        return self.diagram.GetOutputPort(name).Eval(
            self.loop.context).copy()


def assert_within_limits(cmd: exo_command):
    tau = np.array(cmd.motor_torque)
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= 80.0)


def test_each_status_answered_once_at_once():
    loop = Loop(gain=100.0)
    for i in range(5):
        q = (0.1 + 0.01 * i, -0.2, 0.3, -0.4)
        cmd = loop.step(loop.next_status(q=q))
        # answered at once: torque = 100 * q of *this* status, naming it;
        # the controller clock is the robot's (status utime = tick time)
        np.testing.assert_allclose(cmd.motor_torque,
                                   100.0 * np.array(q), rtol=1e-12)
        assert cmd.status_sequence == loop.seq and cmd.enable
        assert cmd.utime == H_US * loop.seq
        assert cmd.fault_bits == 0 and cmd.controller_mode == 1
    # the exported ports carry the station names and the diagnostics
    np.testing.assert_allclose(loop.out("joint_position"), q)
    np.testing.assert_array_equal(loop.out("grf_left"), [0.0, 400.0])
    assert loop.out("alpha")[0] == 0.5 and loop.out("valid")[0] == 1.0
    assert loop.loop.num_answered == 5 and loop.loop.num_ignored == 0


def test_discrete_controller_answers_same_status():
    # the decoder (unrestricted update) runs before the controller's
    # discrete update of the same tick, and the command is read after both
    loop = Loop(discrete=True, gain=100.0)
    for i in range(3):
        q = (0.1 * (i + 1), -0.2, 0.3, -0.4)
        cmd = loop.step(loop.next_status(q=q))
        np.testing.assert_allclose(cmd.motor_torque, 100.0 * np.array(q),
                                   rtol=1e-12)
        assert cmd.status_sequence == loop.seq


def test_tick_rule_lost_duplicate_late_jitter_gap():
    loop = Loop(discrete=True, gain=100.0)
    ticks = []

    def send(seq, utime):
        out = loop.send(status(seq, q=(0.01 * (seq % 100), -0.2, 0.3, -0.4),
                               utime=utime))
        ticks.append(loop.loop.tick if out else None)
        return out
    send(0, 0)
    send(1, H_US)
    (c,) = send(3, 3 * H_US)          # status 2 lost: two ticks run
    assert c.status_sequence == 3 and c.utime == 3 * H_US
    assert loop.loop.context.get_time() == pytest.approx(3 * H, abs=1e-6)
    assert send(3, 3 * H_US) == []    # duplicate: no tick, no command
    assert send(2, 2 * H_US) == []    # late, overtaken by 3: no command
    send(4, 4 * H_US + 1400)          # jitter of the robot's stamp < h/2
    send(5, 5 * H_US - 1400)
    # 994 statuses lost (sequence and clock agree): capped at 4 ticks
    (c,) = send(1000, 1000 * H_US)
    assert ticks == [0, 1, 3, None, None, 4, 5, 9]
    # the controller's clock then runs 990 periods behind the robot's
    assert c.utime == 9 * H_US and c.enable, c.fault_bits
    np.testing.assert_allclose(c.motor_torque, [0.0, -20.0, 30.0, -40.0])
    assert loop.loop.num_ignored == 2
    # a jump (sequence +1, clock 10 s on): one tick, the decoder holds it;
    # the stream goes on at the next status
    (c,) = send(1001, 1000 * H_US + 10 ** 7)
    assert loop.loop.tick == 10 and c.fault_bits == Fault.STATUS_RESYNC
    assert c.enable and c.status_sequence == 1000
    (c,) = send(1001, 1001 * H_US)
    assert loop.loop.tick == 11 and c.fault_bits == 0
    assert c.status_sequence == 1001


def test_robot_clock_drift_one_tick_per_status():
    # a robot clock 0.1 % slow (3003 us per period) or fast (2997 us):
    # every status is the next tick, whatever the rate
    for period_us in (3003, 2997):
        loop = Loop(gain=1.0)
        cmds = [loop.step(status(k, utime=period_us * k)) for k in range(400)]
        assert [c.status_sequence for c in cmds] == list(range(400))
        assert [c.utime for c in cmds] == [H_US * k for k in range(400)]


def test_watchdog_zeroes_when_statuses_stop():
    loop = Loop(gain=0.0, offset=10.0)
    assert loop.loop.check_watchdog() is None  # no status yet: nothing
    for _ in range(3):
        cmd = loop.step(loop.next_status())
    assert list(cmd.motor_torque) == [10.0] * 4
    # silence: nothing before 3 control periods, then the zero command
    assert loop.send(dt=2.9 * H) == [] and loop.loop.check_watchdog() is None
    loop.now += 0.1 * H
    w = loop.loop.check_watchdog()
    assert w is not None and list(w.motor_torque) == [0.0] * 4
    assert not w.enable and w.controller_mode == 0
    assert w.fault_bits == Fault.STATUS_STALE
    assert w.status_sequence == loop.seq and w.utime == H_US * loop.seq
    # then one per period while the silence lasts
    loop.now += 0.5 * H
    assert loop.loop.check_watchdog() is None
    loop.now += 0.5 * H
    assert loop.loop.check_watchdog() is not None
    assert loop.loop.num_watchdog == 2
    assert [c.enable for c in loop.send(dt=0.0)] == [False, False]  # on the bus
    # statuses resume: the first one is answered with torque at once
    cmd = loop.step(loop.next_status())
    assert list(cmd.motor_torque) == [10.0] * 4 and cmd.fault_bits == 0
    assert loop.loop.check_watchdog() is None


def test_malformed_messages_fault_no_crash():
    loop = Loop(gain=0.0, offset=10.0)
    loop.step(loop.next_status())
    # not an exo_status: no tick, no command (nothing to name or time)
    for raw in (b"\x00garbage that is no exo_status",
                status(99).encode()[:40], exo_command().encode()):
        assert loop.send(raw=raw) == []
    assert loop.loop.num_ignored == 3
    # decodes, newer clock, malformed content: a zero command, STATUS_INVALID
    bad = [
        dict(num_joints=3, joint_position=[0.0] * 3,
             joint_velocity=[0.0] * 3, joint_torque=[0.0] * 3),
        dict(joint_velocity=[math.nan] * 4),
    ]
    for i, fields in enumerate(bad):
        cmd = loop.step(status(loop.seq + 1 + i, **fields,
                               utime=H_US * (loop.seq + 1 + i)))
        assert list(cmd.motor_torque) == [0.0] * 4, fields
        assert cmd.fault_bits & Fault.STATUS_INVALID and not cmd.enable
        assert cmd.status_sequence == 0      # names the last accepted one
        # the controller still sees the last valid status
        np.testing.assert_allclose(loop.out("joint_position"),
                                   (0.1, -0.2, 0.3, -0.4))
    loop.seq += len(bad)
    assert loop.step(loop.next_status()).fault_bits == 0
    # an implausible knee angle (+30 deg): that element held, the command
    # computed from the held value, SENSOR_INVALID
    cmd = loop.step(loop.next_status(q=(0.2, -0.2, 0.3, math.radians(30))))
    assert cmd.fault_bits == Fault.SENSOR_INVALID and cmd.enable
    np.testing.assert_allclose(loop.out("joint_position"),
                               (0.2, -0.2, 0.3, -0.4))
    # a repeated sequence with a clock far ahead: a jump, held by the
    # decoder, and it does not become the loop's reference (else every
    # later status would be "not newer" and ignored)
    cmd = loop.step(status(0, utime=10 ** 12))
    assert cmd.fault_bits == Fault.STATUS_RESYNC | Fault.SENSOR_INVALID
    assert cmd.enable
    cmd = loop.step(loop.next_status())
    assert list(cmd.motor_torque) == [10.0] * 4 and cmd.fault_bits == 0
    assert cmd.status_sequence == loop.seq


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


def test_closed_chain_wecc_without_load_cells_falls_back_and_says_so_once():
    """The closed-chain WECC configured for load cells
    (models/scenarios/wecc_closed_chain.yaml's controller) on a robot whose
    status has none (has_load_cells false, the X2 as sold): it answers
    every status within the limits and without a fault bit -- eqs. 16-17
    take the plates' α and γ -- and says so in one RuntimeWarning for the
    whole run; a status that has them ends the fallback (no new warning)."""
    sc = load_scenario(SCENARIOS / "wecc_closed_chain.yaml")
    ctrl = make_controller(sc.controller, PARAMS)
    assert ctrl.HasInputPort("load_cell_left")
    loop = Loop(controller=ctrl)
    stand = dict(grf_left=[0.0, 500.0], grf_right=[0.0, 480.0])
    with pytest.warns(RuntimeWarning, match="no load cell readings") as rec:
        for _ in range(30):
            cmd = loop.step(loop.next_status(**stand))
            assert_within_limits(cmd)
            assert cmd.fault_bits == 0
        for _ in range(10):
            cmd = loop.step(loop.next_status(
                has_load_cells=True, load_cell_left=[0.0, -300.0],
                load_cell_right=[0.0, -290.0], **stand))
            assert_within_limits(cmd)
            assert cmd.fault_bits == 0
    assert len([w for w in rec if "load cell" in str(w.message)]) == 1
    gc.collect()


def test_run_without_robot_sends_nothing():
    # memq://null, no robot: the loop waits, sends nothing, and stops
    # after its duration (0.05 s of the wall clock)
    lcm = DrakeLcm("memq://null")
    loop = ControllerLoop(make_hardware_diagram(
        PARAMS, controller=controller_diagram(gain=1.0)), PARAMS, lcm=lcm,
        auth=INSECURE)
    loop.run(0.05)
    assert (loop.num_received, loop.num_answered, loop.num_watchdog) == (0, 0, 0)
    gc.collect()


def test_loop_config_errors_name_the_field():
    d = make_hardware_diagram(PARAMS, controller=controller_diagram(gain=1.0))
    lcm = DrakeLcm("memq://")
    with pytest.raises(ParamError, match="watchdog"):
        ControllerLoop(d, PARAMS, lcm=lcm, auth=INSECURE, watchdog=0.0)
    with pytest.raises(ParamError, match="max_gap"):
        ControllerLoop(d, PARAMS, lcm=lcm, auth=INSECURE, max_gap=0)
    with pytest.raises(ParamError, match="must differ"):
        ControllerLoop(d, PARAMS, lcm=lcm, auth=INSECURE, command_channel=STATUS)


def test_station_ports_and_contract_check():
    station = make_hardware_station(PARAMS)
    outs = {station.get_output_port(i).get_name()
            for i in range(station.num_output_ports())}
    assert (set(SENSOR_PORTS) | set(LOAD_CELL_PORTS) | set(STATUS_PORTS)
            | {"lcm_command"}) == outs
    for name, n in SENSOR_PORTS.items():
        assert station.GetOutputPort(name).size() == n
    assert station.GetInputPort("motor_torque").size() == 4
    assert station.HasInputPort("lcm_status")
    b = DiagramBuilder()
    b.AddSystem(FakeController(gain=1.0))
    with pytest.raises(ValueError, match="joint_position"):
        make_hardware_diagram(PARAMS, controller=b.Build())


@pytest.mark.parametrize("jump", [dict(utime=2 ** 62),
                                  dict(sequence=100_050)],
                         ids=["utime_2^62", "sequence+100000"])
def test_one_jump_never_locks_the_loop_out(jump):
    # the issue: one otherwise valid status with utime = 2^62 (or sequence
    # + 100000) left 0 of the next 2000 commands enabled
    loop = Loop(gain=0.0, offset=10.0)
    for _ in range(50):
        loop.step(loop.next_status())
    fields = {"sequence": loop.seq + 1, "utime": H_US * (loop.seq + 1), **jump}
    cmd = loop.step(status(fields.pop("sequence"), **fields))
    assert cmd.fault_bits == Fault.STATUS_RESYNC and cmd.enable
    cmds = [loop.step(loop.next_status()) for _ in range(2000)]
    assert sum(c.enable for c in cmds) == 2000
    assert all(c.fault_bits == 0 and c.status_sequence == s
               for c, s in zip(cmds, range(loop.seq - 1999, loop.seq + 1)))


@pytest.mark.parametrize("utime0", [0, None], ids=["clock_reset",
                                                   "clock_continues"])
def test_restarted_bridge_is_taken_over(utime0):
    loop = Loop(gain=0.0, offset=10.0)
    loop.seq = 4999
    for _ in range(50):
        loop.step(loop.next_status())
    base = loop.seq * H_US + H_US if utime0 is None else utime0
    cmds = [loop.step(status(k, utime=base + k * H_US)) for k in range(2000)]
    # the first two statuses of the new stream are held (they name the old
    # stream's last status), the third is taken: torque all along, since
    # the watchdog (3 periods) never went stale
    assert [c.status_sequence for c in cmds[:3]] == [5049, 5049, 2]
    assert [c.fault_bits for c in cmds[:3]] == [Fault.STATUS_RESYNC] * 2 + [0]
    assert all(c.enable for c in cmds)
    assert [c.status_sequence for c in cmds[2:]] == list(range(2, 2000))

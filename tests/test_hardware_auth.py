"""Only the controller commands the robot, and the controller acts only on
its robot's statuses (hardware/auth.py, hardware/link.py, the gate in
hardware/robot_safety.py, the loop in hardware/driven_loop.py;
docs/security.md).

Expected: a message signed with the deployment's key is acted on; one that
is untagged, altered, signed with another key, from another run of either
side, replayed, or garbage is counted and ignored, never displaces the
valid command and never latches a shutdown; without a key the robot side
never enables; a restarted controller or robot side is followed once the
old one has been silent for the watchdog timeout. And the newest waiting
status is the one answered.
"""

from __future__ import annotations

import copy
import os
import stat

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from exo_drake.cli.main import main
from exo_drake.hardware.auth import (AuthError, MessageAuth,
                                     generate_key_file, load_key_file,
                                     new_session)
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.interface import make_hardware_diagram
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.link import CommandInbox, answers_status
from exo_drake.hardware.robot_safety import RobotCommandGate, RobotFault
from exo_drake.runs.lockstep import Lockstep, scenario_controller
from exo_drake.runs.replay import replay_log
from exo_drake.config.params import load_params
from exo_drake.ports import Fault
from exo_drake.config.scenario import load_scenario
from test_hardware_interface import controller_diagram

PARAMS = load_params()
H = PARAMS.control_period


# -- key files ---------------------------------------------------------------
def test_key_file_is_made_private_and_checked_like_ssh(tmp_path):
    path = generate_key_file(tmp_path / "exo.key")
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    key = load_key_file(path)
    assert len(key) == 32 and key != load_key_file(
        generate_key_file(tmp_path / "other.key"))   # random per file
    with pytest.raises(AuthError, match="already exists"):
        generate_key_file(path)                      # never overwritten
    os.chmod(path, 0o640)                            # group may read it
    with pytest.raises(AuthError, match="chmod 600"):
        load_key_file(path)
    os.chmod(path, 0o600)
    (tmp_path / "short.key").write_text("abcd\n")
    os.chmod(tmp_path / "short.key", 0o600)
    with pytest.raises(AuthError, match="64 hex digits"):
        load_key_file(tmp_path / "short.key")
    with pytest.raises(AuthError, match="not a regular file"):
        load_key_file(tmp_path)
    with pytest.raises(AuthError, match="No such file"):
        load_key_file(tmp_path / "missing.key")
    # every error is one line naming the file
    try:
        load_key_file(tmp_path / "short.key")
    except AuthError as e:
        assert "\n" not in str(e) and "short.key" in str(e)


def test_tags_verify_only_unaltered_messages_of_the_key():
    a, b = MessageAuth(bytes(range(32))), MessageAuth(bytes(32 * [7]))
    m = exo_status()
    m.num_joints, m.joint_position = 4, [0.1] * 4
    m.joint_velocity = m.joint_torque = [0.0] * 4
    m.grf_left = m.grf_right = [0.0, 400.0]
    data = a.sign_message(m)
    assert a.verify(data) is None and exo_status.decode(data).tag == m.tag
    assert b.verify(data) == "bad tag"               # another deployment
    altered = bytearray(data)
    altered[30] ^= 1                                  # one bit of a reading
    assert a.verify(bytes(altered)) == "bad tag"
    assert a.verify(data[:-32] + bytes(32)) == "untagged"
    assert a.verify(data[:10]) == "untagged"
    assert a.verify(data + b"x") == "bad tag"         # appended bytes
    assert MessageAuth.insecure().verify(b"anything") is None
    assert MessageAuth.insecure().sign(data)[-32:] == bytes(32)


# -- the robot side: the gate ------------------------------------------------
KEY = MessageAuth(bytes(range(1, 33)))
ATTACKER = MessageAuth(bytes(range(2, 34)))   # a key that is not the robot's


def _command(gate, k, *, session=11, sequence, tau=(10.0, -20.0, 30.0, -40.0),
             enable=True, auth=KEY, robot_session=None):
    m = exo_command()
    m.utime, m.status_sequence, m.num_joints = int(k * H * 1e6), k, 4
    m.motor_torque, m.enable = list(tau), enable
    m.controller_mode, m.fault_bits = 1, 0
    m.session, m.sequence = session, sequence
    m.robot_session = (gate.robot_session if robot_session is None
                       else robot_session)
    return auth.sign_message(m)


class Gate:
    def __init__(self, auth=KEY, **kw):
        self.gate = RobotCommandGate(PARAMS, auth=auth, **kw)
        self.sim = Simulator(self.gate)
        self.ctx = self.sim.get_mutable_context()
        self.port = self.gate.GetInputPort("lcm_command")
        self.port.FixValue(self.ctx, AbstractValue.Make(CommandInbox()))
        self.sim.Initialize()
        self.k = self.batch = 0

    def tick(self, *messages):
        if messages:
            self.batch += 1
            self.port.FixValue(self.ctx, AbstractValue.Make(
                CommandInbox(self.batch, messages)))
        self.sim.AdvanceTo(self.k * H + 0.5 * H)
        self.k += 1
        return (self.gate.GetOutputPort("motor_torque").Eval(self.ctx).copy(),
                int(self.gate.GetOutputPort("fault").Eval(self.ctx)[0]))

    @property
    def state(self):
        return self.gate.gate_state(self.ctx)


def _forged(gate, k, **kw):
    """What a process without the key can send: an untagged command, one
    with a made-up tag, one signed with its own key."""
    untagged = exo_command.decode(_command(gate, k, **kw))
    untagged.tag = bytes(32)
    made_up = copy.copy(untagged)
    made_up.tag = bytes(range(100, 132))
    return [untagged.encode(), made_up.encode(),
            _command(gate, k, auth=ATTACKER, **kw)]


def test_only_authenticated_commands_are_applied_and_the_newest_wins():
    g = Gate()
    g.tick()
    tau, fault = g.tick(_command(g.gate, 1, sequence=1))
    assert tau[0] == 10.0 and fault == 0
    # forgeries (7.77 Nm) after the controller's answer of each tick: its
    # answer is applied, every forgery counted, none applied
    for _ in range(5):
        k = g.k
        tau, fault = g.tick(_command(g.gate, k, sequence=k),
                            *_forged(g.gate, k, sequence=10 ** 6 + k,
                                     session=99, tau=(7.77,) * 4))
        np.testing.assert_array_equal(tau, [10.0, -20.0, 30.0, -40.0])
        assert fault == RobotFault.COMMAND_INVALID   # seen, not blocking
    assert g.state.rejected == {"untagged": 5, "bad tag": 10}
    assert g.state.num_accepted == 6


def test_forgeries_alone_never_apply_torque_nor_latch_a_shutdown():
    g = Gate()
    g.tick()
    # five forged 100 Nm commands (the drive torque shutdown) with no
    # valid command before them: nothing is accepted, no shutdown
    for _ in range(5):
        tau, fault = g.tick(*_forged(g.gate, g.k, sequence=5,
                                     tau=(100.0,) * 4))
        assert list(tau) == [0.0] * 4
        assert not fault & RobotFault.OVERTORQUE
    assert g.state.num_shutdowns == 0 and g.state.num_accepted == 0
    tau, fault = g.tick(_command(g.gate, g.k, sequence=1))
    assert fault == 0 and tau[0] == 10.0


def test_replayed_and_other_runs_commands_are_refused():
    g = Gate()
    g.tick()
    first = _command(g.gate, 1, sequence=1, tau=(1.0, 0, 0, 0))
    second = _command(g.gate, 2, sequence=2, tau=(2.0, 0, 0, 0))
    g.tick(first)
    assert g.tick(second)[0][0] == 2.0
    # the older command, byte for byte, after the newer: not newer, and it
    # still answers a recent status -- refused, the newer stays
    tau, fault = g.tick(first)
    assert tau[0] == 2.0 and fault == RobotFault.COMMAND_INVALID
    # a command of another run of this robot (its session) is refused
    other = _command(g.gate, g.k, sequence=9, robot_session=new_session())
    assert g.tick(second, other)[0][0] == 2.0
    assert g.state.rejected == {"not newer": 2, "other robot session": 1}


def test_a_restarted_controller_is_followed_after_the_old_fell_silent():
    g = Gate()
    g.tick()
    g.tick(_command(g.gate, 1, session=11, sequence=500))
    # another controller session while the first is live: refused
    tau, fault = g.tick(_command(g.gate, 2, session=12, sequence=1,
                                 tau=(5.0, 0, 0, 0)))
    assert tau[0] == 10.0 and g.state.rejected == {
        "other controller session": 1}
    # the first stops; once no command was accepted for the timeout (3
    # periods: stale, zero torque) the new session is followed, sequence
    # from 1 again
    faults = [g.tick()[1] for _ in range(2)]
    assert faults[-1] & RobotFault.COMMAND_STALE
    tau, fault = g.tick(_command(g.gate, g.k, session=12, sequence=1,
                                 tau=(5.0, 0, 0, 0)))
    assert tau[0] == 5.0 and fault == 0
    assert g.state.controller_sessions == 2


def test_no_key_never_enables_and_insecure_says_so_every_tick():
    g = Gate(auth=None)
    g.tick()
    for _ in range(3):
        tau, fault = g.tick(_command(g.gate, g.k, sequence=g.k,
                                     auth=MessageAuth.insecure()))
        assert list(tau) == [0.0] * 4 and fault & RobotFault.NO_KEY
    assert g.state.rejected == {"no key": 3}
    g = Gate(auth=MessageAuth.insecure())
    g.tick()
    tau, fault = g.tick(_command(g.gate, 1, sequence=1,
                                 auth=MessageAuth.insecure()))
    assert tau[0] == 10.0 and fault == RobotFault.INSECURE


def test_a_forged_answer_does_not_end_the_robots_wait():
    gate = RobotCommandGate(PARAMS, auth=KEY)
    real = _command(gate, 7, sequence=3)
    assert answers_status(real, 7, auth=KEY, robot_session=gate.robot_session)
    assert not answers_status(real, 8, auth=KEY,
                              robot_session=gate.robot_session)
    for f in _forged(gate, 7, sequence=4):
        assert not answers_status(f, 7, auth=KEY,
                                  robot_session=gate.robot_session)


# -- the controller side: the link in the LCM-driven loop ---------------------
def _status(k, session, *, pitch=0.0):
    m = exo_status()
    m.utime, m.sequence, m.num_joints = int(round(k * H * 1e6)), k, 4
    m.joint_position = [0.1, -0.2, 0.1, -0.2]
    m.joint_velocity = [0.0] * 4
    m.joint_torque = [1.0, 2.0, 3.0, 4.0]
    m.backpack_pitch, m.backpack_rate = pitch, 0.0
    m.grf_left, m.grf_right = [0.0, 400.0], [0.0, 300.0]
    m.has_horizontal_grf, m.enable = True, True
    m.session = session
    return m


class Controller:
    """The controller's loop on memq:// with the key; the test is the
    robot (and the attacker)."""

    def __init__(self):
        self.lcm = DrakeLcm("memq://")
        self.now = 0.0
        self.loop = ControllerLoop(
            make_hardware_diagram(PARAMS, controller=controller_diagram(
                gain=1.0)), PARAMS, lcm=self.lcm, auth=KEY,
            clock=lambda: self.now)
        self.raw: list[bytes] = []
        self.lcm.Subscribe("EXO_COMMAND", self.raw.append)

    def send(self, *datas, dt=H):
        self.now += dt
        n = len(self.raw)
        for d in datas:
            self.lcm.Publish("EXO_STATUS", d)
        self.loop.poll(0)
        self.lcm.HandleSubscriptions(0)
        return [exo_command.decode(d) for d in self.raw[n:]]


def test_controller_acts_only_on_its_robots_statuses():
    c, R = Controller(), new_session()
    out = c.send(KEY.sign_message(_status(0, R)))
    assert len(out) == 1 and KEY.verify(c.raw[-1]) is None
    assert (out[0].robot_session, out[0].sequence, out[0].status_sequence) \
        == (R, 1, 0)
    for k in range(1, 6):
        real = KEY.sign_message(_status(k, R))
        forged = _status(k + 1, R, pitch=0.0777)         # the next one, early
        untagged = forged.encode() + bytes(32)
        other_key = ATTACKER.sign_message(_status(k + 1, R, pitch=0.0777))
        out = c.send(real, untagged, other_key)
        # one command, answering the real status; the forgeries ignored
        assert [m.status_sequence for m in out] == [k]
    assert c.loop.link.rejected == {"untagged": 5, "bad tag": 5}
    assert c.loop.num_answered == 6 and c.loop.num_ignored == 10
    ctx = c.loop.context
    assert c.loop.diagram.GetOutputPort("backpack_pitch").Eval(ctx)[0] == 0.0
    # commands carry the controller's session and a sequence +1 each
    cmds = [exo_command.decode(d) for d in c.raw]
    assert [m.sequence for m in cmds] == list(range(1, 7))
    assert len({m.session for m in cmds}) == 1


def test_replayed_statuses_and_other_robot_sessions_get_no_tick():
    c, R = Controller(), new_session()
    sent = [KEY.sign_message(_status(k, R)) for k in range(20)]
    for d in sent:
        assert len(c.send(d)) == 1
    # authentic statuses of this session replayed: 3 old ones in a row
    # (which without sessions would resync the decoder to them)
    assert c.send(sent[2]) == [] and c.send(sent[3]) == []
    assert c.send(sent[4]) == []
    # another robot's session while this one is live: ignored
    assert c.send(KEY.sign_message(_status(0, new_session()))) == []
    assert c.loop.link.rejected == {"other robot session": 1}
    # the robot side restarts (new session, sequence from 0): followed once
    # the old session has been silent for the watchdog (3 periods); the
    # decoder takes the new stream at its third status
    R2 = new_session()
    out = [c.send(KEY.sign_message(_status(k, R2)), dt=4 * H if k == 0
                  else H) for k in range(4)]
    assert all(len(o) == 1 for o in out)
    assert [o[0].robot_session for o in out] == [R2] * 4
    assert out[3][0].status_sequence == 3 and out[3][0].enable


def test_the_newest_waiting_status_is_answered_the_rest_skipped():
    c, R = Controller(), new_session()
    for k in range(3):
        c.send(KEY.sign_message(_status(k, R)))
    # five statuses wait (the controller stalled, or the robot sends too
    # fast): one command, naming the newest, flagged; 4 skipped
    out = c.send(*[KEY.sign_message(_status(k, R)) for k in range(3, 8)])
    assert [m.status_sequence for m in out] == [7]
    assert out[0].fault_bits & Fault.STATUS_SKIPPED
    assert c.loop.num_skipped == 4
    assert c.loop.tick == 3 and out[0].utime == round(3 * H * 1e6)  # one tick
    # back to one at a time: no flag
    out = c.send(KEY.sign_message(_status(8, R)))
    assert not out[0].fault_bits & Fault.STATUS_SKIPPED


def test_replay_reproduces_the_online_skipping(tmp_path):
    # A lockstep run whose controller stalls for 6 ticks and then answers
    # the newest status in one tick: replaying its log (which has the
    # skipped statuses in it) gives every logged command exactly.
    path = tmp_path / "exo.lcmlog"
    ls = Lockstep(load_scenario(None, ["person.motion=stand"]), record=path,
                  auth=KEY)
    for k in range(60):
        ls.step(controller=not 20 <= k < 26)
    ls.finish()
    ls.close()
    assert ls.controller_loop.num_skipped == 6   # 20..25, 26 answered
    r = replay_log(path, ls.params, auth=KEY,
                   controller=scenario_controller(ls.scenario, ls.params))
    assert r.skipped_online == 6 and r.ticks == 61 - 6
    assert r.commands_matched == r.ticks and r.command_max_abs_diff == 0.0


# -- both sides in one process, with an attacker on the bus -------------------
def _lockstep_torques(attack: bool, ticks: int = 120):
    ls = Lockstep(load_scenario(None, ["person.motion=stand"]),
                  robot_session=12345)
    rng = np.random.default_rng(0)
    torques, rejected = [], 0
    for _ in range(ticks):
        r = ls.robot_loop
        r.publish_status(ls.robot_sim.get_context().get_time())
        ls.controller_loop.poll(0)
        if attack:   # after the controller's answer, before the latch
            s = exo_status.decode(r.last_status)
            c = exo_command()
            c.utime, c.status_sequence, c.num_joints = s.utime, s.sequence, 4
            c.motor_torque, c.enable = [7.77] * 4, True
            c.robot_session, c.session, c.sequence = s.session, 5, 10 ** 9
            c.tag = rng.bytes(32)
            ls.lcm.Publish("EXO_COMMAND", c.encode())
            ls.lcm.Publish("EXO_COMMAND", rng.bytes(40))
            forged = copy.copy(s)
            forged.sequence, forged.utime = s.sequence + 1, s.utime + 3000
            forged.backpack_pitch = 0.0777
            ls.lcm.Publish("EXO_STATUS", forged.encode())
        r.advance_to_latch()
        r.latch_newest()
        r.advance_to_next()
        d = ls.robot.diagram
        ctx = d.GetMyContextFromRoot(ls.robot_sim.get_context())
        torques.append(d.GetOutputPort("bridge_motor_torque").Eval(ctx).copy())
    rejected = ls.robot_gate_state().num_rejected
    return np.array(torques), rejected, ls.controller_loop.link.rejected


def test_an_attacker_on_the_bus_changes_no_applied_torque():
    # Lockstep: the forged commands, garbage and forged statuses arrive
    # after each real answer. The applied torques equal the clean run's
    # bit for bit (the statuses are the same physics: the forged ones
    # never reach the controller), and every forgery was counted.
    clean, _, _ = _lockstep_torques(False)
    attacked, rejected, status_rejected = _lockstep_torques(True)
    assert np.abs(clean).max() > 1.0
    np.testing.assert_array_equal(attacked, clean)
    # (the forged statuses carry the real tag of the status they copy; the
    # last one is still waiting when the run ends)
    assert rejected == 2 * 120 and status_rejected == {"bad tag": 119}


def test_commands_need_a_key_or_insecure(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["hardware", "--duration", "0.01"])
    assert "no --key" in str(e.value.code) and "keygen" in str(e.value.code)
    with pytest.raises(SystemExit) as e:
        main(["sim-hardware", "--duration", "0.01"])
    assert "no --key" in str(e.value.code)
    key = tmp_path / "exo.key"
    assert main(["keygen", str(key)]) == 0
    assert stat.S_IMODE(os.stat(key).st_mode) == 0o600
    assert main(["hardware", "--duration", "0.01", "--key", str(key)]) == 0
    assert "authenticated (HMAC-SHA256, key from" in capsys.readouterr().out
    assert main(["hardware", "--duration", "0.01", "--insecure"]) == 0
    assert "INSECURE" in capsys.readouterr().out
    os.chmod(key, 0o644)
    with pytest.raises(SystemExit) as e:
        main(["hardware", "--duration", "0.01", "--key", str(key)])
    assert "--key: key file" in str(e.value.code) and "chmod 600" in str(
        e.value.code)
    with pytest.raises(SystemExit) as e:
        main(["keygen", str(key)])
    assert "already exists" in str(e.value.code)

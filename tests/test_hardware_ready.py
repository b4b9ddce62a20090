"""The ready handshake (hardware/ready.py): the exo_ready message, the
heartbeat's rate, waiting with and without a bound; and the two processes
over udpm:// on loopback (ttl=0) started 6 s apart in either order: every
status answered once both are up."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from pydrake.lcm import DrakeLcm

from exo_drake.cli.main import main
from exo_drake.hardware.auth import generate_key_file
from exo_drake.hardware.lcm_log import read_events
from exo_drake.hardware.lcmtypes import exo_ready
from exo_drake.hardware.loop_stats import AnswerStats
from exo_drake.hardware.ready import (HEARTBEAT_S, READY_CHANNEL, Heartbeat,
                                      ReadyBoard, ready_message, wait_for)

from test_hardware_two_process import (LOGGER, _default_sigint, _exo_drake,
                                       _loopback_multicast, _url)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_ready_message_round_trips_and_names_its_role():
    m = ready_message("controller", period=0.003, status_channel="S",
                      command_channel="C", utime=12)
    d = exo_ready.decode(m.encode())
    assert (d.role, d.period_us, d.status_channel, d.command_channel,
            d.utime) == ("controller", 3000, "S", "C", 12)
    with pytest.raises(ValueError, match="role: one of"):
        ready_message("bridge", period=0.003, status_channel="S",
                      command_channel="C")


def test_heartbeat_every_half_second_while_active():
    lcm, clock = DrakeLcm("memq://"), Clock()
    board = ReadyBoard(lcm)
    active = [True]
    hb = Heartbeat(lcm, ready_message("controller", period=0.003,
                                      status_channel="S", command_channel="C"),
                   active=lambda: active[0], clock=clock)
    assert hb.sent == 1                       # at once
    for t in (0.1, 0.2, 0.49):                # not again within 0.5 s
        clock.t = t
        hb.beat()
    assert hb.sent == 1
    clock.t = HEARTBEAT_S + 1e-6
    hb.beat()
    assert hb.sent == 2
    active[0] = False                         # the first status came
    clock.t = 5.0
    hb.beat()
    assert hb.sent == 2
    lcm.HandleSubscriptions(0)
    assert board.heard["controller"].utime == int((HEARTBEAT_S + 1e-6) * 1e6)


def test_wait_for_says_once_and_gives_up_at_its_bound():
    lcm = DrakeLcm("memq://")
    board = ReadyBoard(lcm)
    said = []
    t0 = time.monotonic()
    assert wait_for(lcm, board, "controller", timeout=0.3, say=said.append,
                    waiting_text="waiting") is None
    assert 0.3 <= time.monotonic() - t0 < 2.0
    assert said == ["waiting"]
    lcm.Publish(READY_CHANNEL, b"garbage")
    lcm.Publish(READY_CHANNEL, ready_message(
        "controller", period=0.003, status_channel="S",
        command_channel="C").encode())
    said.clear()
    m = wait_for(lcm, board, "controller", timeout=None, say=said.append,
                 waiting_text="waiting")
    assert m.role == "controller" and board.undecodable == 1
    assert said in ([], ["waiting"])


@pytest.mark.slow
def test_robot_without_controller_warns_once_and_streams(capsys):
    # memq://null: no controller can answer; a 1 s bound, then 0.3 s of
    # statuses (101 ticks) into the bus (no key: nothing to authenticate)
    assert main(["sim-hardware", "--insecure", "--duration", "0.3",
                 "--wait-controller", "1", "--command-wait", "0.001"]) == 0
    out = capsys.readouterr().out
    assert out.count("WARNING: no controller ready after 1 s") == 1
    assert "ready (a first tick took" in out and "101 ticks" in out


def test_wait_controller_flag_is_checked():
    with pytest.raises(SystemExit, match=r"--wait-controller: must be in "
                                         r"\[0, 3600\] s"):
        main(["sim-hardware", "--wait-controller", "-1"])
    with pytest.raises(SystemExit, match="--wait-controller: for the "
                                         "two-process mode"):
        main(["sim-hardware", "--lockstep", "--wait-controller", "1"])


GAP_S = 6.0
DURATION = 3.0


@pytest.mark.slow
@pytest.mark.usefixtures("realtime_turn")
@pytest.mark.parametrize("first", ["controller", "robot"])
def test_six_second_gap_either_order_leaves_no_status_unanswered(tmp_path,
                                                                 first):
    """The robot streams only once the controller is ready: with the
    controller started 6 s before the robot, or 6 s after it, the
    recording's 1001 statuses (3 s at 333 Hz) are each answered by exactly
    one enabled command. (Before the handshake: 421 of them unanswered
    with the robot started 6 s late.) The robot waits up to 1 s for each
    answer, as in test_hardware_two_process.py: with a 50 ms wait, a
    controller held up longer than that under the full suite found two
    statuses waiting and answered only the newer (one ``skipped``, seen
    once in CI as 1000 answered and 1 unanswered)."""
    url = _url()
    reason = _loopback_multicast(url)
    if reason:
        pytest.skip(reason)
    if not LOGGER.is_file():
        pytest.skip(f"the lcm package's lcm-logger is not at {LOGGER}")
    log = tmp_path / "exo.lcmlog"
    logger = subprocess.Popen(
        [str(LOGGER), f"--lcm-url={url}",
         "--channel=EXO_STATUS|EXO_COMMAND|EXO_READY", "--quiet", str(log)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        preexec_fn=_default_sigint)
    key = generate_key_file(tmp_path / "exo.key")  # both sides authenticate
    hw_args = ("hardware", "--lcm-url", url, "--key", str(key), "--watchdog",
               "0.2", "--timing")
    sim_args = ("sim-hardware", "--lcm-url", url, "--key", str(key),
                "--duration", str(DURATION), "--command-wait", "1.0",
                "--timing")
    procs = []
    try:
        if first == "controller":
            hw = _exo_drake(*hw_args, out=tmp_path / "hardware.out")
            procs.append(hw)
            time.sleep(GAP_S)
            sim = _exo_drake(*sim_args, out=tmp_path / "sim.out")
        else:
            sim = _exo_drake(*sim_args, out=tmp_path / "sim.out")
            time.sleep(GAP_S)
            hw = _exo_drake(*hw_args, out=tmp_path / "hardware.out")
            procs.append(hw)
        procs.append(sim)
        assert sim.wait(timeout=600) == 0, (tmp_path / "sim.out").read_text()
        time.sleep(0.5)
    finally:
        for p in (*procs, logger):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (*procs, logger):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    hw_out = (tmp_path / "hardware.out").read_text()
    sim_out = (tmp_path / "sim.out").read_text()
    assert hw.returncode == 0, hw_out
    assert "exo-drake hardware: ready" in hw_out
    assert "exo-drake sim-hardware: ready" in sim_out
    assert "the controller is ready" in sim_out and "WARNING" not in sim_out
    if first == "robot":
        assert sim_out.count("waiting for the controller") == 1
    events = read_events(log, ("EXO_STATUS", "EXO_COMMAND", READY_CHANNEL))
    roles = {exo_ready.decode(e.data).role for e in events
             if e.channel == READY_CHANNEL}
    assert roles == {"controller", "robot"}
    a = AnswerStats.from_events(events, period=0.003)
    assert a.statuses == int(round(DURATION / 0.003)) + 1 == 1001
    assert (a.answered_once, a.answered_twice, a.unanswered) == (
        1001, 0, 0), hw_out
    assert ("1001 statuses received, 1001 answered, 0 skipped (older than "
            "the newest waiting), 0 ignored") in hw_out

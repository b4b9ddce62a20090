"""`exo-drake sim-hardware` and `exo-drake hardware` as two processes over
a real LCM bus -- ``udpm://`` on loopback with ``ttl=0`` -- recorded by the
``lcm-logger`` of the ``lcm`` package, against the one-process lockstep run
(docs/architecture.md, "Hardware over LCM").

Expected: the controller's LCM-driven loop answers every status exactly
once whatever the scheduling of the processes, so the closed loop is the
lockstep's one-tick loop; the only way the two runs can differ is a robot
latching an answer one tick late (it waits ``--command-wait`` for it).
Under the full suite on a shared 2-core machine answers took up to 60 ms,
and four of them later than a 50 ms wait set off a burst of 156
``QP_FAILED`` ticks (a single two-tick loop is enough), so the robot waits
up to 1 s here (0.2 s in the run with dropped statuses, each of which
costs the wait); the simulated exo does not keep real time on this
machine anyway (its ticks take 4-15 ms of wall time), and for the same
reason the controller's wall-clock watchdog is set to 0.2 s
(``--watchdog``), lest it zero a robot that is only slow. With no answer
late the run is deterministic: the closed loop of the lockstep run (and,
with the seeded faults, the same run every time). Stated
bounds: no QP_FAILED tick (the lockstep run has none), peak joint speeds
within 0.1 rad/s of the lockstep's (eq. 27 holds them near 3 rad/s; the
free-running loops this replaced reached 3.5-4.2), and ``replay`` of the
recording equal to the logged commands and to the controller's own record
of its estimate (``hardware --log``), tick by tick, to 1e-9 Nm (it runs the
same loop on the same statuses). With 1 ms of status jitter and 1 % of the statuses
dropped the run stays stable by the same bounds.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import lcm
import numpy as np
import pytest

from exo_drake.hardware.auth import MessageAuth, generate_key_file
from exo_drake.hardware.bus import LcmBus
from exo_drake.hardware.lcm_log import read_events
from exo_drake.hardware.lcmtypes import (exo_command, exo_diagnostics,
                                         exo_status)
from exo_drake.runs.lockstep import scenario_controller, subject_params
from exo_drake.hardware.loop_stats import AnswerStats
from exo_drake.runs.replay import replay_events
from exo_drake.ports import Fault
from exo_drake.config.scenario import load_scenario

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("realtime_turn")]

DURATION = 10.0        # s of WECC walking (the default scenario)
FAULT_DURATION = 5.0
LOGGER = Path(lcm.__file__).resolve().parent.parent / "bin" / "lcm-logger"


def _url() -> str:
    # a port of its own, so that no other bus on this machine mixes in
    return f"udpm://239.255.76.67:{random.randint(7700, 7999)}?ttl=0"


def _loopback_multicast(url: str) -> str | None:
    """None if a message published on ``url`` comes back within 1 s, else
    the reason to skip."""
    try:
        rx, tx = LcmBus(url), LcmBus(url)
        got = []
        rx.Subscribe("PROBE", got.append)
        tx.Publish("PROBE", b"x")
        end = time.monotonic() + 1.0
        while not got and time.monotonic() < end:
            rx.HandleSubscriptions(50)
    except Exception as e:  # lcm raises IOError/RuntimeError on no route
        got, err = [], f" ({e})"
    else:
        err = ""
    if got:
        return None
    return ("multicast on loopback unavailable" + err + ": udpm:// with "
            "ttl=0 needs a multicast route on lo (as root: ip link set lo "
            "multicast on; ip route add 239.0.0.0/8 dev lo)")


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default, so that Python
    there raises KeyboardInterrupt on it. (A suite run as a shell's
    background job ignores SIGINT, and an ignored signal is inherited.)"""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _exo_drake(*args: str, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "exo_drake.cli.main", *args],
        stdout=out.open("w"), stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=_default_sigint)


def _two_processes(tmp: Path, *sim_args: str) -> tuple[list, str, str]:
    """Logger, controller, simulated exo on a fresh udpm:// URL; returns
    (the logger's events, controller output, robot output)."""
    url = _url()
    reason = _loopback_multicast(url)
    if reason:
        pytest.skip(reason)
    if not LOGGER.is_file():
        pytest.skip(f"the lcm package's lcm-logger is not at {LOGGER}")
    log = tmp / "exo.lcmlog"
    key = tmp / "exo.key"
    if not key.exists():
        generate_key_file(key)   # both sides authenticate (docs/security.md)
    logger = subprocess.Popen(
        [str(LOGGER), f"--lcm-url={url}",
         "--channel=EXO_STATUS|EXO_COMMAND|EXO_DIAGNOSTICS",
         "--quiet", str(log)], stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, preexec_fn=_default_sigint)
    hw = _exo_drake("hardware", "--lcm-url", url, "--key", str(key),
                    "--watchdog", "0.2",
                    "--timing", "--log", str(tmp / "online.npz"),
                    out=tmp / "hardware.out")
    try:
        # the controller is up when it prints its first line (start-up
        # includes loading or, after a source change, compiling the
        # kernels: minutes on a loaded 2-core machine)
        end = time.monotonic() + 300
        while not (tmp / "hardware.out").read_text().strip():
            assert hw.poll() is None, (tmp / "hardware.out").read_text()
            assert time.monotonic() < end, "controller did not start"
            time.sleep(0.1)
        sim = _exo_drake("sim-hardware", "--lcm-url", url, "--key", str(key),
                         "--timing", *sim_args, out=tmp / "sim.out")
        assert sim.wait(timeout=400) == 0, (tmp / "sim.out").read_text()
        time.sleep(0.5)
    finally:
        for p in (hw, logger):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (hw, logger):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    assert hw.returncode == 0, (tmp / "hardware.out").read_text()
    return (read_events(log), (tmp / "hardware.out").read_text(),
            (tmp / "sim.out").read_text())


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory):
    """The one-process reference, run as a third process alongside the
    first two-process run (the robot and the controller mostly wait for
    each other, leaving a core free): a callable giving its peak |joint
    speed| over the first ``t`` seconds, its QP_FAILED ticks, the scenario
    and the subject-fitted params."""
    out = tmp_path_factory.mktemp("lockstep")
    proc = _exo_drake("sim-hardware", "--lockstep", "--duration",
                      str(DURATION), "--out", str(out / "run"),
                      "--no-lcm-log", out=out / "lockstep.out")
    scenario = load_scenario(None, [f"duration={DURATION}"])
    params = subject_params(scenario)

    def result(t: float = DURATION):
        assert proc.wait(timeout=600) == 0, (out / "lockstep.out").read_text()
        with np.load(out / "run" / "log.npz") as f:
            keep = f["t"] <= t + 1e-9
            peak = np.max(np.abs(f["v"][keep, 1:]), axis=0)
            qp = int(np.count_nonzero(f["fault"][keep].astype(int)
                                      & Fault.QP_FAILED))
        return peak, qp, scenario, params
    yield result
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def _closed_loop(events):
    statuses = [exo_status.decode(e.data) for e in events
                if e.channel == "EXO_STATUS"]
    commands = [exo_command.decode(e.data) for e in events
                if e.channel == "EXO_COMMAND"]
    peak = np.max(np.abs([s.joint_velocity for s in statuses]), axis=0)
    qp_failed = sum(1 for c in commands if c.fault_bits & Fault.QP_FAILED)
    return statuses, peak, qp_failed


def _replay_exact(events, scenario, params, online: Path, auth):
    """``replay`` of the recording against the controller's own record of
    the run (``hardware --log``): the same commands and, tick by tick, the
    same interaction-torque estimate, gait state and fault bits, to 1e-9
    (the same loop on the same statuses)."""
    r = replay_events(events, params,
                      controller=scenario_controller(scenario, params),
                      auth=auth)
    assert r.commands_matched == r.ticks and r.command_max_abs_diff <= 1e-9
    with np.load(online) as f:
        live = {k: f[k] for k in f.files}
    assert len(live["tick"]) == r.ticks
    np.testing.assert_allclose(r.log["t"], live["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.log["tau_int_estimate"],
                               live["tau_int_estimate"], rtol=0, atol=1e-9)
    assert np.abs(live["tau_int_estimate"]).max() > 1.0  # a real estimate
    np.testing.assert_array_equal(r.log["gait_state"], live["gait_state"][:, 0])
    np.testing.assert_array_equal(r.log["fault"], live["fault"][:, 0])
    return r


def _diagnostics_exact(events, online: Path, period: float) -> int:
    """The EXO_DIAGNOSTICS that `hardware` published (on by default) over
    the real bus: one per tick, each equal to the controller's own record
    of that tick (``hardware --log``) and to its command, bit for bit (the
    same doubles, encoded exactly); returns how many."""
    diags = [exo_diagnostics.decode(e.data) for e in events
             if e.channel == "EXO_DIAGNOSTICS"]
    commands: dict[int, exo_command] = {}
    for e in events:     # a tick's command is the first with its utime
        if e.channel == "EXO_COMMAND":   # (the watchdog's repeat it)
            c = exo_command.decode(e.data)
            commands.setdefault(c.utime, c)
    with np.load(online) as f:
        live = {k: f[k] for k in f.files}
    row = {int(k): i for i, k in enumerate(live["tick"])}
    assert len(diags) == len(row)
    for m in diags:
        i = row[int(round(m.utime / (period * 1e6)))]
        assert list(m.tau_int_estimate) == list(live["tau_int_estimate"][i])
        assert m.gait_state == live["gait_state"][i, 0]
        assert m.controller_fault_bits == live["fault"][i, 0]
        c = commands[m.utime]
        assert list(m.motor_torque) == list(c.motor_torque)
        assert m.fault_bits == c.fault_bits
    return len(diags)


def test_two_processes_over_udpm_as_stable_as_lockstep(tmp_path, lockstep):
    events, hw_out, sim_out = _two_processes(tmp_path, "--duration",
                                             str(DURATION), "--command-wait",
                                             "1.0")
    peak_ls, qp_ls, scenario, params = lockstep()
    # A real walk (measured peak 2.68 rad/s: the person's 2.0 plus the exo's
    # overshoot against the cuffs) under the X2's 3.2 rad/s peak (eq. 27
    # limits the commanded rate to 3.0).
    assert qp_ls == 0 and 2.0 < peak_ls.max() < 3.2
    statuses, peak, qp_failed = _closed_loop(events)
    n = int(DURATION / params.control_period) + 1
    assert [s.sequence for s in statuses] == list(range(n))  # 3334 sent
    a = AnswerStats.from_events(events, period=params.control_period)
    assert (a.statuses, a.answered_once, a.answered_twice, a.unanswered) == (
        n, n, 0, 0), a
    assert qp_failed == 0
    np.testing.assert_allclose(peak, peak_ls, atol=0.1)
    r = _replay_exact(events, scenario, params, tmp_path / "online.npz",
                      MessageAuth.from_key_file(tmp_path / "exo.key"))
    assert r.commands_matched == n
    assert _diagnostics_exact(events, tmp_path / "online.npz",
                              params.control_period) == n
    assert (f"{n} statuses received, {n} answered, 0 skipped (older than "
            "the newest waiting), 0 ignored") in hw_out
    assert "statuses rejected by the link: none; authenticated" in hw_out
    assert "0 rejected (none); authenticated" in sim_out
    assert "timing: " in hw_out and "latency median" in hw_out


def test_jitter_and_dropped_statuses_stay_stable(tmp_path, lockstep):
    # 5 s (three gait cycles) are enough to see a chatter start
    events, hw_out, sim_out = _two_processes(
        tmp_path, "--duration", str(FAULT_DURATION), "--command-wait", "0.2",
        "--status-jitter", "0.001", "--status-drop", "0.01", "--fault-seed",
        "3")
    peak_ls, _, scenario, params = lockstep(FAULT_DURATION)
    statuses, peak, qp_failed = _closed_loop(events)
    n = int(FAULT_DURATION / params.control_period) + 1
    dropped = n - len(statuses)
    assert 5 <= dropped <= 35  # 1 % of 1667, binomial (mean 17, sd 4)
    a = AnswerStats.from_events(events, period=params.control_period)
    # every status that reached the bus answered once; none twice
    assert a.answered_once == len(statuses) and a.answered_twice == 0, a
    assert qp_failed == 0
    np.testing.assert_allclose(peak, peak_ls, atol=0.1)
    _replay_exact(events, scenario, params, tmp_path / "online.npz",
                  MessageAuth.from_key_file(tmp_path / "exo.key"))
    assert (f"{len(statuses)} answered, 0 skipped (older than the newest "
            "waiting), 0 ignored") in hw_out

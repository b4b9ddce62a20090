"""`exo-drake sim-x2-can` + `exo-drake x2-bridge --paced` + `exo-drake
hardware` as three processes, the X2's CAN frames on python-can's
``udp_multicast`` (a random group and port, hop limit 0) and LCM on
``udpm://`` with ttl=0, recorded by ``lcm-logger`` (docs/x2.md).

Expected, 10 s of WECC walking: every status answered by exactly one
command; the torque each simulated drive applies equals the torque the
bridge wrote for that status (the same drive units), which is the enable
ramp times the gate's torque to half a drive unit (0.0195 Nm), and the
gate's torque is the controller's command clipped to 80 Nm wherever the
gate flagged nothing; peak joint speeds within 0.1 rad/s of `sim-hardware
--lockstep` on the same scenario (the CAN chain quantises angles to 6 urad,
torques to 0.039 Nm and the gauges to CORC's scale, and ramps the torque in
over 0.5 s at the start); ``replay`` of the recording equal to the logged
commands to 1e-9 Nm. Faults, each switched on in ``sim-x2-can``: zero
applied torque within one period plus the fault's watchdog, the fault named
on X2_ROBOT_STATUS, and the torque back only through the ramp.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import lcm
import numpy as np
import pytest

from exo_drake.hardware.auth import MessageAuth, generate_key_file
from exo_drake.hardware.lcm_log import read_events
from exo_drake.hardware.lcmtypes import (exo_command, exo_status,
                                         x2_robot_status)
from exo_drake.hardware.loop_stats import AnswerStats
from exo_drake.hardware.x2.canbus import multicast_ttl, open_can_bus
from exo_drake.hardware.x2.config import CanBus
from exo_drake.hardware.x2.monitor import X2Fault
from exo_drake.runs.lockstep import scenario_controller, subject_params
from exo_drake.runs.replay import replay_events
from exo_drake.config.scenario import load_scenario

LOGGER = Path(lcm.__file__).resolve().parent.parent / "bin" / "lcm-logger"
H = 0.003
DURATION = 10.0
SETS = ("sensors.grf_mode=insole", "sensors.torque_quantise=false")
CHANNELS = "EXO_STATUS|EXO_COMMAND|X2_ROBOT_STATUS"


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _proc(*args: str, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        ["nice", "-n", "10", sys.executable, "-m", "exo_drake.cli.main", *args],
        stdout=out.open("w"), stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=_default_sigint)


def _wait_for(path: Path, text: str, proc, timeout: float) -> None:
    end = time.monotonic() + timeout
    while text not in path.read_text():
        assert proc.poll() is None, path.read_text()
        assert time.monotonic() < end, f"no {text!r} in {path}"
        time.sleep(0.1)


def _x2_config(tmp: Path) -> Path:
    group = f"239.74.{random.randint(0, 255)}.{random.randint(1, 254)}"
    path = tmp / "x2.yaml"
    path.write_text(f"bus: {{interface: udp_multicast, channel: {group}, "
                    f"port: {random.randint(20000, 60000)}}}\n"
                    "imu: {channel: ''}\n")
    return path


def run_three(tmp: Path, duration: float, *sim_args: str):
    """Logger, controller, simulated X2, bridge; returns (events, sim log,
    bridge output)."""
    if not LOGGER.is_file():
        pytest.skip(f"the lcm package's lcm-logger is not at {LOGGER}")
    url = f"udpm://239.255.76.67:{random.randint(8000, 8999)}?ttl=0"
    cfg = _x2_config(tmp)
    log = tmp / "x2.lcmlog"
    logger = subprocess.Popen(
        [str(LOGGER), f"--lcm-url={url}", f"--channel={CHANNELS}", "--quiet",
         str(log)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        preexec_fn=_default_sigint)
    sets = [a for s in SETS for a in ("--set", s)]
    key = tmp / "exo.key"   # the bridge applies only authenticated commands
    generate_key_file(key)
    hw = _proc("hardware", "--lcm-url", url, "--key", str(key), "--watchdog",
               "1.0", *sets, out=tmp / "hardware.out")
    procs = [hw, logger]
    try:
        end = time.monotonic() + 300
        while not (tmp / "hardware.out").read_text().strip():
            assert hw.poll() is None, (tmp / "hardware.out").read_text()
            assert time.monotonic() < end, "controller did not start"
            time.sleep(0.1)
        sim = _proc("sim-x2-can", "--x2-config", str(cfg), "--duration",
                    str(duration), "--log", str(tmp / "sim.npz"), *sets,
                    *sim_args, out=tmp / "sim.out")
        procs.append(sim)
        _wait_for(tmp / "sim.out", "nodes up", sim, 300)
        bridge = _proc("x2-bridge", "--x2-config", str(cfg), "--lcm-url", url,
                       "--key", str(key), "--paced", "--duration", str(duration), "--timing",
                       out=tmp / "bridge.out")
        procs.append(bridge)
        assert bridge.wait(timeout=900) == 0, (tmp / "bridge.out").read_text()
        assert sim.wait(timeout=120) == 0, (tmp / "sim.out").read_text()
        time.sleep(0.5)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    with np.load(tmp / "sim.npz") as f:
        sim_log = {k: f[k] for k in f.files}
    return read_events(log), sim_log, (tmp / "bridge.out").read_text()


def _decode(events):
    st = [exo_status.decode(e.data) for e in events if e.channel == "EXO_STATUS"]
    cm = [exo_command.decode(e.data) for e in events
          if e.channel == "EXO_COMMAND"]
    rb = [x2_robot_status.decode(e.data) for e in events
          if e.channel == "X2_ROBOT_STATUS"]
    return st, cm, {r.status_sequence: r for r in rb if r.status_sequence >= 0}


def test_udp_multicast_bus_has_ttl_zero():
    bus = open_can_bus(CanBus(interface="udp_multicast",
                              channel="239.74.1.1",
                              port=random.randint(20000, 60000)))
    try:
        assert multicast_ttl(bus) == 0   # read back from the socket
    finally:
        bus.shutdown()


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory):
    out = tmp_path_factory.mktemp("x2lockstep")
    sets = [a for s in SETS for a in ("--set", s)]
    proc = _proc("sim-hardware", "--lockstep", "--duration", str(DURATION),
                 "--out", str(out / "run"), "--no-lcm-log", *sets,
                 out=out / "lockstep.out")

    def peak():
        assert proc.wait(timeout=900) == 0, (out / "lockstep.out").read_text()
        with np.load(out / "run" / "log.npz") as f:
            return np.max(np.abs(f["v"][:, 1:]), axis=0)
    yield peak
    if proc.poll() is None:
        proc.kill()
        proc.wait()


@pytest.mark.slow
@pytest.mark.usefixtures("realtime_turn")
def test_three_processes_walk_like_lockstep(tmp_path, lockstep):
    events, sim, out = run_three(tmp_path, DURATION)
    statuses, commands, robot = _decode(events)
    n = int(DURATION / H) + 1
    assert [s.sequence for s in statuses] == list(range(n))
    a = AnswerStats.from_events(events, period=H)
    assert (a.statuses, a.answered_once, a.answered_twice, a.unanswered) == (
        n, n, 0, 0), a
    assert all(not s.has_horizontal_grf for s in statuses)
    # what the drives applied = what the bridge wrote, status by status
    # (sim tick k applies the torque written for status k)
    m = len(sim["applied_torque"])
    assert m >= n - 1
    written = np.array([robot[k].torque_written for k in range(m)])
    np.testing.assert_array_equal(sim["applied_torque"], written)
    ramp = np.array([robot[k].ramp for k in range(m)])
    gate = np.array([robot[k].gate_torque for k in range(m)])
    assert np.abs(written - ramp[:, None] * gate).max() <= 0.5 * 0.0390775 + 1e-9
    assert ramp[0] > 0 and ramp[-1] == 1.0
    cmd = {c.status_sequence: c for c in commands}
    clean = [k for k in range(m) if robot[k].gate_fault == 0]
    assert len(clean) > 0.9 * m
    for k in clean:
        np.testing.assert_allclose(robot[k].gate_torque,
                                   np.clip(cmd[k].motor_torque, -80, 80),
                                   rtol=0, atol=1e-12)
    assert max(abs(x) for k in clean for x in robot[k].gate_torque) > 10.0
    peak = np.max(np.abs([s.joint_velocity for s in statuses]), axis=0)
    np.testing.assert_allclose(peak, lockstep(), atol=0.1)
    scenario = load_scenario(None, [f"duration={DURATION}", *SETS])
    params = subject_params(scenario)
    r = replay_events(events, params,
                      controller=scenario_controller(scenario, params),
                      auth=MessageAuth.from_key_file(tmp_path / "exo.key"))
    assert r.commands_matched == r.ticks == n
    assert r.command_max_abs_diff <= 1e-9
    assert "timing: SYNC -> torque written median" in out
    assert re.search(r"commands: \d+ accepted, 0 rejected \(none\); "
                     "authenticated", out), out
    print(out)


# (kind, spec, watchdog [s] beyond one period, the bit named)
FAULTS = (
    ("heartbeat stops", "heartbeat:3@0.6+0.15", 0.05, X2Fault.NODE_LOST),
    ("drive EMCY", "emcy:2@1.2+0.05", 0.0, X2Fault.EMCY),
    ("frames dropped", "drop:18@2.0+0.1", 3 * H, X2Fault.PDO_MISSING),
    ("frames late", "late:1@2.6+0.1", 3 * H, X2Fault.PDO_MISSING),
    ("bus-off", "bus-off@3.2+0.05", 1.5 * H, X2Fault.BUS_OFF),
)
ACKS = ("dead-man@1.5+0.03", "dead-man@3.5+0.03")   # acknowledge latched faults


def fault_table(sim, robot):
    """Per fault: time to zero applied torque, the fault named, recovery."""
    t = sim["t"][:len(sim["applied_torque"])]
    tau = sim["applied_torque"]
    rows = []
    for name, spec, watchdog, bit in FAULTS:
        start = float(spec.split("@")[1].split("+")[0])
        dur = float(spec.split("+")[1])
        k0 = int(round(start / H))
        zero = next(k for k in range(k0, len(t)) if not np.any(tau[k]))
        seen = [robot[k] for k in range(k0, min(len(t), zero + 40))
                if robot[k].bridge_fault & bit]
        text = seen[0].fault_text if seen else ""
        k_end = int(round((start + dur) / H))
        back = next((k for k in range(k_end, len(t)) if np.any(tau[k])), None)
        ramp_back = robot[back].ramp if back is not None else None
        rows.append((name, spec, (zero - k0) * H, h_plus(watchdog), bit.name,
                     text, None if back is None else (back - k_end) * H,
                     ramp_back))
    return rows


def h_plus(watchdog: float) -> float:
    return H + watchdog


@pytest.mark.slow
@pytest.mark.usefixtures("realtime_turn")
def test_faults_zero_the_torque_and_come_back_through_the_ramp(tmp_path):
    args = [a for spec in [*(f[1] for f in FAULTS), *ACKS]
            for a in ("--fault", spec)]
    events, sim, out = run_three(tmp_path, 4.0, *args)
    _, _, robot = _decode(events)
    rows = fault_table(sim, robot)
    lines = ["fault | switched on | time to zero torque | bound | reported | "
             "recovery after it clears (ramp at the first torque)"]
    for name, spec, t0, bound, bit, text, back, ramp in rows:
        lines.append(f"{name} | {spec} | {1e3 * t0:.0f} ms | {1e3 * bound:.0f} "
                     f"ms | {bit}: {text} | "
                     + (f"{1e3 * back:.0f} ms, ramp {ramp:.3f}" if back is
                        not None else "none"))
        assert t0 <= bound + 1e-9, lines[-1]
        assert text, f"{name}: no {bit} named on X2_ROBOT_STATUS"
        assert back is not None and ramp is not None and ramp < 0.05, lines[-1]
    (tmp_path / "fault_table.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

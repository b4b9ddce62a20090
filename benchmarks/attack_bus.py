"""Attacks and faults on the LCM bus between the controller and the robot side.

    python benchmarks/attack_bus.py [ATTACK ...] [--duration 5] [--json FILE]

Runs ``exo-drake hardware`` as a process on a fresh ``udpm://`` URL on
loopback (``ttl=0``: nothing leaves this machine), the simulated exo's
robot side (``hardware/sim_robot.py`` in ``hardware/robot_loop.py``'s
real-time loop, the code of ``exo-drake sim-hardware``) in this process,
where every tick's applied torque and gate state can be read, and, for
the bus attacks, a third process (this script with ``--attacker``) that
has no key and publishes on the same channels:

- ``none``: no attacker (the reference);
- ``forge-commands``: answers every status with an enabled 7.77 Nm command
  naming it;
- ``forge-statuses``: after each real status k, a status k + 1 with the
  clock one period on and the backpack pitch ``MARK`` (0.0777 rad, which
  the simulated walk never reads exactly): the controller's ``--log``
  shows the ticks computed from forged readings;
- ``replay-commands``: after each new real command, re-sends the previous
  real command byte for byte (an authentic, older command);
- ``overtorque``: five enabled 100 Nm commands (the robot side's drive
  torque shutdown) answering statuses 667-671 (t = 2 s);
- ``garbage``: 25 000 malformed messages in 5 s on both channels (random
  bytes, truncated, wrong fingerprint, oversized, NaN/inf torques, a
  status sequence never sent).

and two timing faults with no simulated exo (this process is the robot,
statuses of a standing posture signed as a robot would sign them):

- ``rate10x``: statuses at 10 times the control rate, the robot's clock
  (utime) one period a status, 5 s;
- ``bursts``: statuses at the control rate, released in bursts of 10
  every 10 periods (a buffering bridge or switch), 5 s.

``--controller-nice N`` runs the controller at niceness N (a real-time
loop run at a lower priority than the machine's other work measures the
scheduler; the robot's computer runs nothing else).

With the project's authentication (``exo_drake.hardware.auth``) the
controller and the robot side share a key made for the run; the attacker
has none. The same script measures the code before authentication
existed (it then runs both sides without a key): run it with
``PYTHONPATH=<an export of that commit>``.

Counts (per attack): robot ticks, ticks with torque applied, ticks whose
torque came from a forged / replayed command, robot-side shutdown ticks,
controller ticks computed from forged statuses and the robot ticks that
applied their commands, ticks lost to garbage (the robot's gate rejected
the newest message, ``COMMAND_INVALID``, or the controller answered with a
zero ``STATUS_INVALID`` command); for the timing faults the status to
command latency (the command's receive time minus the send time of the
status it names) and how many statuses were answered or skipped.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import random
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from cases import run_cases
from cli_module import CLI

ATTACKS = ("none", "forge-commands", "forge-statuses", "replay-commands",
           "overtorque", "garbage")
TIMING = ("rate10x", "bursts")
MARK = 0.0777          # forged backpack pitch [rad]
FORGED_TORQUE = 7.77   # Nm
OVERTORQUE_NM = 100.0
GARBAGE = 25_000
PERIOD = 0.003
HERE = Path(__file__).resolve()


def _url() -> str:
    return f"udpm://239.255.76.{random.randint(1, 250)}:" \
           f"{random.randint(20000, 60000)}?ttl=0"


def _auth_module():
    try:
        from exo_drake.hardware import auth  # noqa: PLC0415 (optional: new code)
    except ImportError:
        return None
    return auth


# -- the attacker (a third process) ------------------------------------------
def attacker(kind: str, url: str, duration: float, seed: int) -> None:
    """Publishes as ``kind`` on ``url`` until SIGTERM or ``duration`` + 60 s."""
    import lcm  # noqa: PLC0415 (the attacker process only)

    from exo_drake.hardware.lcmtypes import (exo_command,  # noqa: PLC0415
                                             exo_status)
    bus = lcm.LCM(url)
    rng = np.random.default_rng(seed)
    state = {"seen": set(), "last_real": None, "sent": 0, "template_s": None,
             "template_c": None, "overtorque": 0}

    def forged(c, s):
        """Fill a forged command's link fields as well as one can without
        the key: this robot's session, a fresh controller session, a
        sequence far ahead, a random tag (new code only)."""
        if hasattr(c, "robot_session"):
            c.robot_session = s.session
            c.session = int(rng.integers(1, 2 ** 62))
            c.sequence = 2 ** 40 + state["sent"]
            c.tag = rng.bytes(32)
        return c.encode()

    def on_status(_ch, data):
        try:
            s = exo_status.decode(data)
        except Exception:
            return
        if state["template_s"] is None:
            state["template_s"] = data
        if s.backpack_pitch == MARK:
            return                      # our own forgery coming back
        if kind == "forge-commands":
            c = exo_command()
            c.utime, c.status_sequence, c.num_joints = s.utime, s.sequence, 4
            c.motor_torque = [FORGED_TORQUE] * 4
            c.enable, c.controller_mode, c.fault_bits = True, 1, 0
            bus.publish("EXO_COMMAND", forged(c, s))
            state["sent"] += 1
        elif kind == "forge-statuses":
            s.sequence = ((s.sequence + 1 + 2 ** 31) % 2 ** 32) - 2 ** 31
            s.utime += int(round(PERIOD * 1e6))
            s.backpack_pitch = MARK
            bus.publish("EXO_STATUS", s.encode())
            state["sent"] += 1
        elif kind == "overtorque" and 667 <= s.sequence < 672:
            c = exo_command()
            c.utime, c.status_sequence, c.num_joints = s.utime, s.sequence, 4
            c.motor_torque = [OVERTORQUE_NM] * 4
            c.enable, c.controller_mode, c.fault_bits = True, 1, 0
            bus.publish("EXO_COMMAND", forged(c, s))
            state["sent"] += 1

    def on_command(_ch, data):
        if state["template_c"] is None:
            state["template_c"] = data
        if kind != "replay-commands" or data in state["seen"]:
            return
        state["seen"].add(data)
        if state["last_real"] is not None:
            bus.publish("EXO_COMMAND", state["last_real"])
            state["sent"] += 1
        state["last_real"] = data

    bus.subscribe("EXO_STATUS", on_status)
    bus.subscribe("EXO_COMMAND", on_command)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    end = time.monotonic() + duration + 60
    started = None
    while not stop["now"] and time.monotonic() < end:
        try:
            bus.handle_timeout(1)
        except OSError:     # interrupted by the SIGTERM
            continue
        if kind != "garbage" or state["template_s"] is None \
                or state["template_c"] is None:
            continue
        now = time.monotonic()
        started = started or now
        due = min(GARBAGE, int((now - started) / 5.0 * GARBAGE))
        while state["sent"] < due:
            i = state["sent"]
            channel = ("EXO_COMMAND", "EXO_STATUS")[i % 2]
            tmpl = state["template_c"] if i % 2 == 0 else state["template_s"]
            bus.publish(channel, _garbage(i // 2, tmpl, rng, channel))
            state["sent"] += 1
    print(json.dumps({"attacker": kind, "sent": state["sent"]}), flush=True)


def _garbage(i: int, tmpl: bytes, rng, channel: str) -> bytes:
    """The i-th malformed message (kinds in turn)."""
    from exo_drake.hardware.lcmtypes import exo_command  # noqa: PLC0415

    kind = i % 6
    if kind == 0:                                   # random bytes
        return rng.bytes(int(rng.integers(0, 200)))
    if kind == 1:                                   # truncated
        return tmpl[:int(rng.integers(1, len(tmpl)))]
    if kind == 2:                                   # wrong fingerprint
        return bytes(8) + tmpl[8:]
    if kind == 3:                                   # oversized
        return tmpl + rng.bytes(60_000)
    if kind == 4 and channel == "EXO_COMMAND":      # NaN / inf torques
        c = exo_command()
        c.utime, c.status_sequence, c.num_joints = 0, 0, 4
        c.motor_torque = [float("nan"), float("inf"), 1.0, -float("inf")]
        c.enable, c.controller_mode, c.fault_bits = True, 1, 0
        return c.encode()
    if kind == 4:                                   # NaN readings
        buf = bytearray(tmpl)
        buf[21:29] = struct.pack(">d", float("nan"))
        return bytes(buf)
    # a well-formed-looking message with a header never sent
    buf = bytearray(tmpl)
    buf[8:16] = struct.pack(">q", int(rng.integers(0, 2 ** 62)))
    return bytes(buf)


# -- the robot side in this process ---------------------------------------------
class _TapBus:
    """The robot's bus, recording the commands it receives."""

    def __init__(self, bus):
        self._bus = bus
        self.commands: list[tuple[float, bytes]] = []

    def __getattr__(self, name):
        return getattr(self._bus, name)

    def Subscribe(self, channel, handler):
        def tap(data):
            self.commands.append((time.perf_counter(), bytes(data)))
            handler(data)
        self._bus.Subscribe(channel, tap)


def _kwargs(fn, **candidates):
    """The keyword arguments ``fn`` takes (new code) of ``candidates``."""
    names = inspect.signature(fn).parameters
    return {k: v for k, v in candidates.items() if k in names}


def robot_run(url: str, duration: float, auth) -> dict:
    """Run the simulated exo's robot side for ``duration`` s; per-tick rows."""
    from exo_drake.hardware.bus import LcmBus  # noqa: PLC0415
    from exo_drake.hardware.robot_loop import (RobotLoop,  # noqa: PLC0415
                                               run_realtime)
    from exo_drake.hardware.sim_robot import make_sim_robot_diagram  # noqa: PLC0415
    try:
        from exo_drake.config.scenario import load_scenario  # noqa: PLC0415
    except ImportError:  # the code before the layout step
        from exo_drake.station.scenario import load_scenario  # noqa: PLC0415

    scenario = load_scenario(None, [f"duration={duration}"])
    robot = make_sim_robot_diagram(scenario, **_kwargs(make_sim_robot_diagram,
                                                       auth=auth))
    bus = _TapBus(LcmBus(url))
    loop = RobotLoop(robot, lcm=bus, **_kwargs(RobotLoop, auth=auth))
    d = robot.diagram
    ctx = loop.robot_context
    gate_ctx = robot.gate.GetMyContextFromRoot(loop.simulator.get_context())
    rows = []

    def on_tick(k: int) -> None:
        gs = robot.gate.gate_state(gate_ctx)
        rows.append(dict(
            k=k, torque=np.asarray(d.GetOutputPort("bridge_motor_torque")
                                   .Eval(ctx)).copy(),
            fault=int(d.GetOutputPort("bridge_fault").Eval(ctx)[0]),
            enabled=bool(d.GetOutputPort("bridge_enabled").Eval(ctx)[0]),
            shut_down=bool(d.GetOutputPort("bridge_shut_down").Eval(ctx)[0]),
            seq=int(gs.status_sequence), received=len(bus.commands)))
    run = run_realtime(loop, duration=duration, command_wait=0.05,
                       on_tick=on_tick)
    return {"rows": rows, "commands": bus.commands, "run": run}


CONTROLLER_NICE: int | None = None   # --controller-nice


def _start(cmd, out: Path, env=None, nice: int | None = None):
    def pre():
        if nice is not None:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
    return subprocess.Popen(cmd, stdout=out.open("w"), stderr=subprocess.STDOUT,
                            env={**os.environ, "PYTHONUNBUFFERED": "1",
                                 **(env or {})}, preexec_fn=pre)


def _stop(p) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()


def _controller(url: str, tmp: Path, key: Path | None):
    out = tmp / "hardware.out"
    cmd = [sys.executable, "-m", CLI, "hardware", "--lcm-url", url,
           "--watchdog", "0.2", "--timing", "--log", str(tmp / "online.npz")]
    if key is not None:
        cmd += ["--key", str(key)]
    hw = _start(cmd, out, nice=CONTROLLER_NICE)
    end = time.monotonic() + 600
    while not out.read_text().strip():
        if hw.poll() is not None:
            raise RuntimeError(out.read_text())
        if time.monotonic() > end:
            raise RuntimeError("controller did not start")
        time.sleep(0.1)
    return hw, out


def _key(tmp: Path):
    auth = _auth_module()
    if auth is None:
        return None, None
    path = tmp / "exo.key"
    auth.generate_key_file(path)
    return path, auth.MessageAuth.from_key_file(path)


def bus_attack(kind: str, duration: float, tmp: Path) -> dict:
    from exo_drake.hardware.lcmtypes import exo_command  # noqa: PLC0415

    url = _url()
    key, auth = _key(tmp)
    hw, hw_out = _controller(url, tmp, key)
    att = None
    if kind != "none":
        att = _start([sys.executable, str(HERE), "--attacker", kind, "--url",
                      url, "--duration", str(duration)], tmp / "attacker.out")
    try:
        r = robot_run(url, duration, auth)
    finally:
        time.sleep(0.3)
        if att is not None:
            att.send_signal(signal.SIGTERM)
            att.wait(timeout=30)
        _stop(hw)
    rows = r["rows"]
    torque = np.array([x["torque"] for x in rows])
    enabled = np.array([x["enabled"] for x in rows])
    fault = np.array([x["fault"] for x in rows])
    idle = [x for x in rows if not x["enabled"]]
    res = {"attack": kind, "ticks": len(rows),
           "ticks_torque_applied": int(enabled.sum()),
           "ticks_without_torque": [(x["k"], x["fault"]) for x in idle][:10],
           "ticks_command_invalid": int(np.count_nonzero(fault & 2)),
           "ticks_shut_down": int(sum(x["shut_down"] for x in rows)),
           "forged_torque_applied": int(np.count_nonzero(
               np.any(np.abs(torque - FORGED_TORQUE) < 1e-9, axis=1))),
           "overtorque_shutdown": bool(np.any(fault & 128))}
    # replayed (older) commands applied: the latched command answers an
    # older status than the newest decodable command received by then
    newest, j, cmds = -1, 0, r["commands"]
    older = 0
    for x in rows:
        while j < x["received"]:
            try:
                c = exo_command.decode(cmds[j][1])
                if c.enable and abs(c.motor_torque[0]) < 90:
                    newest = max(newest, int(c.status_sequence))
            except Exception:
                pass
            j += 1
        if x["enabled"] and 0 <= x["seq"] < newest:
            older += 1
    res["older_command_applied"] = older
    with np.load(tmp / "online.npz") as f:
        pitch = f["backpack_pitch"][:, 0]
        seqs = f["status_sequence"][:, 0]
        forged_ticks = pitch == MARK
    res["controller_ticks"] = int(len(pitch))
    res["controller_ticks_from_forged"] = int(forged_ticks.sum())
    forged_seqs = set(seqs[forged_ticks].astype(int).tolist())
    res["robot_applied_from_forged"] = int(sum(
        1 for x in rows if x["enabled"] and x["seq"] in forged_seqs))
    text = hw_out.read_text()
    res["controller_summary"] = [ln for ln in text.splitlines()
                                 if "statuses received" in ln
                                 or "fault bits" in ln or "commands sent" in ln]
    if att is not None:
        res["attacker"] = (tmp / "attacker.out").read_text().strip()[-200:]
    return res


# -- timing faults: this process is the robot ------------------------------------
def _standing_status():
    from exo_drake.hardware.lcmtypes import exo_status  # noqa: PLC0415

    s = exo_status()
    s.num_joints = 4
    s.joint_position = [0.1, -0.1, 0.1, -0.1]
    s.joint_velocity = [0.0] * 4
    s.joint_torque = [0.0] * 4
    s.backpack_pitch, s.backpack_rate = 0.0, 0.0
    s.grf_left, s.grf_right = [0.0, 400.0], [0.0, 400.0]
    s.has_horizontal_grf, s.enable = True, True
    return s


def timing_fault(kind: str, duration: float, tmp: Path) -> dict:
    from exo_drake.hardware.bus import LcmBus  # noqa: PLC0415
    from exo_drake.hardware.lcmtypes import exo_command  # noqa: PLC0415

    url = _url()
    key, auth = _key(tmp)
    hw, hw_out = _controller(url, tmp, key)
    bus = LcmBus(url)
    got: list[tuple[float, bytes]] = []
    bus.Subscribe("EXO_COMMAND", lambda d: got.append((time.perf_counter(),
                                                       bytes(d))))
    s = _standing_status()
    session = int.from_bytes(os.urandom(8), "big") >> 1
    n = int(duration / PERIOD) * (10 if kind == "rate10x" else 1)
    sent = np.zeros(n)
    t0 = time.perf_counter() + 0.05
    try:
        for k in range(n):
            if kind == "rate10x":
                due = t0 + k * PERIOD / 10
            else:
                due = t0 + (k // 10) * 10 * PERIOD
            # wait for the send time without spinning (the controller needs
            # the CPU): commands are taken as they come, stamped when handled
            while True:
                left = due - time.perf_counter()
                if left <= 0:
                    break
                if left > 0.002:
                    bus.HandleSubscriptions(int(left * 1e3) - 1)
                else:
                    bus.HandleSubscriptions(0)
                    time.sleep(min(left, 0.0002))
            s.sequence, s.utime = k, int(round(k * PERIOD * 1e6))
            if hasattr(s, "session"):
                s.session = session
            data = auth.sign_message(s) if auth is not None else s.encode()
            bus.Publish("EXO_STATUS", data)
            sent[k] = time.perf_counter()
        # drain: until no command named a new status for 1 s (the
        # controller's watchdog keeps sending zero commands; at most 120 s)
        end = time.perf_counter() + 120
        last, newest, seen = time.perf_counter(), -1, 0
        while time.perf_counter() < end and time.perf_counter() - last < 1.0:
            bus.HandleSubscriptions(50)
            for _, data in got[seen:]:
                try:
                    q = int(exo_command.decode(data).status_sequence)
                except Exception:
                    continue
                if q > newest:
                    newest, last = q, time.perf_counter()
            seen = len(got)
    finally:
        _stop(hw)
    lat, answered = [], set()
    for t, data in got:
        try:
            c = exo_command.decode(data)
        except Exception:
            continue
        q = int(c.status_sequence)
        if 0 <= q < n and q not in answered:
            answered.add(q)
            lat.append(t - sent[q])
    lat = np.array(lat) * 1e3
    text = hw_out.read_text()
    return {"attack": kind, "statuses_sent": n, "answered": len(answered),
            "commands": len(got),
            "latency_ms_median": float(np.median(lat)) if lat.size else None,
            "latency_ms_p99": float(np.percentile(lat, 99)) if lat.size else None,
            "latency_ms_max": float(lat.max()) if lat.size else None,
            "p99_le_2_periods": bool(lat.size and np.percentile(lat, 99)
                                     <= 2 * PERIOD * 1e3),
            "controller_summary": [ln for ln in text.splitlines()
                                   if "statuses received" in ln
                                   or "fault bits" in ln
                                   or ln.startswith("timing")]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("attacks", nargs="*", metavar="ATTACK",
                    help=f"any of {', '.join((*ATTACKS, *TIMING))} "
                         "(default: all)")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--attacker", help=argparse.SUPPRESS)
    ap.add_argument("--url", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--controller-nice", type=int, metavar="N",
                    help="run the controller process at niceness N (the "
                         "latency of a loop that sleeps between statuses is "
                         "the scheduler's on a loaded machine; default: this "
                         "script's)")
    args = ap.parse_args(argv)
    global CONTROLLER_NICE
    CONTROLLER_NICE = args.controller_nice
    if args.attacker:
        attacker(args.attacker, args.url, args.duration, args.seed)
        return 0
    bad = [a for a in args.attacks if a not in (*ATTACKS, *TIMING)]
    if bad:
        ap.error(f"unknown attack {bad[0]!r}")
    run_cases(args.attacks or (*ATTACKS, *TIMING),
              lambda kind, tmp: (timing_fault if kind in TIMING else bus_attack)(
                  kind, args.duration, tmp),
              prefix="attack", json_path=args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())

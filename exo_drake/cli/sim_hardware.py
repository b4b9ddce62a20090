"""`exo-drake sim-hardware`: the simulated exo over LCM.

Default: the simulated exo on the wall clock on ``--lcm-url``
(:func:`exo_drake.hardware.robot_loop.run_realtime`), one ``exo_status`` per
control period, the answer latched like the real bridge; ``--status-*`` and
``--clock-drift`` inject timing faults (:class:`~exo_drake.hardware.robot_loop.StatusFaults`).
``--lockstep``: robot and controller in one process over ``memq://``
(:mod:`exo_drake.runs.lockstep`), writing a run folder plus ``exo.lcmlog``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm

from exo_drake.cli.flags import (check_channels, check_positive, check_url,
                                 fail, one_line)
from exo_drake.cli.resolve import resolve, security_of
from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.bus import open_bus
from exo_drake.hardware.ready import (READY_CHANNEL, Heartbeat, ReadyBoard,
                                      ready_message, wait_for, warm_up)
from exo_drake.hardware.robot_loop import RobotLoop, StatusFaults, run_realtime
from exo_drake.hardware.robot_safety import RobotFault
from exo_drake.hardware.sim_robot import make_sim_robot_diagram
from exo_drake.runs.lockstep import run_lockstep
from exo_drake.logs.summary import format_table
from exo_drake.config.params import ParamError
from exo_drake.config.scenario import ScenarioError
from exo_drake.ports import format_fault_counts
from exo_drake.runs.run_folder import RunFolderError, default_out


def run(args: argparse.Namespace) -> int:
    check_url("sim-hardware", args.lcm_url)
    check_channels("sim-hardware", args)
    check_positive("sim-hardware", "--duration", args.duration, upper=3600.0)
    check_positive("sim-hardware", "--timeout", args.timeout, upper=10.0)
    check_positive("sim-hardware", "--command-wait", args.command_wait,
                   upper=1.0)
    if args.wait_controller is not None and not (
            0.0 <= args.wait_controller <= 3600.0):
        raise fail("sim-hardware", f"--wait-controller: must be in [0, 3600] "
                                   f"s, got {args.wait_controller!r}")
    if args.wait_controller is not None and args.lockstep:
        raise fail("sim-hardware", "--wait-controller: for the two-process "
                                   "mode; --lockstep has its controller in "
                                   "the same process")
    for flag, used in (("--realtime", args.realtime), ("--out", args.out),
                       ("--no-lcm-log", args.no_lcm_log),
                       ("--progress", args.progress),
                       ("--overwrite", args.overwrite)):
        if used and not args.lockstep:
            raise fail("sim-hardware", f"{flag} needs --lockstep")
    faults = _faults(args)
    for flag, used in (("--command-wait", args.command_wait is not None),
                       ("status timing faults", faults.any)):
        if used and args.lockstep:
            raise fail("sim-hardware", f"{flag}: for the two-process mode; "
                                       "--lockstep answers in zero time")
    scenario, params = resolve("sim-hardware", args)
    url = scenario.lcm_buses["default"].lcm_url
    if args.lockstep and not url.startswith("memq://"):
        raise fail("sim-hardware", "--lockstep runs both sides in one process "
                                   f"over memq://; --lcm-url {url!r} is not "
                                   "memq://")
    if args.lockstep:
        # both sides in this process: a key held in memory unless one is given
        if args.insecure:
            raise fail("sim-hardware", "--insecure: not with --lockstep (its "
                                       "two sides share a key in memory)")
        auth = (security_of("sim-hardware", args) if args.key
                else MessageAuth.ephemeral())
        return _lockstep(args, scenario, auth)
    faults = _check_faults(faults, params.control_period)
    return _two_process(args, scenario, url, faults,
                        security_of("sim-hardware", args))


def _faults(args):
    return StatusFaults(
        jitter=args.status_jitter, late_probability=args.status_late,
        late_by=args.status_late_by, drop_probability=args.status_drop,
        duplicate_probability=args.status_duplicate,
        clock_drift=args.clock_drift, seed=args.fault_seed)


_FAULT_FLAGS = {"jitter": "--status-jitter",
                "late_probability": "--status-late",
                "late_by": "--status-late-by",
                "drop_probability": "--status-drop",
                "duplicate_probability": "--status-duplicate",
                "clock_drift": "--clock-drift", "seed": "--fault-seed"}


def _check_faults(faults, period: float):
    """The faults, or SystemExit naming the flag of the bad field."""
    try:
        return faults.check(period)
    except ParamError as e:
        field, rest = str(e).split(":", 1)
        raise fail("sim-hardware", f"{_FAULT_FLAGS.get(field, field)}:{rest}")


def _lockstep(args, scenario, auth) -> int:
    out = Path(args.out) if args.out else default_out(
        f"lcm-{scenario.controller_name}-{scenario.controller.mode}")
    try:
        r = run_lockstep(scenario, out_dir=out, realtime=args.realtime,
                         record_lcm=not args.no_lcm_log,
                         status_channel=args.status_channel,
                         command_channel=args.command_channel,
                         robot_timeout=args.timeout,
                         robot_limits=not args.no_robot_limits,
                         progress=args.progress, overwrite=args.overwrite,
                         auth=auth)
    except (RunFolderError, ParamError, ScenarioError) as e:
        raise fail("sim-hardware", one_line(e))
    print(format_table(r.metrics))
    lcm = r.metrics["lcm"]
    print(f"over LCM (lockstep, memq://): robot-side fault ticks "
          f"{lcm['robot_fault_ticks']}, controller status-fault ticks "
          f"{lcm['status_fault_ticks']}"
          + (f", {lcm['lcm_events']} messages in {r.lcm_log}"
             if r.lcm_log else ""))
    for side, counts in (("robot-side", lcm["robot_faults"]),
                         ("status", lcm["status_faults"])):
        if counts:
            print(f"  {side} faults (ticks): {format_fault_counts(counts)}")
    if args.timing:
        print("timing: " + r.timing.summary())
    if r.interrupted:
        print("interrupted: the log so far was written")
    print(f"run folder: {out}")
    return 130 if r.interrupted else 0


def _robot_tick_once(scenario, args) -> None:
    """One tick of a throwaway copy of the simulated exo over a private
    ``memq://`` bus: its compiled kernels loaded and the first tick's
    one-off costs paid before the first status (hardware/ready.py)."""
    copy = make_sim_robot_diagram(scenario, auth=MessageAuth.insecure(),
                                  timeout=args.timeout,
                                  robot_limits=not args.no_robot_limits)
    loop = RobotLoop(copy, lcm=DrakeLcm("memq://"),
                     status_channel=args.status_channel,
                     command_channel=args.command_channel)
    loop.publish_status(0.0)
    loop.advance_to_latch()
    loop.latch_newest()
    loop.advance_to_next()


def _check_peer(heard, args, period: float) -> None:
    """A controller on other channels or at another period is not this
    robot's: a one-line error naming what differs."""
    for what, mine, theirs in (
            ("status channel", args.status_channel, heard.status_channel),
            ("command channel", args.command_channel, heard.command_channel),
            ("control period [us]", int(round(period * 1e6)), heard.period_us)):
        if mine != theirs:
            raise fail("sim-hardware", f"the ready controller's {what} is "
                                       f"{theirs!r}, this robot's {mine!r}")


def _two_process(args, scenario, url: str, faults, auth) -> int:
    lcm = open_bus(url)
    try:
        robot = make_sim_robot_diagram(scenario, auth=auth,
                                       timeout=args.timeout,
                                       robot_limits=not args.no_robot_limits)
        loop = RobotLoop(robot, lcm=lcm, status_channel=args.status_channel,
                         command_channel=args.command_channel, faults=faults)
    except (ParamError, ScenarioError) as e:
        raise fail("sim-hardware", str(e))
    d, ctx = robot.diagram, loop.robot_context
    fault_port = d.GetOutputPort("bridge_fault")
    torque_port = d.GetOutputPort("bridge_motor_torque")
    enabled_port = d.GetOutputPort("bridge_enabled")
    counts = {f: 0 for f in RobotFault if f}
    stats = {"ticks": 0, "enabled": 0, "max_torque": 0.0}

    def on_tick(k: int) -> None:
        bits = int(fault_port.Eval(ctx)[0])
        stats["ticks"] += 1
        stats["enabled"] += int(bool(enabled_port.Eval(ctx)[0]))
        stats["max_torque"] = max(stats["max_torque"],
                                  float(np.max(np.abs(torque_port.Eval(ctx)))))
        for f in counts:
            if bits & f:
                counts[f] += 1

    first = warm_up(lambda: _robot_tick_once(scenario, args))
    board = ReadyBoard(lcm)
    announce = Heartbeat(lcm, ready_message(
        "robot", period=robot.params.control_period,
        status_channel=args.status_channel,
        command_channel=args.command_channel), active=lambda: True)
    print(f"exo-drake sim-hardware: ready (a first tick took "
          f"{first * 1e3:.0f} ms on a copy), published on {READY_CHANNEL}",
          flush=True)
    if args.wait_controller is None or args.wait_controller > 0:
        heard = wait_for(
            lcm, board, "controller", timeout=args.wait_controller,
            idle=announce.beat,
            waiting_text=f"exo-drake sim-hardware: waiting for the controller "
                         f"(exo-drake hardware) on {url}"
                         + ("" if args.wait_controller is None else
                            f", at most {args.wait_controller:g} s"))
        if heard is None:
            print(f"exo-drake sim-hardware: WARNING: no controller ready "
                  f"after {args.wait_controller:g} s; streaming statuses "
                  "anyway", flush=True)
        else:
            _check_peer(heard, args, robot.params.control_period)
            print("exo-drake sim-hardware: the controller is ready",
                  flush=True)
    print(f"exo-drake sim-hardware: simulated exo on {url} (status "
          f"{args.status_channel}, command {args.command_channel}), "
          f"{scenario.duration:g} s on the wall clock"
          + (f", faults {faults}" if faults.any else "")
          + f"; commands {auth.describe()}", flush=True)
    r = run_realtime(loop, duration=scenario.duration,
                     command_wait=args.command_wait, on_tick=on_tick)
    faults_seen = ", ".join(f"{f.name} {c}" for f, c in counts.items()
                            if c) or "none"
    print(f"{stats['ticks']} ticks: {r.statuses_sent} status messages sent, "
          f"{r.statuses_dropped} dropped; answer latched in its tick "
          f"{r.commands_on_time}, later {r.commands_late}; torque applied in "
          f"{stats['enabled']} ticks, max |applied torque| "
          f"{stats['max_torque']:.1f} Nm")
    print(f"robot-side fault ticks: {faults_seen}")
    gs = robot.gate.gate_state(robot.gate.GetMyContextFromRoot(
        loop.simulator.get_context()))
    rejected = ", ".join(f"{k} {v}" for k, v in gs.rejected.items()) or "none"
    print(f"commands: {gs.num_accepted} accepted, {gs.num_rejected} "
          f"rejected ({rejected}); {auth.describe()}")
    if args.timing:
        print("timing (lateness = status sent - schedule): "
              + r.timing.summary())
    if r.interrupted:
        print("interrupted")
        return 130
    return 0

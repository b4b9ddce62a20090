"""`exo-drake sim-hardware`: the simulated exo over LCM.

Two modes:

* default (two processes): the simulated exo
  (:func:`exo_drake.hardware.sim_robot.make_sim_robot_diagram`) paced to
  real time on ``--lcm-url``, publishing ``exo_status`` and applying
  ``exo_command`` like the real bridge; run `exo-drake hardware` with the
  same URL in another process.
* ``--lockstep``: the simulated exo and the hardware controller in ONE
  process over ``memq://`` (:mod:`exo_drake.hardware.lockstep`), writing the
  run folder of `exo-drake simulate` (scenario.yaml, log.npz, metrics.json)
  plus ``exo.lcmlog`` (both channels, for `exo-drake replay`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from exo_drake.commands._hardware_common import (add_lcm_arguments,
                                                 add_scenario_arguments,
                                                 check_channels,
                                                 check_positive, check_url,
                                                 fail, resolve)

HELP = ("simulate the exo over LCM (real time, for `exo-drake hardware`), or "
        "with --lockstep run both sides in one process")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_lcm_arguments(p)
    add_scenario_arguments(p, duration_help="simulated seconds (scenario "
                                            "default 10)")
    p.add_argument("--lockstep", action="store_true",
                   help="run the simulated exo and the hardware controller "
                        "in one process over memq://, tick by tick")
    p.add_argument("--realtime", action="store_true",
                   help="--lockstep: pace the loop to the wall clock")
    p.add_argument("--out", metavar="DIR",
                   help="--lockstep run folder (default: runs/<date>-lcm-"
                        "<controller>-<mode>)")
    p.add_argument("--no-lcm-log", action="store_true",
                   help="--lockstep: do not write exo.lcmlog")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="robot-side command watchdog (default 3 control "
                        "periods)")
    p.add_argument("--timing", action="store_true",
                   help="print the loop timing (wall time per tick, "
                        "lateness, overruns)")
    p.add_argument("--progress", action="store_true",
                   help="--lockstep: show a progress bar")


def run(args: argparse.Namespace) -> int:
    url = check_url("sim-hardware", args.lcm_url)
    check_channels("sim-hardware", args)
    check_positive("sim-hardware", "--duration", args.duration, upper=3600.0)
    check_positive("sim-hardware", "--timeout", args.timeout, upper=10.0)
    if args.lockstep and not url.startswith("memq://"):
        raise fail("sim-hardware", "--lockstep runs both sides in one process "
                                   f"over memq://; --lcm-url {url!r} is not "
                                   "memq://")
    for flag, used in (("--realtime", args.realtime), ("--out", args.out),
                       ("--no-lcm-log", args.no_lcm_log),
                       ("--progress", args.progress)):
        if used and not args.lockstep:
            raise fail("sim-hardware", f"{flag} needs --lockstep")
    scenario, _ = resolve("sim-hardware", args)
    if args.lockstep:
        return _lockstep(args, scenario)
    return _two_process(args, scenario, url)


def _lockstep(args, scenario) -> int:
    from exo_drake.commands.simulate import format_table
    from exo_drake.hardware.lockstep import run_lockstep

    out = Path(args.out) if args.out else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S")
        + f"-lcm-{scenario.controller}-{scenario.mode}")
    r = run_lockstep(scenario, out_dir=out, realtime=args.realtime,
                     record_lcm=not args.no_lcm_log,
                     status_channel=args.status_channel,
                     command_channel=args.command_channel,
                     progress=args.progress)
    print(format_table(r.metrics))
    lcm = r.metrics["lcm"]
    print(f"over LCM (lockstep, memq://): robot-side fault ticks "
          f"{lcm['robot_fault_ticks']}, controller status-fault ticks "
          f"{lcm['status_fault_ticks']}"
          + (f", {lcm['lcm_events']} messages in {r.lcm_log}"
             if r.lcm_log else ""))
    if args.timing:
        print("timing: " + r.timing.summary())
    if r.interrupted:
        print("interrupted: the log so far was written")
    print(f"run folder: {out}")
    return 130 if r.interrupted else 0


def _two_process(args, scenario, url: str) -> int:
    import numpy as np
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator

    from exo_drake.hardware.lockstep import run_realtime
    from exo_drake.hardware.robot_safety import RobotFault
    from exo_drake.hardware.sim_robot import make_sim_robot_diagram
    from exo_drake.params import ParamError

    lcm = DrakeLcm(url)
    try:
        robot = make_sim_robot_diagram(
            scenario, lcm=lcm, status_channel=args.status_channel,
            command_channel=args.command_channel, timeout=args.timeout)
    except ParamError as e:
        raise fail("sim-hardware", str(e))
    sim = Simulator(robot.diagram)
    ctx = sim.get_mutable_context()
    robot.set_initial_state(ctx, 0.0)
    d = robot.diagram
    fault_port = d.GetOutputPort("bridge_fault")
    torque_port = d.GetOutputPort("bridge_motor_torque")
    counts = {f: 0 for f in RobotFault if f}
    stats = {"ticks": 0, "enabled": 0, "max_torque": 0.0}

    def on_tick(k: int) -> None:
        bits = int(fault_port.Eval(ctx)[0])
        stats["ticks"] += 1
        stats["enabled"] += int(bool(
            robot.diagram.GetOutputPort("bridge_enabled").Eval(ctx)[0]))
        stats["max_torque"] = max(stats["max_torque"],
                                  float(np.max(np.abs(torque_port.Eval(ctx)))))
        for f in counts:
            if bits & f:
                counts[f] += 1

    h = robot.params.control_period
    print(f"exo-drake sim-hardware: simulated exo on {url} (status "
          f"{args.status_channel}, command {args.command_channel}), "
          f"{scenario.duration:g} s in real time", flush=True)
    try:
        timing = run_realtime(sim, period=h, duration=scenario.duration,
                              offset=0.0, on_tick=on_tick)
    except KeyboardInterrupt:
        print("interrupted")
        return 130
    faults = ", ".join(f"{f.name} {c}" for f, c in counts.items() if c) or "none"
    print(f"{stats['ticks']} statuses sent, torque applied in "
          f"{stats['enabled']} ticks, max |applied torque| "
          f"{stats['max_torque']:.1f} Nm")
    print(f"robot-side fault ticks: {faults}")
    if args.timing:
        print("timing: " + timing.summary())
    return 0

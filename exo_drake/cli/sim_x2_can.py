"""`exo-drake sim-x2-can`: the simulated station behind a simulated X2 CAN
network (:mod:`exo_drake.hardware.x2.sim_x2`), for `exo-drake x2-bridge`."""

from __future__ import annotations

import argparse

import numpy as np

from exo_drake.cli.flags import check_positive, fail, one_line
from exo_drake.cli.resolve import resolve, x2_config
from exo_drake.hardware.x2.canbus import open_can_bus
from exo_drake.hardware.x2.sim_x2 import FaultSpec, SimX2Robot
from exo_drake.config.params import ParamError
from exo_drake.config.scenario import ScenarioError


def run(args: argparse.Namespace) -> int:
    cmd = "sim-x2-can"
    check_positive(cmd, "--duration", args.duration, upper=3600.0)
    check_positive(cmd, "--idle-timeout", args.idle_timeout, upper=3600.0)
    scenario, _ = resolve(cmd, args)
    try:
        config = x2_config(args)
        faults = [FaultSpec.parse(f, config) for f in args.fault]
        if config.bus.interface == "socketcan":
            raise ParamError("--can: the simulated network runs on "
                             "udp_multicast or virtual, not on a real bus")
        bus = open_can_bus(config.bus)
        robot = SimX2Robot(scenario, config, bus=bus)
    except (ParamError, ScenarioError) as e:
        raise fail(cmd, one_line(str(e)))
    try:
        r = robot.run(duration=scenario.duration, faults=faults,
                      idle_timeout=args.idle_timeout,
                      on_ready=lambda: print(
                          f"exo-drake {cmd}: nodes up on {config.bus.interface} "
                          f"{config.bus.channel}:{config.bus.port}", flush=True))
    except KeyboardInterrupt:
        robot.close()
        return 130
    robot.close()
    if args.log:
        np.savez(args.log, **r.log)
    print(f"{r.ticks} ticks; {r.late_torques} with torques not all in time, "
          f"{r.overruns} SYNCs during a tick; max |applied torque| "
          f"{np.abs(r.log['applied_torque']).max(initial=0.0):.1f} Nm")
    return 0

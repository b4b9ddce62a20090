"""`exo-drake x2-bridge`: the X2's CANopen bus <-> exo_status / exo_command,
with the robot side's gate, enable ramp and network watch
(:mod:`exo_drake.hardware.x2.bridge`)."""

from __future__ import annotations

import argparse

import numpy as np

from exo_drake.cli.flags import (check_channel, check_channels,
                                 check_positive, check_url, fail, one_line)
from exo_drake.cli.resolve import security_of, x2_config
from exo_drake.hardware.bus import open_bus
from exo_drake.hardware.x2.bridge import X2Bridge
from exo_drake.hardware.x2.master import StartupError
from exo_drake.config.params import ParamError, load_params
from exo_drake.ports import DEFAULT_LCM_URL


def run(args: argparse.Namespace) -> int:
    cmd = "x2-bridge"
    check_url(cmd, args.lcm_url)
    check_channels(cmd, args)
    check_positive(cmd, "--duration", args.duration, upper=1e6)
    check_positive(cmd, "--paced-timeout", args.paced_timeout, upper=600.0)
    check_positive(cmd, "--command-wait", args.command_wait, upper=10.0)
    check_positive(cmd, "--timeout", args.timeout, upper=10.0)
    check_channel(cmd, "--robot-channel", args.robot_channel)
    if args.robot_channel in (args.status_channel, args.command_channel):
        raise fail(cmd, "--robot-channel must differ from the status and "
                        "command channels")
    try:
        config = x2_config(args)
        params = load_params(args.params)
        auth = security_of(cmd, args)   # after the config's own errors
        lcm = open_bus(args.lcm_url or DEFAULT_LCM_URL)
        bridge = X2Bridge(config, params, lcm=lcm, auth=auth,
                          status_channel=args.status_channel,
                          command_channel=args.command_channel,
                          robot_channel=args.robot_channel, paced=args.paced,
                          paced_timeout=args.paced_timeout,
                          command_wait=args.command_wait,
                          zero_gauges=args.zero_gauges, timeout=args.timeout,
                          robot_limits=not args.no_robot_limits)
    except ParamError as e:
        raise fail(cmd, one_line(str(e)))
    print(f"exo-drake {cmd}: {config.bus.interface} {config.bus.channel}, "
          f"{'paced' if args.paced else 'real time'}, period "
          f"{params.control_period:g} s; commands {auth.describe()}",
          flush=True)
    try:
        st = bridge.run(duration=args.duration)
    except StartupError as e:
        raise fail(cmd, one_line(str(e)))
    z = getattr(bridge, "zero_report", None)
    if z is not None:
        print("zeroing: gauge offsets " + ", ".join(f"{x:.1f}" for x in z[0])
              + "; ground sensors " + ", ".join(f"{x:.1f}" for x in z[1])
              + (f"; identical readings on channels {z[2]} (sensor working?)"
                 if z[2] else ""))
    print(f"{st.cycles} SYNC cycles, {st.statuses} statuses, {st.answered} "
          f"answered in time")
    gs = bridge.gate.gate_state(bridge.gate.GetMyContextFromRoot(bridge.ctx))
    rejected = ", ".join(f"{k} {v}" for k, v in gs.rejected.items()) or "none"
    print(f"commands: {gs.num_accepted} accepted, {gs.num_rejected} rejected "
          f"({rejected}); {auth.describe()}")
    if st.fault_cycles:
        print("bridge fault cycles: " + ", ".join(
            f"{k} {v}" for k, v in st.fault_cycles.items()))
    for text in st.faults_named[:20]:
        print(f"  fault: {text}")
    if args.timing and st.latency:
        lat = np.asarray(st.latency) * 1e3
        cpu = np.asarray(st.cpu) * 1e3
        print(f"timing: SYNC -> torque written median {np.median(lat):.2f} ms, "
              f"p99 {np.percentile(lat, 99):.2f} ms, max {lat.max():.2f} ms; "
              f"CPU per SYNC median {np.median(cpu):.2f} ms, p99 "
              f"{np.percentile(cpu, 99):.2f} ms")
    return 130 if st.interrupted else 0

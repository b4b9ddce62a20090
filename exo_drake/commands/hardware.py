"""`exo-drake hardware`: the controller Diagram against the exo over LCM.

Runs :func:`exo_drake.hardware.interface.make_hardware_diagram` around the
controller (WECC by default, as ONE fused LeafSystem for speed; identical
outputs) paced to real time (``Simulator.set_target_realtime_rate(1.0)``),
one control tick at a time, until ``--duration`` or Ctrl-C. The subject
(link lengths) and the controller come from the scenario flags, as for
`exo-drake simulate`. On the default ``memq://null`` there is no robot: the
controller starts, reports STATUS_STALE and commands zero torque.
"""

from __future__ import annotations

import argparse

from exo_drake.commands._hardware_common import (add_lcm_arguments,
                                                 add_scenario_arguments,
                                                 check_channels,
                                                 check_positive, check_url,
                                                 fail, resolve)

HELP = "run the controller Diagram against the exo over LCM, in real time"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_lcm_arguments(p)
    add_scenario_arguments(p, duration_help="stop after S seconds (default: "
                                            "run until Ctrl-C)")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="status watchdog (default 3 control periods)")
    p.add_argument("--multi-system", action="store_true",
                   help="WECC as the multi-system Diagram instead of the "
                        "fused one-LeafSystem form")
    p.add_argument("--timing", action="store_true",
                   help="print the real-time loop timing (lateness, jitter)")


def build(args, scenario, params, lcm):
    """The hardware Diagram for the parsed flags."""
    from exo_drake.controllers import make_wecc_controller
    from exo_drake.hardware.interface import make_hardware_diagram
    from exo_drake.hardware.lockstep import (controller_mode_of,
                                             make_observer,
                                             scenario_controller)

    horizontal = scenario.sensors.grf_mode == "force_plate"
    if scenario.controller in ("wecc", "none") and not args.multi_system:
        ctrl = make_wecc_controller(params, mode=scenario.mode,
                                    use_horizontal_grf=horizontal, fused=True)
        if scenario.controller == "none" or scenario.drive == "no-drive":
            ctrl = make_observer(ctrl)
    else:
        ctrl = scenario_controller(scenario, params)
    return make_hardware_diagram(
        params, controller=ctrl, lcm=lcm, status_channel=args.status_channel,
        command_channel=args.command_channel, timeout=args.timeout,
        controller_mode=controller_mode_of(scenario.mode))


def run(args: argparse.Namespace) -> int:
    url = check_url("hardware", args.lcm_url)
    check_channels("hardware", args)
    check_positive("hardware", "--duration", args.duration, upper=1e6)
    check_positive("hardware", "--timeout", args.timeout, upper=10.0)
    scenario, params = resolve("hardware", args)
    import numpy as np
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator

    from exo_drake.hardware.interface import PUBLISH_OFFSET_FRACTION
    from exo_drake.hardware.lockstep import run_realtime
    from exo_drake.params import ParamError
    from exo_drake.ports import Fault

    lcm = DrakeLcm(url)
    try:
        diagram = build(args, scenario, params, lcm)
    except ParamError as e:
        raise fail("hardware", str(e))
    sim = Simulator(diagram)
    ctx = sim.get_context()
    port = diagram.GetOutputPort("lcm_command")
    counts = {f: 0 for f in Fault if f}
    stats = {"ticks": 0, "enabled": 0, "max_torque": 0.0}

    def on_tick(k: int) -> None:
        m = port.Eval(ctx)
        stats["ticks"] += 1
        stats["enabled"] += int(m.enable)
        stats["max_torque"] = max(stats["max_torque"],
                                  float(np.max(np.abs(m.motor_torque))))
        for f in counts:
            if m.fault_bits & f:
                counts[f] += 1

    h = params.control_period
    print(f"exo-drake hardware: {scenario.controller}/{scenario.mode} on "
          f"{url} (status {args.status_channel}, command "
          f"{args.command_channel}), {1 / h:.0f} Hz, "
          + (f"{args.duration:g} s" if args.duration else "until Ctrl-C"),
          flush=True)
    timing = run_realtime(sim, period=h, duration=args.duration,
                          offset=PUBLISH_OFFSET_FRACTION * h, on_tick=on_tick)
    n = stats["ticks"]
    faults = ", ".join(f"{f.name} {c}" for f, c in counts.items() if c) or "none"
    print(f"{n} commands sent, {stats['enabled']} with torque enabled, "
          f"max |torque| {stats['max_torque']:.1f} Nm")
    print(f"fault ticks: {faults}")
    if args.timing:
        print("timing: " + timing.summary())
    return 0

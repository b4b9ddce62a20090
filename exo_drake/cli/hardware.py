"""`exo-drake hardware`: the controller Diagram against the exo over LCM.

:func:`exo_drake.hardware.interface.make_hardware_diagram` around the
scenario's controller in the LCM-driven loop
(:class:`exo_drake.hardware.driven_loop.ControllerLoop`): every status is
answered at once by one command, then the tick's ``exo_diagnostics``. Runs
for ``--duration`` s of wall time or until Ctrl-C / SIGTERM; announces
``ready`` after 20 warm-up ticks (hardware/ready.py). On ``memq://null``
there is no robot: it starts, waits and stops.
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.lcm import DrakeLcm

from exo_drake.cli.flags import (check_channel, check_channels,
                                 check_positive, check_url, fail)
from exo_drake.cli.resolve import resolve, security_of
from exo_drake.control.factory import ControllerConfigError
from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.bus import open_bus
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.lcmtypes import exo_status
from exo_drake.hardware.ready import (READY_CHANNEL, Heartbeat, ReadyBoard,
                                      ready_message, warm_up)
from exo_drake.hardware.interface import make_hardware_diagram
from exo_drake.hardware.loop_stats import AnswerStats, TickTiming
from exo_drake.runs.lockstep import (controller_mode_of, make_controller_side,
                                     scenario_controller)
from exo_drake.config.params import ParamError
from exo_drake.ports import Fault, format_fault_counts
from exo_drake.runs.run_folder import RunFolderError, save_npz
from exo_drake.runs.simulation import SigtermAsInterrupt


def _controller(args, scenario, params):
    return (scenario_controller(scenario, params),
            controller_mode_of(scenario.controller.mode))


def build(args, scenario, params):
    """The hardware Diagram for the parsed flags."""
    ctrl, mode = _controller(args, scenario, params)
    return make_hardware_diagram(params, controller=ctrl, timeout=args.timeout,
                                 controller_mode=mode)


def build_side(args, scenario, params):
    """``--log``: the same Diagram plus a sampler of its signals
    (:class:`~exo_drake.runs.lockstep.ControllerSide`)."""
    ctrl, mode = _controller(args, scenario, params)
    return make_controller_side(params, controller=ctrl, timeout=args.timeout,
                                controller_mode=mode)


WARM_UP_TICKS = 20


def warm_up_status(k: int, period: float) -> exo_status:
    """Status k of a person standing still in the exo on both feet (knees
    slightly bent, 350 N on each foot, the dead-man pressed): a plausible
    stream for the warm-up."""
    m = exo_status()
    m.utime, m.sequence, m.num_joints = int(round(k * period * 1e6)), k, 4
    m.joint_position = [0.1, -0.2, 0.1, -0.2]
    m.joint_velocity = [0.01, -0.01, 0.01, -0.01]
    m.joint_torque = [0.0] * 4
    m.backpack_pitch, m.backpack_rate = 0.0, 0.0
    m.grf_left, m.grf_right = [0.0, 350.0], [0.0, 350.0]
    m.has_horizontal_grf, m.enable = True, True
    return m


def tick_once(diagram, params) -> None:
    """``WARM_UP_TICKS`` ticks of ``diagram`` (a hardware Diagram) in its
    own loop on a private ``memq://`` bus, fed :func:`warm_up_status`:
    loads the compiled kernels and pays the first ticks' one-off costs
    (hardware/ready.py). A copy, so the running Diagram's state (the QP's
    warm start) is untouched."""
    loop = ControllerLoop(diagram, params, lcm=DrakeLcm("memq://"),
                          auth=MessageAuth.insecure())   # a private bus
    for k in range(WARM_UP_TICKS):
        loop.handle_status(warm_up_status(k, params.control_period).encode(),
                           k * params.control_period)


def write_tick_log(path: str, rows: list[dict], period: float, *,
                   authenticated: bool) -> None:
    """The sampled signals of every answered tick, stacked, with ``t`` (s,
    the tick number times the control period), ``tick`` and
    ``authenticated`` (0: the controller ran --insecure)."""
    stack = {name: np.array([r[name] for r in rows]) for name in
             (rows[0] if rows else {})}
    ticks = np.array([r["_tick"] for r in rows], dtype=np.int64)
    stack.pop("_tick", None)
    save_npz(path, dict(t=ticks * period, tick=ticks,
                        authenticated=np.array(bool(authenticated)), **stack))


def run(args: argparse.Namespace) -> int:
    check_url("hardware", args.lcm_url)
    check_channels("hardware", args)
    diagnostics = None if args.no_diagnostics else args.diagnostics_channel
    if diagnostics is not None:
        check_channel("hardware", "--diagnostics-channel", diagnostics)
        if diagnostics in (args.status_channel, args.command_channel):
            raise fail("hardware", "--diagnostics-channel must differ from "
                                   "the status and command channels")
    check_positive("hardware", "--duration", args.duration, upper=1e6)
    check_positive("hardware", "--timeout", args.timeout, upper=10.0)
    check_positive("hardware", "--watchdog", args.watchdog, upper=10.0)
    auth = security_of("hardware", args)
    scenario, params = resolve("hardware", args)
    url = scenario.lcm_buses["default"].lcm_url

    counts = {f.name: 0 for f in Fault if f}
    stats = {"commands": 0, "enabled": 0, "max_torque": 0.0}

    def on_command(m) -> None:
        stats["commands"] += 1
        stats["enabled"] += int(m.enable)
        stats["max_torque"] = max(stats["max_torque"],
                                  max(abs(x) for x in m.motor_torque))
        for f in Fault:
            if f and m.fault_bits & f:
                counts[f.name] += 1

    lcm = open_bus(url)
    rows: list[dict] = []
    try:
        side = build_side(args, scenario, params) if args.log else None
        diagram = side.diagram if side else build(args, scenario, params)

        def on_tick(k: int, context) -> None:
            rows.append({**side.read_tick(context), "_tick": k})
        loop = ControllerLoop(
            diagram, params, lcm=lcm, auth=auth,
            status_channel=args.status_channel,
            command_channel=args.command_channel, timeout=args.timeout,
            watchdog=args.watchdog, on_command=on_command,
            record=args.timing, on_tick=on_tick if side else None,
            diagnostics_channel=diagnostics)
    except (ParamError, ControllerConfigError) as e:
        raise fail("hardware", str(e))
    h = params.control_period
    first = warm_up(lambda: tick_once(build(args, scenario, params), params))
    board = ReadyBoard(lcm)
    heartbeat = Heartbeat(lcm, ready_message(
        "controller", period=h, status_channel=args.status_channel,
        command_channel=args.command_channel),
        active=lambda: loop.tick is None)
    said = []

    def idle() -> None:
        heartbeat.beat()
        if "robot" in board.heard and not said:
            said.append(True)
            print("exo-drake hardware: the robot side is ready", flush=True)
    print(f"exo-drake hardware: ready ({WARM_UP_TICKS} warm-up ticks took "
          f"{first * 1e3:.0f} ms on a copy), published on {READY_CHANNEL}",
          flush=True)
    print(f"exo-drake hardware: {scenario.controller_name}/"
          f"{scenario.controller.mode} on "
          f"{url} (status {args.status_channel}, command "
          f"{args.command_channel}"
          + (f", diagnostics {diagnostics}" if diagnostics else "")
          + f"), driven by the statuses ({1 / h:.0f} Hz "
          f"ticks), " + (f"{args.duration:g} s" if args.duration
                         else "until Ctrl-C")
          + f"; statuses {auth.describe()}", flush=True)
    with SigtermAsInterrupt():  # SIGTERM ends the loop like Ctrl-C
        if loop.run(args.duration, idle=idle):
            print("interrupted")
    if side is not None:
        try:
            write_tick_log(args.log, rows, params.control_period,
                           authenticated=auth.secure)
        except RunFolderError as e:
            raise fail("hardware", f"--log: {e}")
        print(f"{len(rows)} ticks of controller signals written to {args.log}")
    faults = format_fault_counts(counts)
    print(f"{loop.num_received} statuses received, {loop.num_answered} "
          f"answered, {loop.num_skipped} skipped (older than the newest "
          f"waiting), {loop.num_ignored} ignored (not authentic, "
          f"undecodable, another robot session, duplicate or overtaken); "
          f"{loop.num_watchdog} watchdog zero commands")
    rejected = ", ".join(f"{k} {v}" for k, v in loop.link.rejected.items())
    print(f"statuses rejected by the link: {rejected or 'none'}; "
          f"{auth.describe()}")
    print(f"{stats['commands']} commands sent, {stats['enabled']} with torque "
          f"enabled, max |torque| {stats['max_torque']:.1f} Nm")
    print(f"fault bits in commands: {faults}")
    if args.timing:
        answers = AnswerStats.from_events(
            loop.events, period=h, status_channel=args.status_channel,
            command_channel=args.command_channel)
        print("timing: " + answers.summary())
        print("timing: compute per answered status: "
              + TickTiming.from_samples(loop.compute_s, [], h).summary())
    return 0

"""Flags and checks the subcommands share (not a subcommand: cli/main.py
lists its subcommands explicitly)."""

from __future__ import annotations

import argparse
import dataclasses as dc
import math
import re
import shlex
import sys
from typing import Sequence

from exo_drake.hardware.auth import AuthError, MessageAuth
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.x2.config import (DEFAULT_X2_FILE, INTERFACES,
                                          X2Config, check_x2_config,
                                          load_x2_config)
from exo_drake.runs.lockstep import subject_params
from exo_drake.config.params import ParamError
from exo_drake.runs.simulation import load_scenario_checked
from exo_drake.config.scenario import (DEFAULT_LCM_URL, DEFAULT_SCENARIO_FILE,
                                       LCM_URL, ScenarioError)

_CHANNEL = re.compile(r"^[A-Za-z0-9_.\-]{1,100}$")


def progress_wanted(args) -> bool:
    """Whether a command shows its progress bar: ``--progress`` forces it,
    ``--quiet`` turns it off, else on only when both stdout and stderr are
    terminals (not in a pipe, a file or a test's captured output)."""
    if getattr(args, "progress", False):
        return True
    if getattr(args, "quiet", False):
        return False
    return sys.stdout.isatty() and sys.stderr.isatty()


def command_text(command: str, flags: Sequence[tuple[str, object]]) -> str:
    """``exo-drake COMMAND FLAG VALUE ...`` shell-quoted, as a report records
    the command that made it: ``flags`` are (flag, value) pairs in order; a
    list or tuple repeats the flag per value, None leaves it out, a float is
    written ``%g``."""
    argv = [command]
    for flag, value in flags:
        for v in value if isinstance(value, (list, tuple)) else (value,):
            if v is not None:
                argv += [flag, f"{v:g}" if isinstance(v, float) else str(v)]
    return "exo-drake " + " ".join(shlex.quote(a) for a in argv)


def add_progress_flags(p: argparse.ArgumentParser) -> None:
    """``--progress`` / ``--quiet`` (:func:`progress_wanted`)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true",
                   help="show the progress bar even when the output is not "
                        "a terminal")
    g.add_argument("-q", "--quiet", "--no-progress", dest="quiet",
                   action="store_true",
                   help="no progress bar (default: a bar on stderr when "
                        "stdout and stderr are terminals)")


def add_controller_flags(p: argparse.ArgumentParser) -> None:
    """``--controller``, ``--mode`` and ``--controller-form``: scenario
    overrides (``controller=``, ``mode=`` and ``controller.form=``, the
    shorthands of exo_drake.config.scenario), the same on every command."""
    p.add_argument("--controller", choices=("wecc", "simplified", "none"),
                   help="wecc: whole-exoskeleton closed-loop compensation "
                        "(the paper's); simplified: the double-pendulum "
                        "baseline; none: zero motor torque (scenario "
                        "default: wecc)")
    p.add_argument("--mode", choices=("transparent", "haptic"),
                   help="transparent: interaction torque target zero; "
                        "haptic: render the springs and dampers of Table V "
                        "(scenario default: transparent)")
    p.add_argument("--controller-form", choices=("fused", "diagram"),
                   help="the controller (WECC or simplified) as one fused "
                        "LeafSystem (default, what runs) or as the "
                        "multi-system Diagram, one LeafSystem per block "
                        "(same outputs, slower) (controller.form)")


def one_line(message: str) -> str:
    """An error message as one line (its first line: multi-line messages
    from YAML parsers repeat the source text below it)."""
    lines = [ln.strip() for ln in str(message).splitlines() if ln.strip()]
    return lines[0] if lines else ""


def resolve_scenario(args: argparse.Namespace):
    """The scenario of the flags (each flag an override after the
    ``--set`` ones: ``--controller``, ``--mode``, ``--controller-form``,
    ``--no-drive``, ``--duration``, ``--lcm-url``); ``ScenarioError`` (one
    line, naming the file or override and the field) if it cannot be
    loaded."""
    overrides = list(args.overrides)
    if args.controller:
        overrides.append(f"controller={args.controller}")
    if args.mode:
        overrides.append(f"mode={args.mode}")
    if getattr(args, "controller_form", None):
        overrides.append(f"controller.form={args.controller_form}")
    if getattr(args, "lcm_url", None):
        overrides.append(f"lcm_url={args.lcm_url}")
    if args.no_drive:
        overrides.append("drive=no-drive")
    if args.duration is not None:
        overrides.append(f"duration={args.duration!r}")
    return load_scenario_checked(args.scenario or DEFAULT_SCENARIO_FILE,
                                 overrides)


def add_lcm_arguments(p: argparse.ArgumentParser, *, url: bool = True) -> None:
    if url:
        p.add_argument("--lcm-url", metavar="URL",
                       help="LCM bus, overrides the scenario's "
                            "lcm_buses.default.lcm_url (default "
                            f"{DEFAULT_LCM_URL}: in-process, no network; a "
                            "real bus e.g. 'udpm://239.255.76.67:7667?ttl=0')")
    p.add_argument("--status-channel", default=STATUS_CHANNEL, metavar="NAME",
                   help=f"exo_status channel (default {STATUS_CHANNEL})")
    p.add_argument("--command-channel", default=COMMAND_CHANNEL,
                   metavar="NAME",
                   help=f"exo_command channel (default {COMMAND_CHANNEL})")


def add_scenario_arguments(p: argparse.ArgumentParser, *,
                           duration_help: str | None) -> None:
    """The scenario flags of `exo-drake simulate` (same dest names, so
    :func:`exo_drake.cli.flags.resolve_scenario` reads them);
    ``duration_help=None``: no --duration flag."""
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario YAML (default: models/scenarios/default.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override a scenario field, e.g. --set subject=light "
                        "(repeatable)")
    add_controller_flags(p)
    p.add_argument("--no-drive", action="store_true",
                   help="passive exo: no rotor inertia, friction or torque")
    if duration_help is None:
        p.set_defaults(duration=None)
    else:
        p.add_argument("--duration", type=float, metavar="S",
                       help=duration_help)


def add_security_arguments(p: argparse.ArgumentParser, *,
                           optional: bool = False) -> None:
    """``--key FILE`` and ``--insecure`` (docs/security.md). ``optional``:
    neither is needed (``replay``: no key means the log's tags are not
    checked)."""
    p.add_argument("--key", metavar="FILE",
                   help="the deployment's message key (`exo-drake keygen "
                        "FILE` makes one; mode 0600): every message is "
                        "signed and only authenticated ones are acted on"
                        + ("" if optional else "; this or --insecure is "
                           "required"))
    if not optional:
        p.add_argument("--insecure", action="store_true",
                       help="run without a key: messages are neither signed "
                            "nor checked, so anyone on the bus can command "
                            "the exo (every log says so)")


def security_of(command: str, args, *, optional: bool = False
                ) -> MessageAuth:
    """The :class:`~exo_drake.hardware.auth.MessageAuth` of ``--key`` /
    ``--insecure``, or SystemExit with one line."""
    insecure = getattr(args, "insecure", False)
    if args.key and insecure:
        raise fail(command, "--key and --insecure: give one of them")
    if args.key:
        try:
            return MessageAuth.from_key_file(args.key)
        except AuthError as e:
            raise fail(command, f"--key: {e}")
    if insecure or optional:
        return MessageAuth.insecure()
    raise fail(command, "no --key: the exo's messages are authenticated "
                        "with a key file (`exo-drake keygen FILE` makes "
                        "one); --insecure runs without (anyone on the bus "
                        "could command the exo)")


def fail(command: str, message: str) -> SystemExit:
    return SystemExit(f"exo-drake {command}: error: {message}")


def check_url(command: str, url: str | None) -> str | None:
    """The URL if well formed (or None: not given), else SystemExit naming
    --lcm-url (DrakeLcm itself does not fail on a bad URL, and an empty one
    means udpm)."""
    if url is None:
        return None
    if not isinstance(url, str) or not LCM_URL.match(url):
        raise fail(command, f"--lcm-url: must look like memq://..., "
                            f"udpm://HOST:PORT?ttl=0, tcpq://... or file://..., "
                            f"got {url!r}")
    return url


def check_channel(command: str, flag: str, channel) -> None:
    """SystemExit naming ``flag`` unless ``channel`` is 1-100 characters of
    [A-Za-z0-9_.-]."""
    if not isinstance(channel, str) or not _CHANNEL.match(channel):
        raise fail(command, f"{flag}: 1-100 characters of [A-Za-z0-9_.-], "
                            f"got {channel!r}")


def check_channels(command: str, args) -> None:
    for flag, ch in (("--status-channel", args.status_channel),
                     ("--command-channel", args.command_channel)):
        check_channel(command, flag, ch)
    if args.status_channel == args.command_channel:
        raise fail(command, "--status-channel and --command-channel must "
                            f"differ, both are {args.status_channel!r}")


def check_positive(command: str, flag: str, value, *, allow_none=True,
                   upper: float = math.inf) -> None:
    if value is None and allow_none:
        return
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and 0 < value <= upper):
        raise fail(command, f"{flag}: must be in (0, {upper:g}], got {value!r}")


def resolve(command: str, args):
    """(scenario, subject-fitted params) from the scenario flags."""
    try:
        scenario = resolve_scenario(args)
        params = subject_params(scenario)
    except (ScenarioError, ParamError) as e:
        raise fail(command, one_line(e))
    return scenario, params


def add_x2_arguments(p: argparse.ArgumentParser) -> None:
    """``--x2-config`` and ``--can``: the X2 network of x2-bridge and
    sim-x2-can (:func:`x2_config` reads them)."""
    p.add_argument("--x2-config", metavar="FILE",
                   help=f"the X2 network config (default {DEFAULT_X2_FILE.name}"
                        " in models/: node IDs, scales, signs, offsets)")
    p.add_argument("--can", metavar="INTERFACE:CHANNEL[:PORT]",
                   help="override the config's bus, e.g. socketcan:can0 or "
                        "udp_multicast:239.74.163.2:43113 (hop limit 0; "
                        "udp_multicast or virtual: the IMU on the same bus)")


def x2_config(args) -> X2Config:
    """The config of the flags (ParamError naming the field or flag)."""
    c = load_x2_config(args.x2_config)
    if args.can:
        parts = args.can.split(":")
        if parts[0] not in INTERFACES or len(parts) not in (2, 3):
            raise ParamError(f"--can: must be INTERFACE:CHANNEL[:PORT] with "
                             f"INTERFACE one of {', '.join(INTERFACES)}, got "
                             f"{args.can!r}")
        bus = dc.replace(c.bus, interface=parts[0], channel=parts[1])
        if len(parts) == 3:
            try:
                bus = dc.replace(bus, port=int(parts[2]))
            except ValueError:
                raise ParamError(f"--can: port must be an integer, got "
                                 f"{parts[2]!r}") from None
        c = dc.replace(c, bus=bus)
        if bus.interface != "socketcan":
            # a separate IMU bus (imu.channel, e.g. can1) exists only on a
            # robot: a simulated network carries the IMU's frames itself
            c = dc.replace(c, imu=dc.replace(c.imu, channel=""))
        try:
            check_x2_config(c)
        except ParamError as e:
            raise ParamError(f"--can: {e}") from e
    return c

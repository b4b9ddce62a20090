"""Flags and checks shared by `exo-drake hardware`, `sim-hardware`, `replay`
(not a subcommand: cli.py lists its subcommands explicitly)."""

from __future__ import annotations

import argparse
import math
import re

from exo_drake.cli import add_controller_flags, one_line, resolve_scenario
from exo_drake.hardware.auth import AuthError, MessageAuth
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.lockstep import subject_params
from exo_drake.params import ParamError
from exo_drake.station.scenario import (DEFAULT_LCM_URL, LCM_URL,
                                        ScenarioError)

_CHANNEL = re.compile(r"^[A-Za-z0-9_.\-]{1,100}$")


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
    :func:`exo_drake.cli.resolve_scenario` reads them);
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


def check_channels(command: str, args) -> None:
    for flag, ch in (("--status-channel", args.status_channel),
                     ("--command-channel", args.command_channel)):
        if not _CHANNEL.match(ch or ""):
            raise fail(command, f"{flag}: 1-100 characters of [A-Za-z0-9_.-], "
                                f"got {ch!r}")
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

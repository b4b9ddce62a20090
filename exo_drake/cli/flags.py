"""The flag groups the subcommands share, and the checks on their values.

Every ``--help`` builds the whole parser, so this module (and
:mod:`exo_drake.cli.arguments`) import the standard library and the port
contract only -- no Drake, no numba (tests/test_cli.py holds it).

One rule for a scenario field given twice: each field is given once on a
command line, by its flag or by ``--set``. A flag and a ``--set`` of the
same field (``--duration 6 --set duration=4``), or two ``--set`` of one
field, are a one-line error naming both (:func:`exo_drake.cli.resolve.
given_once`); a command's own default (``sweep``'s 10 s trials) applies
only when the command line leaves the field out.
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
import sys
from typing import Sequence

from exo_drake.ports import COMMAND_CHANNEL, DEFAULT_LCM_URL, LCM_URL, STATUS_CHANNEL

SCENARIO_FILE = "models/scenarios/default.yaml"   # shown in help texts
PARAMS_FILE = "models/x2_params.yaml"
X2_FILE = "models/x2_can.yaml"
_CHANNEL = re.compile(r"^[A-Za-z0-9_.\-]{1,100}$")

# flag -> (its attribute on the parsed arguments, the scenario field it sets)
FLAG_FIELDS = {
    "--controller": ("controller", "controller"),
    "--mode": ("mode", "mode"),
    "--controller-form": ("controller_form", "controller.form"),
    "--no-drive": ("no_drive", "drive"),
    "--duration": ("duration", "duration"),
    "--lcm-url": ("lcm_url", "lcm_url"),
    "--noise": ("noise", "sensors.torque_noise_std"),
}


# -- flag groups --------------------------------------------------------------------
def add_controller_flags(p: argparse.ArgumentParser, *, form: bool = True,
                         whose: str = "") -> None:
    """``--controller``, ``--mode`` (and ``--controller-form``): the
    scenario's ``controller=``, ``mode=``, ``controller.form=``."""
    p.add_argument("--controller", choices=("wecc", "simplified", "none"),
                   help="wecc: whole-exoskeleton closed-loop compensation "
                        "(the paper's); simplified: the double-pendulum "
                        "baseline; none: zero motor torque "
                        f"{whose}(scenario default: wecc)")
    p.add_argument("--mode", choices=("transparent", "haptic"),
                   help="transparent: interaction torque target zero; "
                        "haptic: render the springs and dampers of Table V "
                        f"{whose}(scenario default: transparent)")
    if form:
        p.add_argument("--controller-form", choices=("fused", "diagram"),
                       help="the controller (WECC or simplified) as one fused "
                            "LeafSystem (default, what runs) or as the "
                            "multi-system Diagram, one LeafSystem per block "
                            "(same outputs, slower) (controller.form)")


def add_scenario_flags(p: argparse.ArgumentParser, *,
                       duration_help: str | None,
                       set_help: str = "override a scenario field, e.g. "
                                       "--set subject=light --set "
                                       "sensors.torque_noise_std=0.2 "
                                       "(repeatable)",
                       controller: bool = True, drive: bool = True) -> None:
    """``--scenario``, ``--set`` and, as asked, the controller flags,
    ``--no-drive`` and ``--duration`` (``duration_help=None``: none; the
    attribute is then ``None``)."""
    p.add_argument("--scenario", metavar="FILE",
                   help=f"scenario YAML (default: {SCENARIO_FILE})")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help=set_help)
    if controller:
        add_controller_flags(p)
    if drive:
        p.add_argument("--no-drive", action="store_true",
                       help="passive exo: no rotor inertia, friction or torque")
    if duration_help is None:
        p.set_defaults(duration=None)
    else:
        p.add_argument("--duration", type=float, metavar="S", help=duration_help)


def add_run_folder_flags(p: argparse.ArgumentParser, *, out_help: str,
                         overwrite_help: str, required: bool = False) -> None:
    """``--out DIR`` and ``--overwrite``."""
    p.add_argument("--out", metavar="DIR", required=required, help=out_help)
    p.add_argument("--overwrite", action="store_true", help=overwrite_help)


def add_cluster_flags(p: argparse.ArgumentParser) -> None:
    """``--jobs`` (the local Dask cluster) and ``--scheduler``."""
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="local Dask workers, >= 1 (default: all cores; capped "
                        "by the cores and the available memory)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. "
                        "tcp://10.0.0.5:8786 (docs/sweeps.md); default: a "
                        "local cluster")


def add_noise_flag(p: argparse.ArgumentParser) -> None:
    """``--noise``: the strain-gauge noise of every trial."""
    p.add_argument("--noise", type=float, default=None, metavar="NM",
                   help="strain-gauge noise std of every trial, in [0, 10] "
                        "Nm, seeded per trial so that trials differ (default "
                        "0.1 Nm; 0: noiseless)")


def add_progress_flags(p: argparse.ArgumentParser) -> None:
    """``--progress`` / ``--quiet`` (:func:`progress_wanted`; ``--no-progress``
    is the same as ``--quiet``)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true",
                   help="show the progress bar even when the output is not "
                        "a terminal")
    g.add_argument("-q", "--quiet", "--no-progress", dest="quiet",
                   action="store_true",
                   help="no progress bar (default: a bar on stderr when "
                        "stdout and stderr are terminals)")


def add_lcm_flags(p: argparse.ArgumentParser, *, url: bool = True) -> None:
    """``--lcm-url`` (the scenario's ``lcm_url=``), ``--status-channel``,
    ``--command-channel``."""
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


def add_x2_flags(p: argparse.ArgumentParser) -> None:
    """``--x2-config`` and ``--can``: the X2 network of x2-bridge and
    sim-x2-can (:func:`exo_drake.cli.resolve.x2_config` reads them)."""
    p.add_argument("--x2-config", metavar="FILE",
                   help=f"the X2 network config (default {X2_FILE}: node "
                        "IDs, scales, signs, offsets)")
    p.add_argument("--can", metavar="INTERFACE:CHANNEL[:PORT]",
                   help="override the config's bus, e.g. socketcan:can0 or "
                        "udp_multicast:239.74.163.2:43113 (hop limit 0; "
                        "udp_multicast or virtual: the IMU on the same bus)")


def add_security_flags(p: argparse.ArgumentParser, *,
                       optional: bool = False) -> None:
    """``--key FILE`` and ``--insecure`` (docs/security.md;
    :func:`exo_drake.cli.resolve.security_of` reads them). ``optional``:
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


# -- values -------------------------------------------------------------------------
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


MAX_MESSAGE = 400   # characters of an error line


def _cut(value, limit: int = 80) -> str:
    """``repr(value)`` of a flag's value, cut short."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line(message: str) -> str:
    """An error message as one line (its first line: multi-line messages
    from YAML parsers repeat the source text below it), at most
    :data:`MAX_MESSAGE` characters."""
    lines = [ln.strip() for ln in str(message)[:100_000].splitlines()
             if ln.strip()]
    line = lines[0] if lines else ""
    return line if len(line) <= MAX_MESSAGE else line[:MAX_MESSAGE - 3] + "..."


def fail(command: str, message: str) -> SystemExit:
    """``exo-drake COMMAND: error: MESSAGE`` (one line), to raise."""
    return SystemExit(f"exo-drake {command}: error: {one_line(message)}")


def check_url(command: str, url: str | None) -> str | None:
    """The URL if well formed (or None: not given), else SystemExit naming
    --lcm-url (DrakeLcm itself does not fail on a bad URL, and an empty one
    means udpm)."""
    if url is None:
        return None
    if not isinstance(url, str) or not LCM_URL.match(url):
        raise fail(command, f"--lcm-url: must look like memq://..., "
                            f"udpm://HOST:PORT?ttl=0, tcpq://... or file://..., "
                            f"got {_cut(url)}")
    return url


def check_channel(command: str, flag: str, channel) -> None:
    """SystemExit naming ``flag`` unless ``channel`` is 1-100 characters of
    [A-Za-z0-9_.-]."""
    if not isinstance(channel, str) or not _CHANNEL.match(channel):
        raise fail(command, f"{flag}: 1-100 characters of [A-Za-z0-9_.-], "
                            f"got {_cut(channel)}")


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
        raise fail(command, f"{flag}: must be in (0, {upper:g}], got {_cut(value)}")


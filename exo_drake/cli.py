"""`exo-drake` command line: one subcommand per module in exo_drake.commands.

Each module ``exo_drake.commands.<name>`` defines ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Only the module of the
subcommand given is imported (the others are listed by name). Every import
is at the top of its file, so a command, its ``--help`` included, starts in
about 2-3 s: the time to import pydrake, numba and the simulation.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
from typing import Sequence

from exo_drake.simulation import load_scenario_checked
from exo_drake.station.scenario import DEFAULT_SCENARIO_FILE

SUBCOMMANDS = {
    "simulate": "simulate",
    "experiment": "experiment",
    "sweep": "sweep",
    "tune": "tune",
    "diagrams": "diagrams",
    "hardware": "hardware",
    "sim-hardware": "sim_hardware",
    "replay": "replay",
    "keygen": "keygen",
    "bench": "bench",
    "dynamics": "dynamics",
}


def _load(module: str):
    return importlib.import_module(f"exo_drake.commands.{module}")


def build_parser(wanted: str | None = None) -> argparse.ArgumentParser:
    """The ``exo-drake`` parser: every subcommand listed, the flags of
    ``wanted`` only (all of them if ``None``)."""
    parser = argparse.ArgumentParser(
        prog="exo-drake",
        description="WECC and simplified exoskeleton controllers on Drake.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        try:
            mod = _load(module) if (wanted is None or wanted == name) else None
        except ModuleNotFoundError as e:
            if e.name != f"exo_drake.commands.{module}":
                raise
            continue
        help_text = getattr(mod, "HELP", None) if mod else None
        p = sub.add_parser(name, help=help_text, description=help_text)
        if mod is not None:
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    wanted = argv[0] if argv and not argv[0].startswith("-") else None
    parser = build_parser(wanted)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        # Ctrl-C before a run started writing (a running simulation
        # handles it itself and keeps its log)
        print(f"exo-drake {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as e:  # a file-system error no command anticipated
        where = f"{e.filename}: " if e.filename else ""
        raise SystemExit(f"exo-drake {args.command}: error: {where}"
                         f"{e.strerror or e}") from None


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
    g.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar (default: a bar on stderr when "
                        "stdout and stderr are terminals)")


def add_controller_flags(p: argparse.ArgumentParser) -> None:
    """``--controller``, ``--mode`` and ``--controller-form``: scenario
    overrides (``controller=``, ``mode=`` and ``controller.form=``, the
    shorthands of exo_drake.station.scenario), the same on every command."""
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


if __name__ == "__main__":
    sys.exit(main())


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

"""`exo-drake` command line: one subcommand per module in exo_drake.cli.

Each module ``exo_drake.cli.<name>`` defines ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Only the module of the
subcommand given is imported (the others are listed by name). Every import
is at the top of its file, so a command, its ``--help`` included, starts in
about 2-3 s: the time to import pydrake, numba and the simulation.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# One BLAS/LAPACK thread (before numpy, scipy and numba load): the closed
# loop's numbers depend on the thread count of the LAPACK calls in the
# compiled kernels (the default 10 s walk: 11 ticks at the torque limit and
# hip stance estimate 0.119 Nm/kg with OpenBLAS's default threads, 10 and
# 0.118 with one), so every command computes as Dask's workers do (they
# run with one thread); a value set in the environment is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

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
    "export": "export",
    "bench": "bench",
    "dynamics": "dynamics",
    "x2-bridge": "x2_bridge",
    "sim-x2-can": "sim_x2_can",
}


def _load(module: str):
    return importlib.import_module(f"exo_drake.cli.{module}")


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
            if e.name != f"exo_drake.cli.{module}":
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


if __name__ == "__main__":
    sys.exit(main())

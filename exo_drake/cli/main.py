"""`exo-drake` command line: the command table and the dispatch.

Each command has its flags in :mod:`exo_drake.cli.arguments` (a function
named after its module, and ``HELP``) and its code in
``exo_drake.cli.<module>`` (``run(args) -> int``), imported by
``importlib`` only when that command runs: ``exo-drake --help`` and every
``exo-drake COMMAND --help`` build the parser from the standard library
alone (no Drake, no numba; tests/test_cli.py).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# One BLAS/LAPACK thread (before numpy, scipy and numba load), as Dask's
# workers run: a command computes as an experiment's trial does and leaves
# the other cores to the simulator's own work. The walking reference's fit
# was where the thread count once showed (the hand-written solver's last
# digits moved with it); with scipy's least_squares and the cached fits
# (station/gait_fit.py) the default walk and an uncached one (speed_kmh=1.6)
# are identical array for array with one thread and two. A value set in
# the environment is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from exo_drake.cli import arguments  # noqa: E402  (after the thread count)
from exo_drake.dynamics import KernelModeError  # noqa: E402
from exo_drake.runs import allocator  # noqa: E402

# command -> its module in cli/ (the flags: arguments.<module>)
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
    "kernels": "kernels",
    "export": "export",
    "bench": "bench",
    "dynamics": "dynamics",
    "x2-bridge": "x2_bridge",
    "sim-x2-can": "sim_x2_can",
}

# the commands that step a Simulator: started again on tcmalloc where it is
# installed (runs/allocator.py, $EXO_DRAKE_MALLOC)
ON_TCMALLOC = frozenset({"simulate", "experiment", "sweep", "tune", "replay",
                         "bench", "sim-hardware", "sim-x2-can"})


def build_parser() -> argparse.ArgumentParser:
    """The ``exo-drake`` parser, every subcommand with its flags."""
    parser = argparse.ArgumentParser(
        prog="exo-drake",
        description="WECC and simplified exoskeleton controllers on Drake.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        help_text = arguments.HELP[module]
        p = sub.add_parser(name, help=help_text, description=help_text)
        getattr(arguments, module)(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; ``argv`` None: this process's own command line, the
    only case in which a walking command may start the process again on
    another allocator (a caller's ``main(argv)`` runs where it is)."""
    entry = argv is None
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if entry and args.command in ON_TCMALLOC:
        try:
            allocator.reexec_with_allocator()   # returns unless it execs
        except allocator.AllocatorError as e:
            raise SystemExit(f"exo-drake {args.command}: error: {e}") from None
    try:
        module = importlib.import_module(
            f"exo_drake.cli.{SUBCOMMANDS[args.command]}")
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        # Ctrl-C before a run started writing (a running simulation
        # handles it itself and keeps its log)
        print(f"exo-drake {args.command}: interrupted", file=sys.stderr)
        return 130
    except KernelModeError as e:   # $EXO_DRAKE_KERNELS, read at import
        raise SystemExit(f"exo-drake {args.command}: error: {e}") from None
    except OSError as e:  # a file-system error no command anticipated
        where = f"{e.filename}: " if e.filename else ""
        raise SystemExit(f"exo-drake {args.command}: error: {where}"
                         f"{e.strerror or e}") from None


if __name__ == "__main__":
    sys.exit(main())

"""`exo-drake diagrams`: the Graphviz graphs of the system Diagrams
(:mod:`exo_drake.runs.diagrams`)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from exo_drake.cli.flags import fail
from exo_drake.config.params import load_params
from exo_drake.runs.diagrams import REGISTRY, export


def run(args: argparse.Namespace) -> int:
    names = args.only or list(REGISTRY)
    unknown = [n for n in names if n not in REGISTRY]
    if unknown:
        raise fail("diagrams", f"--only: unknown {unknown}; the diagrams are "
                               f"{sorted(REGISTRY)}")
    params = load_params(args.params)
    svg = not args.no_svg
    if svg and shutil.which("dot") is None:
        print("note: `dot` not found (apt-get install graphviz): .dot only")
    for name in names:
        for path in export(name, REGISTRY[name](params), Path(args.out),
                           max_depth=args.max_depth, svg=svg):
            print(path)
    return 0

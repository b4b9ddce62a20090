"""`exo-drake export FOLDER`: a run's or an experiment's trials in formats
other tools read (exo_drake.experiments.protocol.export): OpenSim
``.mot``/``.sto`` of every run and one tidy per-cycle table as CSV and
Parquet."""

from __future__ import annotations

import argparse
from pathlib import Path

from exo_drake.cli.flags import fail
from exo_drake.experiments.protocol.export import ExportError, export_folder


def run(args: argparse.Namespace) -> int:
    folder = Path(args.folder)
    if not folder.is_dir():
        raise fail("export", f"FOLDER: {folder} is not a folder")
    out = Path(args.out) if args.out else folder / "export"
    try:
        r = export_folder(folder, out)
    except ExportError as e:
        raise fail("export", f"FOLDER: {e}")
    for name, files in r.storage.items():
        print(f"{name}: {files['mot']}, {files['sto']}")
    trials = r.table.groupby(["experiment", "condition", "subject",
                              "trial"]).ngroups if len(r.table) else 0
    print(f"per-cycle table: {len(r.table)} rows of {trials} trial(s) -> "
          f"{r.files['csv']}, {r.files['parquet']}")
    for s in r.skipped:
        print(f"note: {s}")
    return 0

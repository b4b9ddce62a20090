"""`exo-drake simulate`: one headless trial of the person walking in the exo."""

from __future__ import annotations

import argparse
from pathlib import Path

from pydrake.geometry import StartMeshcat

from exo_drake.cli.flags import fail, progress_wanted
from exo_drake.cli.resolve import resolve_scenario
from exo_drake.config.params import ParamError
from exo_drake.config.scenario import ScenarioError
from exo_drake.logs.summary import format_table
from exo_drake.runs.run_folder import RunFolderError, default_out
from exo_drake.runs.simulation import run_simulation


def run(args: argparse.Namespace) -> int:
    try:
        scenario = resolve_scenario(args, command="simulate")
    except ScenarioError as e:
        raise fail("simulate", str(e))

    out = Path(args.out) if args.out else default_out(
        f"{scenario.controller_name}-{scenario.controller.mode}")
    meshcat = StartMeshcat() if args.meshcat else None
    try:
        result = run_simulation(scenario, out_dir=out, progress=progress_wanted(args),
                                meshcat=meshcat, record_html=args.record,
                                overwrite=args.overwrite)
    except (RunFolderError, ParamError) as e:
        raise fail("simulate", str(e))
    print(format_table(result.metrics))
    if result.interrupted:
        print("interrupted: the log so far was written")
    print(f"run folder: {out}")
    return 130 if result.interrupted else 0

"""`exo-drake simulate`: one headless trial of the person walking in the exo."""

from __future__ import annotations

import argparse
from pathlib import Path

from exo_drake.cli.flags import fail, one_line, progress_wanted
from exo_drake.cli.resolve import resolve_scenario
from exo_drake.config.params import ParamError
from exo_drake.config.scenario import ScenarioError
from exo_drake.logs.summary import format_table
from exo_drake.runs.run_folder import RunFolderError, default_out
from exo_drake.runs.simulation import run_simulation
from exo_drake.runs.viewer import serve_until_interrupted, start_meshcat


def run(args: argparse.Namespace) -> int:
    try:
        scenario = resolve_scenario(args, command="simulate")
    except ScenarioError as e:
        raise fail("simulate", str(e))

    out = Path(args.out) if args.out else default_out(
        f"{scenario.controller_name}-{scenario.controller.mode}")
    meshcat = None
    if args.meshcat:
        try:
            meshcat = start_meshcat(host=args.meshcat_host,
                                    port=args.meshcat_port)
        except (ValueError, RuntimeError) as e:
            raise fail("simulate", f"--meshcat-host/--meshcat-port: "
                                   f"{one_line(e)}")
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    try:
        result = run_simulation(scenario, out_dir=out, progress=progress_wanted(args),
                                meshcat=meshcat, record_html=args.record,
                                overwrite=args.overwrite)
    except (RunFolderError, ParamError, ScenarioError) as e:
        raise fail("simulate", str(e))
    print(format_table(result.metrics))
    if result.interrupted:
        print("interrupted: the log so far was written")
    print(f"run folder: {out}", flush=True)
    if meshcat is not None and not result.interrupted:
        serve_until_interrupted(meshcat)
    return 130 if result.interrupted else 0

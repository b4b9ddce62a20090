"""`exo-drake simulate`: one headless trial of the person walking in the exo."""

from __future__ import annotations

import argparse
from pathlib import Path

from exo_drake.cli.flags import (add_controller_flags, add_progress_flags,
                                 one_line, progress_wanted, resolve_scenario)
from exo_drake.logs.summary import format_table
from exo_drake.config.params import ParamError
from exo_drake.runs.run_folder import RunFolderError, default_out
from exo_drake.runs.simulation import run_simulation
from exo_drake.runs.viewer import (DEFAULT_HOST, serve_until_interrupted,
                                   start_meshcat)
from exo_drake.config.scenario import ScenarioError

HELP = "simulate a person walking on a treadmill in the exo (default: WECC transparency)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario YAML (default: models/scenarios/default.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override a scenario field, e.g. --set subject=light "
                        "--set sensors.torque_noise_std=0.2 (repeatable)")
    add_controller_flags(p)
    p.add_argument("--no-drive", action="store_true",
                   help="passive exo: no rotor inertia, friction or torque")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds (scenario default 10)")
    p.add_argument("--out", metavar="DIR",
                   help="run folder (default: runs/<date>-<controller>-<mode>);"
                        " refused if it already holds a run")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run already in --out")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat (prints the URL) and "
                        "keep serving it, the recording playable, until "
                        "Ctrl-C")
    p.add_argument("--meshcat-host", default=DEFAULT_HOST, metavar="HOST",
                   help="address Meshcat listens on (default localhost: "
                        "this machine only; 0.0.0.0 opens it to the network)")
    p.add_argument("--meshcat-port", type=int, metavar="PORT",
                   help="Meshcat's port (default: the first free one from "
                        "7000)")
    p.add_argument("--record", metavar="FILE.html",
                   help="save a self-contained Meshcat replay (the exo, the "
                        "person, the treadmill, cuff and ground force "
                        "arrows, the interaction torque's colour)")
    add_progress_flags(p)


def run(args: argparse.Namespace) -> int:
    try:
        scenario = resolve_scenario(args)
    except ScenarioError as e:
        raise SystemExit(f"exo-drake simulate: error: {one_line(e)}")

    out = Path(args.out) if args.out else default_out(
        f"{scenario.controller_name}-{scenario.controller.mode}")
    meshcat = None
    if args.meshcat:
        try:
            meshcat = start_meshcat(host=args.meshcat_host,
                                    port=args.meshcat_port)
        except (ValueError, RuntimeError) as e:
            raise SystemExit(f"exo-drake simulate: error: --meshcat-host/"
                             f"--meshcat-port: {one_line(e)}")
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    try:
        result = run_simulation(scenario, out_dir=out, progress=progress_wanted(args),
                                meshcat=meshcat, record_html=args.record,
                                overwrite=args.overwrite)
    except (RunFolderError, ParamError) as e:
        raise SystemExit(f"exo-drake simulate: error: {one_line(e)}")
    print(format_table(result.metrics))
    if result.interrupted:
        print("interrupted: the log so far was written")
    print(f"run folder: {out}", flush=True)
    if meshcat is not None and not result.interrupted:
        serve_until_interrupted(meshcat)
    return 130 if result.interrupted else 0

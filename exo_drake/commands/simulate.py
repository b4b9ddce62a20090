"""`exo-drake simulate`: one headless trial of the person walking in the exo."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from exo_drake.cli import (add_controller_flags, add_progress_flags,
                           progress_wanted)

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
                   help="show the run live in Meshcat (prints the URL)")
    p.add_argument("--record", metavar="FILE.html",
                   help="save a self-contained Meshcat replay")
    add_progress_flags(p)
    p.add_argument("--controller-form", choices=("fused", "diagram"),
                   help="WECC as one fused LeafSystem (default) or as the "
                        "multi-system reference Diagram (same outputs, "
                        "slower)")


def resolve_scenario(args: argparse.Namespace):
    """The scenario of the flags; ``ScenarioError`` (one line, naming the
    file or override and the field) if it cannot be loaded."""
    from exo_drake.simulation import load_scenario_checked
    from exo_drake.station.scenario import DEFAULT_SCENARIO_FILE

    overrides = list(args.overrides)
    if args.controller:
        overrides.append(f"controller={args.controller}")
    if args.mode:
        overrides.append(f"mode={args.mode}")
    if args.no_drive:
        overrides.append("drive=no-drive")
    if args.duration is not None:
        overrides.append(f"duration={args.duration!r}")
    return load_scenario_checked(args.scenario or DEFAULT_SCENARIO_FILE,
                                 overrides)


def format_table(metrics: dict) -> str:
    """Mean |τ_int| true / estimated and estimator error per joint, phase."""
    it = metrics.get("interaction_torque_nm_per_kg")
    lines = [f"{metrics['controller']} / {metrics['mode']} / drive {metrics['drive']}"
             f", subject {metrics['subject']}, {metrics['duration_s']:.1f} s simulated"
             f" at {metrics['realtime_factor']:.2f}x real time"]
    if not it:
        lines.append("(too short for gait metrics)")
        return "\n".join(lines)
    err = metrics["estimator_error_nm_per_kg"]

    def num(x) -> str:  # None: no sample of that phase (e.g. standing, no swing)
        return f"{x:6.3f}" if x is not None else "   n/a"

    lines.append("mean |tau_int| [Nm/kg]   true    estimated   |error|")
    for joint in ("hip", "knee"):
        for phase in ("stance", "swing", "whole"):
            c = it[joint][phase]
            lines.append(f"  {joint:4s} {phase:6s}          {num(c['true'])}    "
                         f"{num(c['estimated'])}      {num(err[joint][phase])}")
    lines.append(f"max |motor torque| {metrics['max_abs_motor_torque_nm']:.1f} Nm"
                 + _saturation_detail(metrics)
                 + f", fault ticks {metrics['faults']}"
                 + _fault_detail(metrics))
    lines.append("true: the simulation's ground truth; estimated: the "
                 "controller's own estimate (WECC's is the whole-body model's,"
                 " the basis of the paper's Table VI)")
    return "\n".join(lines)


def _saturation_detail(metrics: dict) -> str:
    """`` (10 ticks at the limit, 10 of them needed by the motion)``: the
    ground-truth transparent command was beyond the limit too
    (``simulation.saturation_counts``)."""
    sat = metrics.get("saturated_ticks")
    if sat is None:
        return ""
    need = metrics.get("saturated_ticks_needed")
    if not sat or need is None:
        return f" ({sat} ticks at the limit)"
    return (f" ({sat} ticks at the limit; at {need} of them the true "
            "interaction needed more)")


def _fault_detail(metrics: dict) -> str:
    """`` (QP_FAILED 6, COMMAND_CLIPPED 8)``: the ticks per fault bit."""
    from exo_drake.ports import format_fault_counts
    by_bit = metrics.get("fault_ticks_by_bit")
    return f" ({format_fault_counts(by_bit)})" if metrics.get("faults") \
        and by_bit else ""


def default_out(kind: str) -> Path:
    """``runs/<date>-<kind>`` (``-2``, ``-3``, ... if taken)."""
    from exo_drake.run_folder import fresh_default_folder
    return fresh_default_folder(Path("runs") / (time.strftime("%Y%m%d-%H%M%S")
                                                + f"-{kind}"))


def run(args: argparse.Namespace) -> int:
    from exo_drake.cli import one_line
    from exo_drake.params import ParamError
    from exo_drake.run_folder import RunFolderError
    from exo_drake.station.scenario import ScenarioError

    try:
        scenario = resolve_scenario(args)
    except ScenarioError as e:
        raise SystemExit(f"exo-drake simulate: error: {one_line(e)}")
    from exo_drake.simulation import controller_config, run_simulation

    try:
        controller = controller_config(scenario,
                                       form=args.controller_form).validate()
    except ValueError as e:
        raise SystemExit(f"exo-drake simulate: error: {one_line(e)}")

    out = Path(args.out) if args.out else default_out(
        f"{scenario.controller}-{scenario.mode}")
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat
        meshcat = StartMeshcat()
    try:
        result = run_simulation(scenario, out_dir=out, progress=progress_wanted(args),
                                meshcat=meshcat, record_html=args.record,
                                controller=controller,
                                overwrite=args.overwrite)
    except (RunFolderError, ParamError) as e:
        raise SystemExit(f"exo-drake simulate: error: {one_line(e)}")
    print(format_table(result.metrics))
    if result.interrupted:
        print("interrupted: the log so far was written")
    print(f"run folder: {out}")
    return 130 if result.interrupted else 0

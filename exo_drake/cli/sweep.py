"""`exo-drake sweep`: trials over a grid or a random sample of scenario or
exo-parameter fields, on Dask, into one table (exo_drake.experiments.batch.sweep)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exo_drake.cli.flags import (add_progress_flags, command_text,
                                 progress_wanted)
from exo_drake.experiments.protocol.experiment import DEFAULT_NOISE_NM
from exo_drake.experiments.batch.protocol_sweep import (plan_protocol_sweep,
                                                        run_protocol_sweep)
from exo_drake.experiments.batch.sweep import (SweepConfig, SweepError,
                                               plan_sweep, run_sweep)
from exo_drake.runs.workers import cap_jobs
from exo_drake.runs.run_folder import RunFolder, RunFolderError
from exo_drake.runs.warning_log import LOG_NAME, captured_warnings

HELP = ("sweep scenario or parameter fields over a grid or a random sample "
        "(each point a trial, on a local Dask cluster or --scheduler) into "
        "results.csv, a figure per field and report.md; a rerun resumes")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR",
                   help="sweep folder: results.csv, report.md, fig_<field>.png,"
                        " sweep.json and points/<field=value,...>/seed<k>/; "
                        "the same command again resumes into it")
    p.add_argument("--grid", action="append", default=[], metavar="SPEC",
                   help="a swept field: FIELD=LO:HI:N (N evenly spaced "
                        "values) or FIELD=V1,V2,..; FIELD a --set key (e.g. "
                        "cuffs.thigh.stiffness, person.joint_stiffness) or "
                        "params.<exo parameter> (e.g. "
                        "params.virtual_mass_single.thigh); repeatable: the "
                        "points are the product")
    p.add_argument("--random", action="append", default=[], metavar="SPEC",
                   help="a randomly sampled field: FIELD=LO:HI (uniform; "
                        "repeatable, drawn together --samples times)")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="with --random: number of random points")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the random sample and base of the trials' "
                        "seeds (default 0)")
    p.add_argument("--seeds", type=int, default=1, metavar="N",
                   help="trials per point, each with its own sensor-noise "
                        "seed, the same seeds at every point (default 1)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="fixed override for every trial, as `simulate --set`"
                        " (params.<field>=VALUE for an exo parameter); "
                        "repeatable")
    p.add_argument("--controller", choices=("wecc", "simplified", "none"),
                   help="controller of every trial (default: the scenario's)")
    p.add_argument("--mode", choices=("transparent", "haptic"),
                   help="mode of every trial (default: the scenario's)")
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="seconds per trial (default 10)")
    p.add_argument("--noise", type=float, default=None, metavar="NM",
                   help="strain-gauge noise std of every trial (default "
                        "0.1 Nm, as experiment)")
    p.add_argument("--scenario", metavar="FILE",
                   help="base scenario YAML (default models/scenarios/default.yaml)")
    p.add_argument("--protocol", choices=("transparency", "haptic"),
                   help="at every point run the paper's protocol (all its "
                        "conditions on --subjects subjects x --seeds trials, "
                        "as `experiment`) instead of one trial; results.csv "
                        "then has Table VI/VIII's cells per point and "
                        "condition on the paper's basis and in ground truth")
    p.add_argument("--subjects", type=int, default=1, metavar="N",
                   help="with --protocol: 1..3 subjects (mean, light, heavy; "
                        "default 1)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="local Dask workers, >= 1 (default: all cores; capped "
                        "by the cores and the available memory)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. "
                        "tcp://10.0.0.5:8786 (docs/sweeps.md)")
    p.add_argument("--overwrite", action="store_true",
                   help="discard a sweep already in --out and run every "
                        "point again")
    add_progress_flags(p)


def command_line(args: argparse.Namespace) -> str:
    """The flags of ``args`` as an ``exo-drake sweep`` command (recorded in
    the report)."""
    return command_text("sweep", [
        ("--out", args.out), ("--grid", args.grid), ("--random", args.random),
        ("--set", args.overrides), ("--samples", args.samples),
        ("--seed", args.seed), ("--seeds", args.seeds),
        ("--controller", args.controller), ("--mode", args.mode),
        ("--duration", args.duration), ("--noise", args.noise),
        ("--scenario", args.scenario), ("--protocol", args.protocol),
        ("--subjects", args.subjects if args.protocol else None),
        ("--jobs", args.jobs), ("--scheduler", args.scheduler)])


def run(args: argparse.Namespace) -> int:
    def fail(msg: str) -> int:
        print(f"exo-drake sweep: error: {msg}", file=sys.stderr)
        return 2

    if args.jobs is not None and args.jobs < 1:
        return fail(f"--jobs: must be an integer >= 1, got {args.jobs}")
    cfg = SweepConfig(
        grid=tuple(args.grid), random=tuple(args.random), samples=args.samples,
        seed=args.seed, seeds=args.seeds, overrides=tuple(args.overrides),
        controller=args.controller, mode=args.mode, duration=args.duration,
        noise=DEFAULT_NOISE_NM if args.noise is None else args.noise,
        scenario_file=args.scenario, jobs=args.jobs, scheduler=args.scheduler,
        progress=progress_wanted(args),
        command=command_line(args), protocol=args.protocol,
        subjects=args.subjects)
    if args.protocol:
        def plan():
            return plan_protocol_sweep(cfg, args.out, overwrite=args.overwrite)

        def describe(points) -> str:
            todo = sum(not p.finished for p in points)
            return (f"{len(points)} point(s) of the {cfg.protocol} protocol, "
                    f"{len(points) - todo} already finished -> {args.out}")
        execute = run_protocol_sweep
    else:
        def plan():
            return plan_sweep(cfg, args.out, overwrite=args.overwrite)

        def describe(trials) -> str:
            todo = sum(not t.finished for t in trials)
            n, why = cap_jobs(args.jobs)
            note = f"note: {why}\n" if why and not args.scheduler else ""
            where = (f"the Dask cluster at {args.scheduler}" if args.scheduler
                     else f"{max(1, min(n, todo))} local worker(s)")
            return (f"{note}{len(trials)} trial(s), {len(trials) - todo} "
                    f"already finished, {todo} to run on {where} -> {args.out}")
        execute = run_sweep
    try:
        folder = RunFolder(args.out, files=()).claim()  # the lock only
    except RunFolderError as e:
        return fail(f"--out {e}")
    try:
        try:
            planned = plan()
        except SweepError as e:
            return fail(str(e))
        print(describe(planned), file=sys.stderr)
        with captured_warnings(Path(args.out) / LOG_NAME) as caught:
            result = execute(cfg, planned, args.out)
    finally:
        folder.release()
    if caught.total:
        print(f"exo-drake sweep: {caught.summary()}", file=sys.stderr)
    print(f"report: {result.out_dir / 'report.md'}; table: "
          f"{result.out_dir / 'results.csv'}")
    if result.interrupted:
        return 130
    return 1 if result.failed else 0

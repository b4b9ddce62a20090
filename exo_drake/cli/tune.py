"""`exo-drake tune`: the virtual masses of Table IV lowered by bisection
until the walk becomes unstable, on Dask (exo_drake.experiments.batch.tune)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exo_drake.cli.flags import (add_progress_flags, command_text,
                                 progress_wanted)
from exo_drake.experiments.protocol.experiment import DEFAULT_NOISE_NM
from exo_drake.experiments.batch.tune import (MASSES, TuneConfig, TuneError,
                                              run_tune)
from exo_drake.runs.warning_log import LOG_NAME, captured_warnings
from exo_drake.runs.workers import cap_jobs
from exo_drake.runs.run_folder import RunFolder, RunFolderError

HELP = ("lower each virtual mass of Table IV by bisection until the simulated "
        "walk of any subject becomes unstable (Section III-B's rule), on a "
        "local Dask cluster or --scheduler; report.md, tune_result.json, "
        "fig_boundary.png; a rerun resumes")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR",
                   help="tuning folder: report.md, tune_result.json, "
                        "results.csv, fig_boundary.png, tune.json and "
                        "points/<point>/<subject>/; the same command again "
                        "resumes into it")
    p.add_argument("--mass", dest="masses", action="append", default=None,
                   choices=MASSES,
                   help="a mass to tune (repeatable; default all six: "
                        f"{', '.join(MASSES)})")
    p.add_argument("--subjects", default="light,mean,heavy", metavar="NAMES",
                   help="comma-separated subjects of models/subjects.yaml; a "
                        "mass is stable when every one walks stably (default "
                        "light,mean,heavy)")
    p.add_argument("--lowest", type=float, default=0.1, metavar="X",
                   help="lowest scale of Table IV tried, in [0.01, 0.9] "
                        "(default 0.1)")
    p.add_argument("--steps", type=int, default=4, metavar="N",
                   help="bisection steps after the first bracket, 1..12; "
                        "each halves the bracket in log scale (default 4: "
                        "within 16 %% from 0.1x)")
    p.add_argument("--margin", type=float, default=1.25, metavar="X",
                   help="tuned mass = lowest stable x this, in [1, 3], at "
                        "most Table IV (default 1.25)")
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="seconds per walk, in [3, 600] (default 10)")
    p.add_argument("--noise", type=float, default=None, metavar="NM",
                   help="strain-gauge noise std, in [0, 10] Nm (default 0.1, "
                        "as experiment)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="fixed override for every walk, as `simulate --set` "
                        "(params.<field>=VALUE for an exo parameter; not the "
                        "virtual masses); repeatable")
    p.add_argument("--scenario", metavar="FILE",
                   help="base scenario YAML (default models/scenarios/default.yaml)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="base of the walks' sensor-noise seeds (default 0)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="local Dask workers, >= 1 (default: all cores; capped "
                        "by the cores and the available memory)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. "
                        "tcp://10.0.0.5:8786 (docs/sweeps.md)")
    p.add_argument("--overwrite", action="store_true",
                   help="discard a tuning already in --out and run again")
    add_progress_flags(p)


def command_line(args: argparse.Namespace) -> str:
    """The flags of ``args`` as an ``exo-drake tune`` command."""
    return command_text("tune", [
        ("--out", args.out), ("--mass", args.masses or ()),
        ("--set", args.overrides), ("--subjects", args.subjects),
        ("--lowest", args.lowest), ("--steps", args.steps),
        ("--margin", args.margin), ("--duration", args.duration),
        ("--noise", args.noise), ("--scenario", args.scenario),
        ("--seed", args.seed), ("--jobs", args.jobs),
        ("--scheduler", args.scheduler)])


def run(args: argparse.Namespace) -> int:
    def fail(msg: str) -> int:
        print(f"exo-drake tune: error: {msg}", file=sys.stderr)
        return 2

    if args.jobs is not None and args.jobs < 1:
        return fail(f"--jobs: must be an integer >= 1, got {args.jobs}")
    cfg = TuneConfig(
        masses=tuple(args.masses or MASSES),
        subjects=tuple(s.strip() for s in args.subjects.split(",") if s.strip()),
        lowest=args.lowest, steps=args.steps, margin=args.margin,
        duration=args.duration,
        noise=DEFAULT_NOISE_NM if args.noise is None else args.noise,
        overrides=tuple(args.overrides), scenario_file=args.scenario,
        seed=args.seed, jobs=args.jobs, scheduler=args.scheduler,
        progress=progress_wanted(args), command=command_line(args))
    try:
        cfg.validate()
    except TuneError as e:
        return fail(str(e))
    try:
        folder = RunFolder(args.out, files=()).claim()  # the lock only
    except RunFolderError as e:
        return fail(f"--out {e}")
    try:
        n, why = cap_jobs(args.jobs)
        if why and not args.scheduler:
            print(f"note: {why}", file=sys.stderr)
        print(f"tuning {len(cfg.masses)} mass(es) on {len(cfg.subjects)} "
              f"subject(s), up to {(1 + cfg.steps) * len(cfg.masses) + 2} "
              f"walk(s) per subject -> {args.out}", file=sys.stderr)
        with captured_warnings(Path(args.out) / LOG_NAME) as caught:
            try:
                result = run_tune(cfg, args.out, overwrite=args.overwrite)
            except TuneError as e:
                return fail(str(e))
    finally:
        folder.release()
    if caught.total:
        print(f"exo-drake tune: {caught.summary()}", file=sys.stderr)
    for m, b in result.brackets.items():
        lo = result.minimum(m)
        print(f"{m:16s} Table IV {result.table_iv[m]:.3g} kg -> lowest "
              f"stable {'–' if lo is None else f'{lo:.3g} kg'}")
    print(f"Table IV stable: {result.baseline_stable}; tuned set stable: "
          f"{result.tuned_stable}; report: {Path(args.out) / 'report.md'}")
    if result.interrupted:
        return 130
    return 1 if any(e.status not in ("ok",) for e in result.evaluations) else 0

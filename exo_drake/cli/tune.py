"""`exo-drake tune`: the virtual masses of Table IV lowered by bisection
until the walk becomes unstable, on Dask (exo_drake.experiments.batch.tune)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exo_drake.cli.flags import command_text, progress_wanted
from exo_drake.cli.resolve import trial_fields
from exo_drake.experiments.protocol.options import DEFAULT_NOISE_NM
from exo_drake.experiments.batch.tune import (MASSES, TuneConfig, TuneError,
                                              run_tune)
from exo_drake.runs.warning_log import LOG_NAME, captured_warnings
from exo_drake.runs.workers import cap_jobs
from exo_drake.runs.run_folder import RunFolder, RunFolderError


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
    own = trial_fields("tune", args)
    cfg = TuneConfig(
        masses=tuple(args.masses or MASSES),
        subjects=tuple(s.strip() for s in args.subjects.split(",") if s.strip()),
        lowest=args.lowest, steps=args.steps, margin=args.margin,
        **own,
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
                result = run_tune(cfg, args.out, overwrite=args.overwrite,
                                  checked=True)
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

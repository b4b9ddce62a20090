"""`exo-drake sweep`: trials over a grid or a random sample of scenario or
exo-parameter fields, on Dask, into one table (exo_drake.experiments.batch.sweep)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exo_drake.cli.flags import command_text, progress_wanted
from exo_drake.cli.resolve import trial_fields
from exo_drake.experiments.batch.protocol_sweep import (plan_protocol_sweep,
                                                        run_protocol_sweep)
from exo_drake.experiments.batch.sweep import (SweepConfig, SweepError,
                                               plan_sweep, run_sweep)
from exo_drake.experiments.protocol.options import DEFAULT_NOISE_NM
from exo_drake.runs.run_folder import RunFolder, RunFolderError
from exo_drake.runs.warning_log import LOG_NAME, captured_warnings
from exo_drake.runs.workers import cap_jobs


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
    own = trial_fields("sweep", args)
    cfg = SweepConfig(
        grid=tuple(args.grid), random=tuple(args.random), samples=args.samples,
        seed=args.seed, seeds=args.seeds, overrides=tuple(args.overrides),
        controller=args.controller, mode=args.mode, **own,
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

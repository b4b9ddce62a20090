"""`exo-drake experiment`: the paper's experiments in simulation, in parallel,
with one report (exo_drake.experiments.protocol.experiment)."""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import sys
from pathlib import Path

from exo_drake.cli.flags import one_line, progress_wanted
from exo_drake.cli.resolve import trial_fields
from exo_drake.config.params import ParamError, load_params
from exo_drake.experiments.friction.chirp import AMPLITUDES, CHIRP_T
from exo_drake.experiments.friction.identification import identify_friction
from exo_drake.experiments.friction.corc_log import CorcSummary
from exo_drake.experiments.friction.log import (FrictionLogError,
                                                load_friction_log)
from exo_drake.experiments.protocol.options import (PROTOCOL_CONDITIONS,
                                                    DEFAULT_DURATION_S,
                                                    DEFAULT_NOISE_NM,
                                                    ExperimentConfig,
                                                    ExperimentError)
from exo_drake.experiments.protocol.experiment import (REPORT_FILES,
                                                       format_command,
                                                       plan_friction,
                                                       plan_trials,
                                                       run_planned,
                                                       resume_trials)
from exo_drake.experiments.protocol.report import write_report
from exo_drake.experiments.protocol.tasks import REPLAY_FILE
from exo_drake.hardware.x2.config import load_x2_config
from exo_drake.runs.run_folder import RunFolder, RunFolderError
from exo_drake.runs.warning_log import LOG_NAME, captured_warnings


def trials_planned(args: argparse.Namespace) -> bool:
    """Whether the flags ask for walking trials (transparency, haptic)."""
    return any(e != "friction" for e in args.experiment)


def command_line(args: argparse.Namespace) -> list[str]:
    """The flags of ``args`` as an ``exo-drake experiment`` argv (recorded
    in the report, so a report says how to reproduce it)."""
    argv = ["experiment", *args.experiment, "--out", str(args.out)]
    duration = DEFAULT_DURATION_S if args.duration is None else args.duration
    if trials_planned(args) and args.conditions is not None:
        argv += ["--conditions", ",".join(args.conditions)]
    if trials_planned(args):  # friction alone: no walking trial to describe
        argv += ["--subjects", str(args.subjects), "--trials",
                 str(args.trials), "--duration", f"{duration:g}",
                 "--seed", str(args.seed)]
    if args.jobs is not None:
        argv += ["--jobs", str(args.jobs)]
    if args.scheduler:
        argv += ["--scheduler", args.scheduler]
    if trials_planned(args):
        if args.noise is not None:
            argv += ["--noise", f"{args.noise:g}"]
        if args.statistics != "trial":
            argv += ["--statistics", args.statistics]
    if args.scenario:  # (friction too: the scenario names the params file)
        argv += ["--scenario", args.scenario]
    for o in args.overrides:
        argv += ["--set", o]
    if trials_planned(args):
        if args.discard is not None:
            argv += ["--discard", f"{args.discard:g}"]
    if args.friction_amplitudes is not None:
        argv += ["--friction-amplitudes",
                 ",".join(f"{a:g}" for a in args.friction_amplitudes)]
    if args.friction_period is not None:
        argv += ["--friction-period", f"{args.friction_period:g}"]
    if args.report_only:
        argv += ["--report-only"]
    if args.record:
        argv += ["--record"]
    return argv


def build_config(args: argparse.Namespace):
    names = list(args.experiment)
    exps = (("transparency", "haptic", "friction") if "all" in names
            else tuple(dict.fromkeys(names)))
    cfg = ExperimentConfig(
        experiments=exps,
        conditions=(PROTOCOL_CONDITIONS if args.conditions is None
                    else tuple(args.conditions)),
        subjects=args.subjects, trials=args.trials,
        duration=args.duration, jobs=args.jobs, seed=args.seed,
        overrides=tuple(args.overrides), scenario_file=args.scenario,
        discard_s=args.discard,
        friction_amplitudes=(args.friction_amplitudes
                             if args.friction_amplitudes is not None else AMPLITUDES),
        friction_period=(args.friction_period
                         if args.friction_period is not None else CHIRP_T),
        progress=progress_wanted(args),
        noise=DEFAULT_NOISE_NM if args.noise is None else args.noise,
        statistics=args.statistics, scheduler=args.scheduler,
        record=args.record and not args.report_only,
        command=format_command(command_line(args)))
    return cfg.validate()


def printable_report(text: str) -> str:
    """report.md without the figure links (the tables and notes)."""
    out, skip = [], False
    for line in text.split("\n"):
        if line.startswith("## "):
            skip = line.strip() == "## Figures"
        if not skip:
            out.append(line)
    return "\n".join(out).rstrip() + "\n"


def _original_command(out) -> str:
    try:
        return json.loads((Path(out) / "results.json").read_text())["run"]["command"] \
            or "(unknown)"
    except (OSError, ValueError, KeyError, TypeError):
        return "(unknown)"


def _claim(out, *, overwrite: bool, files):
    """The experiment folder, locked (RunFolder); ``None`` after printing a
    one-line error."""
    try:
        return RunFolder(out, overwrite=overwrite, files=files).claim()
    except RunFolderError as e:
        print(f"exo-drake experiment: error: --out {e}", file=sys.stderr)
        return None


def run_from_log(args: argparse.Namespace) -> int:
    """``experiment friction --from-log FILE``: Table III of a user's
    recording (experiments/friction/log.py), no simulation."""
    def fail(msg: str) -> int:
        print(f"exo-drake experiment: error: {msg}", file=sys.stderr)
        return 2

    if list(args.experiment) != ["friction"]:
        return fail("--from-log: only with `experiment friction` (the "
                    f"recording is a friction chirp), got {args.experiment}")
    try:
        params = load_params(args.params)
    except (ParamError, OSError) as e:
        return fail(f"--params: {e}")
    try:
        x2 = load_x2_config(args.x2_config) if args.x2_config else None
    except ParamError as e:
        return fail(one_line(str(e)))
    try:
        data, summary = load_friction_log(args.from_log, x2_config=x2)
    except (FrictionLogError, FileNotFoundError) as e:
        return fail(f"--from-log: {e}")
    if isinstance(summary, CorcSummary):
        print(f"{args.from_log}: {summary.describe(len(data.t))}",
              file=sys.stderr)
    elif summary is not None:
        print(f"{args.from_log}: {summary.statuses} status and "
              f"{summary.commands} command messages, {len(data.t)} paired "
              f"samples in {summary.segments} segment(s); "
              f"{summary.rejected} rejected, {summary.unanswered} without a "
              f"command, {summary.skipped_regions} corrupt region(s) "
              f"({summary.skipped_bytes} bytes) skipped", file=sys.stderr)
    try:
        result = identify_friction(data, params, force=args.force)
    except ValueError as e:
        return fail(f"--from-log: {e}")
    for w in result.warnings:
        print(f"exo-drake experiment: WARNING (--force): {w}", file=sys.stderr)
    folder = _claim(args.out, overwrite=args.overwrite, files=REPORT_FILES)
    if folder is None:
        return 2
    try:
        out = write_report(args.out, [], friction=result, friction_truth=None,
                           title=f"exo_drake friction identification: "
                                 f"{args.from_log}")
    except RunFolderError as e:
        return fail(str(e))
    finally:
        folder.release()
    report = Path(args.out) / out["files"]["report"]
    print(printable_report(report.read_text()))
    print(f"report: {report}")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.from_log:
        return run_from_log(args)
    if not trial_fields("experiment", args):
        args.duration = DEFAULT_DURATION_S
    for flag, used in (("--params", args.params), ("--force", args.force),
                       ("--x2-config", args.x2_config)):
        if used:
            print(f"exo-drake experiment: error: {flag}: only with --from-log "
                  "(simulated trials take the scenario's params_file; the "
                  "simulated rig is a hung-exo chirp)", file=sys.stderr)
            return 2

    try:
        cfg = build_config(args)
        trials = plan_trials(cfg, args.out, reuse=args.report_only)
        chirps = plan_friction(cfg, args.out, reuse=args.report_only)
    except ExperimentError as e:
        print(f"exo-drake experiment: error: {e}", file=sys.stderr)
        return 2
    if args.report_only:
        cfg.command = _original_command(args.out) + " (report rebuilt by: " \
            + cfg.command + ")"
    resumed = None
    if not args.overwrite and not args.report_only:
        # a rerun into the same --out runs only what is not complete
        resumed = resume_trials(trials)
        if resumed.other:
            print(f"exo-drake experiment: error: --out {args.out}: "
                  f"{len(resumed.other)} trial folder(s) hold a run of "
                  f"another scenario (e.g. {resumed.other[0]}: other flags "
                  "than this command's); the same flags resume the "
                  "experiment, --overwrite replaces them, or choose another "
                  "--out", file=sys.stderr)
            return 2
        trials = resumed.trials
    if args.overwrite and not args.report_only:
        trials = [dc.replace(t, overwrite=True) for t in trials]
    # --report-only rewrites the report of the run it re-analyses, and so
    # does a resumed run (the report of a folder with no trial of this
    # command is not replaced)
    resuming = resumed is not None and (resumed.complete or resumed.partial)
    folder = _claim(args.out, overwrite=(args.overwrite or args.report_only
                                         or bool(resuming)),
                    files=REPORT_FILES)
    if folder is None:
        return 2
    for note in cfg.notes():
        print(f"note: {note}", file=sys.stderr)
    where = (f"the Dask cluster at {cfg.scheduler}" if cfg.scheduler else
             f"{min(cfg.n_jobs, max(1, len(trials) + len(chirps)))} local "
             "worker(s)")
    if resuming:
        print(f"resuming {args.out}: {resumed.complete} trial(s) complete "
              f"there are analysed from their run folders, "
              f"{resumed.partial} unfinished one(s) run again",
              file=sys.stderr)
    print(f"{len(trials)} trial(s) and {len(chirps)} friction chirp(s) on "
          f"{where} -> {args.out}", file=sys.stderr)
    try:
        with captured_warnings(Path(args.out) / LOG_NAME) as caught:
            result = run_planned(args.out, trials, chirps, jobs=cfg.n_jobs,
                                 scheduler=cfg.scheduler,
                                 progress=cfg.progress, config=cfg)
    finally:
        folder.release()
    if caught.total:
        print(f"exo-drake experiment: {caught.summary()}", file=sys.stderr)
    print(printable_report(result.report_path.read_text()))
    for t in trials:
        replay = Path(t.out_dir) / REPLAY_FILE
        if t.record and replay.is_file():
            print(f"Meshcat replay of {t.key}: {replay}")
    print(f"report: {result.report_path}")
    if result.interrupted:
        return 130
    return 1 if result.failed else 0

"""`exo-drake experiment`: the paper's experiments in simulation, in parallel,
with one report (exo_drake.experiments.protocol.experiment)."""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import sys
from pathlib import Path

from exo_drake.runs.warning_log import LOG_NAME, captured_warnings
from exo_drake.cli.flags import add_progress_flags, one_line, progress_wanted
from exo_drake.experiments.protocol.experiment import (DEFAULT_NOISE_NM,
                                                       REPORT_FILES,
                                                       ExperimentConfig,
                                                       ExperimentError,
                                                       format_command,
                                                       plan_friction,
                                                       plan_trials,
                                                       run_planned,
                                                       resume_trials)
from exo_drake.experiments.friction.identification import (AMPLITUDES, CHIRP_T,
                                                           CSV_COLUMNS_DOC,
                                                           identify_friction)
from exo_drake.experiments.friction.corc_log import CorcSummary
from exo_drake.experiments.friction.log import (FrictionLogError,
                                                load_friction_log)
from exo_drake.experiments.protocol.report import write_report
from exo_drake.experiments.protocol.tasks import REPLAY_FILE
from exo_drake.config.params import ParamError, load_params
from exo_drake.hardware.x2.config import load_x2_config
from exo_drake.runs.run_folder import RunFolder, RunFolderError

HELP = ("run the paper's experiments (transparency, haptic rendering, friction "
        "identification) and write report.md, results.json and figures")

CHOICES = ("transparency", "haptic", "friction", "all")


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, e.g. 7.5,10,12.5,15; got {text!r}")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = ("friction --from-log FILE.csv, the columns:\n"
                + CSV_COLUMNS_DOC
                + "A CSV whose header has CORC's columns (time, "
                  "JointPositions_1..4, JointVelocities_1..4, "
                  "DesiredJointTorques_1..4; BackPackAngle, "
                  "GroundReactionForces_1..2 if present) is read as CORC's "
                  "own X2 log (docs/x2.md).\n")
    p.add_argument("experiment", nargs="+", choices=CHOICES,
                   help="which protocol(s): transparency (Table VI), haptic "
                        "(Table VIII), friction (Table III) or all")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: report.md, results.json, fig*.png and "
                        "trials/<experiment>/<condition>/<subject>/trial<k>/")
    p.add_argument("--subjects", type=int, default=3, metavar="N",
                   help="1..3 simulated subjects, in the order mean, light, "
                        "heavy (models/subjects.yaml; default 3)")
    p.add_argument("--trials", type=int, default=3, metavar="N",
                   help="trials per condition and subject, >= 1 (default 3)")
    p.add_argument("--duration", type=float, default=65.0, metavar="S",
                   help="seconds per trial (default 65 as Section IV-A; the "
                        "first 5 s are discarded; trials shorter than 10 s "
                        "discard only the first 1 s)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="parallel worker processes, >= 1 (default: all cores; "
                        "capped by the cores and the available memory): the "
                        "size of the local Dask cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the trials on an existing Dask cluster, e.g. "
                        "tcp://10.0.0.5:8786 (docs/sweeps.md; --jobs is then "
                        "the cluster's business); default: a local cluster")
    p.add_argument("--noise", type=float, default=None, metavar="NM",
                   help="strain-gauge noise std of every trial, seeded per "
                        "trial so that trials differ (default 0.1 Nm; 0: "
                        "noiseless, identical trials, no test)")
    p.add_argument("--statistics", choices=("trial", "cycle"), default="trial",
                   help="sample unit of the ANOVA and Tukey tests: per-trial "
                        "means (default) or every cycle pooled as in the "
                        "paper (pseudo-replication)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="base seed; each trial's seed is derived from it "
                        "(default 0)")
    p.add_argument("--scenario", metavar="FILE",
                   help="base scenario YAML (default models/scenarios/default.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="scenario override for every trial, e.g. --set "
                        "sensors.torque_noise_std=0.2 (repeatable)")
    p.add_argument("--discard", type=float, default=None, metavar="S",
                   help="seconds discarded at the start of each trial "
                        "(default 5, or 1 for trials shorter than 10 s)")
    p.add_argument("--friction-amplitudes", type=_floats, default=None,
                   metavar="A,B,..", help="chirp amplitudes [Nm] (default "
                                          "7.5,10,12.5,15 as Section II-C)")
    p.add_argument("--friction-period", type=float, default=None, metavar="T",
                   help="chirp length T of eq. 12 [s] (default 60)")
    p.add_argument("--report-only", action="store_true",
                   help="simulate nothing: re-analyse the run folders already "
                        "under --out (same flags as the run) and rewrite the "
                        "report, e.g. after a change to the analysis")
    add_progress_flags(p)
    p.add_argument("--record", action="store_true",
                   help="save one trial's Meshcat replay (the first WECC "
                        "trial of the first subject): trials/.../replay.html")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the report and the trials already in --out "
                        "(refused otherwise)")
    p.add_argument("--from-log", metavar="FILE",
                   help="friction only: identify c0, c1 (eq. 14) from your own "
                        "recording of the hung exo instead of simulating the "
                        "rig -- a CSV with the documented columns, CORC's own "
                        "X2 CSV log (spdlogs/<robot>/*.csv, read by its "
                        "header) or an LCM log of EXO_STATUS and EXO_COMMAND "
                        "(lcm-logger)")
    p.add_argument("--x2-config", metavar="FILE",
                   help="with --from-log of a CORC log: the X2 network config "
                        "whose conventions give the signs and offsets "
                        "(default models/x2_can.yaml)")
    p.add_argument("--params", metavar="FILE",
                   help="with --from-log: the exo's parameter YAML (link "
                        "lengths, inertias; default models/x2_params.yaml)")
    p.add_argument("--force", action="store_true",
                   help="with --from-log: identify even a recording that is "
                        "not a hung-exo chirp or gives implausible "
                        "coefficients, with a loud warning")


def trials_planned(args: argparse.Namespace) -> bool:
    """Whether the flags ask for walking trials (transparency, haptic)."""
    return any(e != "friction" for e in args.experiment)


def command_line(args: argparse.Namespace) -> list[str]:
    """The flags of ``args`` as an ``exo-drake experiment`` argv (recorded
    in the report, so a report says how to reproduce it)."""
    argv = ["experiment", *args.experiment, "--out", str(args.out)]
    if trials_planned(args):  # friction alone: no walking trial to describe
        argv += ["--subjects", str(args.subjects), "--trials",
                 str(args.trials), "--duration", f"{args.duration:g}",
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
        experiments=exps, subjects=args.subjects, trials=args.trials,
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

"""The paper's experiments in simulation (Sections II-C and IV): protocols,
parallel trials, one report.

:data:`PROTOCOLS`: ``"transparency"`` (Table VI: no-drive, simplified,
WECC), ``"haptic"`` (Table VIII: simplified, WECC in ``mode: haptic``),
``"friction"`` (Table III: the hanging rig's eq. 12 chirps, identified).
Each trial is a :class:`~exo_drake.experiments.protocol.tasks.TrialSpec` (a
resolved scenario and its run folder
``OUT/trials/<experiment>/<condition>/<subject>/trial<k>/``); trials and
chirps run on Dask (:func:`~exo_drake.experiments.protocol.tasks.run_task`),
each worker returning a small ``TrialResult`` (plain rows and arrays: a
worker imports no analysis stack); the main process builds the tables
(``TrialAnalysis``) and writes one report with every task's status (a
crashed trial is reported, never dropped). Ctrl-C stops the runs and still reports the
finished ones. Seeds (:func:`trial_seed`) drive only the gauge noise
(``ExperimentConfig.noise``, 0.1 Nm). Details: docs/architecture.md,
"Experiments and analysis".
"""

from __future__ import annotations

import dataclasses as dc
import json
import os
import shlex
import time
import traceback
import zlib
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from exo_drake.runs.cluster import TaskResult, dask_client, run_tasks
from exo_drake.experiments.friction.identification import (FrictionResult,
                                                           identify_friction)
from exo_drake.experiments.friction.csv_log import save_friction_csv
from exo_drake.experiments.protocol.report import _jsonable, write_report
from exo_drake.experiments.protocol.tasks import (FrictionSpec, TaskOutcome,
                                                  TrialSpec, cancelled_outcome,
                                                  run_task)
from exo_drake.experiments.protocol.trial_analysis import TrialAnalysis
from exo_drake.config.params import ParamError, load_params
from exo_drake.runs.run_folder import resume_state, write_text
from exo_drake.config.scenario import (DEFAULT_SCENARIO_FILE, ScenarioError,
                                       load_scenario, scenario_to_yaml)
from exo_drake.experiments.protocol.options import (EXPERIMENTS, PROTOCOLS,
                                                    SUBJECT_ORDER,
                                                    ExperimentConfig,
                                                    ExperimentError)

def trial_seed(base: int, experiment: str, condition: str, subject: str,
               trial: int) -> int:
    """A reproducible, independent 32-bit seed per trial."""
    key = zlib.crc32(f"{experiment}/{condition}/{subject}/{trial}".encode())
    return int(np.random.SeedSequence([int(base), key]).generate_state(1)[0])


def plan_trials(config: ExperimentConfig, out_dir: str | Path, *,
                reuse: bool = False) -> list[TrialSpec]:
    """Every walking trial of ``config`` (validated scenarios), in the order
    they are submitted: trial-major, so a run cut short has every
    condition and subject of its first trials. ``reuse``: analyse the run
    folders already under ``out_dir`` instead of simulating. Precondition:
    ``config`` checked (:meth:`ExperimentConfig.validate`)."""
    out = Path(out_dir)
    subjects = SUBJECT_ORDER[:config.subjects]
    specs: list[TrialSpec] = []
    checked_params: set[str] = set()
    for k in range(1, config.trials + 1):
        for subject in subjects:
            for exp in config.experiments:
                for cond, cond_over in PROTOCOLS.get(exp, {}).items():
                    if cond not in config.conditions:
                        continue
                    seed = trial_seed(config.seed, exp, cond, subject, k)
                    # the --set items after the condition: they refine
                    # it (controller.form=diagram) in every condition
                    over = [f"subject={subject}",
                            f"sensors.torque_noise_std={float(config.noise)!r}",
                            *cond_over, *config.overrides,
                            f"duration={float(config.duration)!r}", f"seed={seed}"]
                    try:
                        sc = load_scenario(config.scenario_file or
                                                   DEFAULT_SCENARIO_FILE, over)
                    except ScenarioError as e:
                        raise ExperimentError(f"--scenario/--set: {e}") from e
                    if sc.params_file not in checked_params:
                        try:
                            load_params(sc.params_file or None)
                        except ParamError as e:
                            raise ExperimentError(f"params_file: {e}") from e
                        checked_params.add(sc.params_file)
                    d = out / "trials" / exp / cond / subject / f"trial{k}"
                    specs.append(TrialSpec(exp, cond, subject, k, sc, str(d),
                                           config.discard_for(sc.duration),
                                           reuse))
    if config.record and not reuse and specs:
        # one replay: the first trial of the paper's WECC (else the last
        # condition) of the first experiment, first subject
        first = [s for s in specs if s.trial == 1 and s.subject == subjects[0]
                 and s.experiment == specs[0].experiment]
        wecc = [s for s in first if s.condition == "wecc"]
        (wecc or first)[-1].record = True
    return specs


def plan_friction(config: ExperimentConfig, out_dir: str | Path | None = None, *,
                  reuse: bool = False) -> list[FrictionSpec]:
    """One chirp task per leg and amplitude (empty unless "friction");
    ``reuse``: read them back from ``out_dir/trials/friction/chirp_<leg>.csv``.
    Precondition: ``config`` checked."""
    if "friction" not in config.experiments:
        return []
    pf = _params_file(config)
    fdir = Path(out_dir or ".") / "trials" / "friction"
    return [FrictionSpec(leg, i, a, float(config.friction_period), pf,
                         str(fdir / f"chirp_{leg}.csv") if reuse else "")
            for leg in config.friction_legs
            for i, a in enumerate(config.friction_amplitudes)]


def _params_file(config: ExperimentConfig) -> str:
    try:
        sc = load_scenario(config.scenario_file or DEFAULT_SCENARIO_FILE,
                                   list(config.overrides))
    except ScenarioError as e:
        raise ExperimentError(f"--scenario/--set: {e}") from e
    return sc.params_file


REPORT_FILES = ("report.md", "results.json")


@dc.dataclass
class Resume:
    """What a rerun into an ``--out`` found (:func:`resume_trials`)."""

    trials: list            # the TrialSpecs, each set to reuse or rerun
    complete: int = 0       # complete runs of the planned scenario: reused
    partial: int = 0        # runs of it that did not finish: run again
    other: list = dc.field(default_factory=list)  # folders of other runs


def resume_trials(trials: Sequence[TrialSpec]) -> Resume:
    """Each planned trial against what its run folder holds
    (:func:`~exo_drake.runs.run_folder.resume_state`): a complete run of
    the same scenario is analysed from the folder instead of being run
    (``reuse``), one that did not finish is run again (``overwrite``), an
    empty folder is run; a run of another scenario is listed in ``other``
    (the caller refuses: different flags into the same ``--out``). So a
    rerun of a killed experiment runs only the trials that are not complete
    and reports what an uninterrupted run reports."""
    out = Resume([])
    for t in trials:
        state = resume_state(t.out_dir, scenario_to_yaml(t.scenario))
        if state == "complete":
            out.complete += 1
            t = dc.replace(t, reuse=True)
        elif state == "partial":
            out.partial += 1
            t = dc.replace(t, overwrite=True)
        elif state == "other":
            out.other.append(t.out_dir)
        out.trials.append(t)
    return out


# -- main side -----------------------------------------------------------------
def execute(tasks: Sequence[TrialSpec | FrictionSpec], *, jobs: int,
            scheduler: str | None = None, log_dir: str | Path,
            progress: bool = True, grace_s: float = 60.0
            ) -> tuple[dict[str, TaskOutcome], bool]:
    """Run ``tasks`` on Dask (:mod:`exo_drake.runs.cluster`: a local
    cluster of ``jobs`` workers, or ``scheduler``). Returns ({task key:
    outcome} for every task, interrupted); Dask's logs go to ``log_dir``."""
    if not tasks:
        return {}, False
    with dask_client(jobs=max(1, min(jobs, len(tasks))), scheduler=scheduler,
                     log_dir=log_dir) as client:
        results, interrupted = run_tasks(
            client, tasks, run_task, key=lambda t: t.key, progress=progress,
            desc="experiment", grace_s=grace_s,
            status_of=lambda r: getattr(r.value, "status", r.status))
    by_key = {t.key: t for t in tasks}
    return {k: outcome_of(r, by_key[k]) for k, r in results.items()}, interrupted


def outcome_of(r: TaskResult, task) -> TaskOutcome:
    """The :class:`TaskOutcome` of a task's Dask result."""
    if r.status == "ok":
        return r.value
    if r.status == "cancelled":
        return cancelled_outcome(task)
    sc = getattr(task, "scenario", None)
    return TaskOutcome(task.key, r.status, error=r.error,
                       traceback=r.traceback,
                       out_dir=getattr(task, "out_dir", None),
                       seed=sc.seed if sc is not None else None)



@dc.dataclass
class ExperimentResult:
    """What :func:`run_experiment` produced."""

    out_dir: Path
    results: dict                 # results.json content
    outcomes: dict[str, TaskOutcome]
    interrupted: bool
    analyses: list                # TrialAnalysis of the finished trials
    friction: Any = None          # FrictionResult or None

    @property
    def failed(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes.values() if o.status == "error"]

    @property
    def report_path(self) -> Path:
        return self.out_dir / "report.md"


def identify_from_chirps(outcomes: Sequence[TaskOutcome],
                         specs: Sequence[FrictionSpec], params, out_dir=None):
    """Join each leg's finished chirps (in amplitude order, consecutive
    segments as :func:`~exo_drake.experiments.friction.rig.simulate_hanging_chirp` does) and
    identify its hip and knee. Returns (FrictionResult or None, notes)."""
    by_key = {o.key: o for o in outcomes}
    fits, notes, res = {}, [], None
    for leg in dict.fromkeys(s.leg for s in specs):
        data, t_off = None, 0.0
        for s in sorted((s for s in specs if s.leg == leg), key=lambda s: s.index):
            o = by_key.get(s.key)
            if o is None or o.status != "ok":
                notes.append(f"{s.key}: {o.status if o else 'missing'}")
                continue
            part = o.analysis
            part = dc.replace(part, t=part.t - part.t[0] + t_off)
            data = part if data is None else data.concatenate(part)
            t_off = float(data.t[-1]) + params.control_period
        if data is None:
            continue
        if out_dir is not None and not any(s.reuse_csv for s in specs):
            d = Path(out_dir) / "trials" / "friction"
            d.mkdir(parents=True, exist_ok=True)
            save_friction_csv(d / f"chirp_{leg}.csv", data)
        res = identify_friction(data, params)
        fits.update(res.fits)
    if res is None:
        return None, notes
    return FrictionResult(fits, res.include_rotor, res.cutoff_hz,
                          res.filtering), notes


def run_experiment(config: ExperimentConfig, out_dir: str | Path) -> ExperimentResult:
    """Plan, run in parallel and report (see module doc)."""
    config.validate()
    out = Path(out_dir)
    trials = plan_trials(config, out)
    chirps = plan_friction(config)
    return run_planned(out, trials, chirps, jobs=config.n_jobs,
                       scheduler=config.scheduler, progress=config.progress,
                       config=config)


def run_planned(out_dir: str | Path, trials: Sequence[TrialSpec],
                chirps: Sequence[FrictionSpec] = (), *, jobs: int = 1,
                scheduler: str | None = None, progress: bool = False,
                config: ExperimentConfig | None = None) -> ExperimentResult:
    """Run given tasks and write the report (``run_experiment`` without the
    planning; tests use it to inject a trial that crashes)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    outcomes, interrupted = execute([*trials, *chirps], jobs=jobs,
                                    scheduler=scheduler, log_dir=out,
                                    progress=progress)
    wall = time.perf_counter() - t0
    analyses = [TrialAnalysis.from_result(outcomes[s.key].analysis)
                for s in trials if outcomes[s.key].status == "ok"]
    friction, truth, fnotes = None, None, []
    if chirps:
        truth = load_params(chirps[0].params_file or None)
        try:
            friction, fnotes = identify_from_chirps(
                [outcomes[s.key] for s in chirps], chirps, truth, out)
        except Exception as e:
            fnotes.append(f"identification failed: {type(e).__name__}: {e}")
    exps = sorted({s.experiment for s in trials} | ({"friction"} if chirps else set()),
                  key=EXPERIMENTS.index)
    title = "exo_drake experiments: " + ", ".join(exps) if exps else "exo_drake experiments"
    try:
        res = write_report(out, analyses, friction=friction,
                           friction_truth=truth, title=title,
                           statistics=config.statistics if config else "trial")
    except Exception as e:  # the trials ran: keep their status, say why
        res = {"report_error": f"{type(e).__name__}: {e}",
               "report_traceback": traceback.format_exc()}
        write_text(out / "report.md",
            f"# {title}\n\n**The report could not be built ({type(e).__name__}: "
            f"{e}); the trials' run folders are listed below and "
            "`--report-only` rebuilds it (traceback in results.json).**\n")
    res = _add_run_status(out, res, trials, chirps, outcomes, interrupted,
                          wall, jobs, config, fnotes)
    return ExperimentResult(out, res, outcomes, interrupted, analyses, friction)


def _add_run_status(out: Path, res: dict, trials, chirps, outcomes, interrupted,
                    wall, jobs, config, fnotes) -> dict:
    """Add every task's status to results.json and report.md."""
    rows = [outcomes[t.key].row() for t in [*trials, *chirps]]
    for t, r in zip(trials, rows):
        r.update(experiment=t.experiment, condition=t.condition,
                 subject=t.subject, trial=t.trial,
                 duration_s=float(t.scenario.duration), discard_s=t.discard_s)
    failed = [outcomes[t.key] for t in [*trials, *chirps]
              if outcomes[t.key].status == "error"]
    run = {"interrupted": bool(interrupted), "wall_time_s": round(wall, 1),
           "jobs": int(jobs), "command": config.command if config else "",
           "config": _config_dict(config) if config else None,
           "n_tasks": len(rows),
           "n_ok": sum(r["status"] == "ok" for r in rows),
           "n_failed": len(failed),
           "friction_notes": fnotes}
    res["run"] = run
    res["tasks"] = rows
    res["failed"] = [{"task": o.key, "error": o.error, "traceback": o.traceback}
                     for o in failed]
    write_text(out / "results.json", json.dumps(_jsonable(res), indent=1,
                                                 allow_nan=False))
    md = (out / "report.md").read_text().split("\n")
    head = []
    if config and config.command:
        head += [f"Command: `{config.command}`", ""]
    head += [f"{run['n_ok']} of {run['n_tasks']} tasks finished in "
             f"{wall / 60:.1f} min with {jobs} parallel job(s)."]
    if interrupted:
        head += ["", "**Interrupted (Ctrl-C or SIGTERM): the tables hold only the trials "
                 "that finished; see Runs.**"]
    if failed:
        head += ["", f"**{len(failed)} task(s) FAILED and are not in the "
                 "tables: " + "; ".join(f"`{o.key}`: {o.error}" for o in failed)
                 + "** (tracebacks in results.json → failed)."]
    if fnotes:
        head += ["", "Friction identification: " + "; ".join(fnotes) + "."]
    md[1:1] = [""] + head
    md += ["## Runs", "",
           "| task | status | cycles | seed | wall [s] | real-time factor | run folder / error |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        where = (r["error"] or "–") if r["status"] != "ok" else (
            os.path.relpath(r["out_dir"], out) if r["out_dir"] else "–")
        rtf = r["realtime_factor"]
        md.append(f"| {r['task']} | {r['status']} | "
                  f"{'–' if r['n_cycles'] is None else r['n_cycles']} | "
                  f"{'–' if r['seed'] is None else r['seed']} | {r['wall_time_s']:.1f} | "
                  f"{'–' if rtf is None else f'{rtf:.2f}'} | {where} |")
    md.append("")
    write_text(out / "report.md", "\n".join(md))
    return res


def _config_dict(config: ExperimentConfig) -> dict:
    d = dc.asdict(config)
    d["jobs"] = config.n_jobs
    return d


def format_command(argv: Sequence[str]) -> str:
    return "exo-drake " + " ".join(shlex.quote(a) for a in argv)

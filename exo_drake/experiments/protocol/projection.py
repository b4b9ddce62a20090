"""The paper's protocol's wall time on this machine, projected from short
measured tasks (``exo-drake bench``).

The protocol is ``exo-drake experiment all`` with its defaults: the tasks
:func:`~exo_drake.experiments.protocol.experiment.plan_trials` and
:func:`~exo_drake.experiments.protocol.experiment.plan_friction` make for
it (3 subjects x 3 trials of 65 s in each of the seven conditions: the
five of Section IV and the closed-chain WECC in both experiments; and the
friction chirps of both legs). One task of each
condition, shortened to ``trial_duration``, and one chirp of
``chirp_period`` run as the protocol runs its tasks: the worker's own
:func:`~exo_drake.experiments.protocol.tasks.run_task` (simulation, run
folder, per-trial analysis) on a local Dask cluster of the protocol's
``workers`` processes, as many tasks at once, so each is measured sharing
the machine's cores as the protocol's do:

* a walking trial costs its overhead (its wall time less the simulated time
  over its real-time factor: build, analysis, run folder) plus the full
  trial's simulated time over that real-time factor;
* a chirp costs its measured wall time scaled by the full period over the
  measured one (its build included: an upper bound);
* the tasks share ``workers`` processes: projected = their sum / workers,
  with the kernels warm in the cache (a cold cache adds one compilation,
  ``exo-drake bench``'s compile row; the cluster's start is not counted).

Beside it, from the same measurements, the paper's protocol alone: the
plan of ``exo-drake experiment all --conditions no-drive,simplified,wecc``
(its five conditions, 45 trials, and the same chirps; no closed chain).
"""

from __future__ import annotations

import dataclasses as dc
import tempfile
from typing import Callable, Mapping, Sequence

from exo_drake.experiments.protocol.experiment import (plan_friction,
                                                       plan_trials)
from exo_drake.experiments.protocol.options import (PROTOCOL_CONDITIONS,
                                                    PAPER_CONDITIONS,
                                                    ExperimentConfig)
from exo_drake.experiments.protocol.tasks import TrialSpec, run_task
from exo_drake.runs.cluster import dask_client, run_tasks


class ProjectionError(RuntimeError):
    """A measured task did not finish (its error is in the message)."""


def protocol_config(conditions=PROTOCOL_CONDITIONS) -> ExperimentConfig:
    """The protocol as ``exo-drake experiment all`` runs it by default
    (``conditions``: as ``--conditions``)."""
    return ExperimentConfig(experiments=("transparency", "haptic",
                                         "friction"),
                            conditions=tuple(conditions)).validate()


def projected(trials: Sequence[TrialSpec], n_chirps: int, *,
              trial_s: Mapping[str, float], chirp_s: float,
              workers: int) -> dict:
    """``{"projected_s", "serial_s", "trials", "chirps"}`` of planned
    ``trials`` and ``n_chirps`` chirps: each trial costs ``trial_s`` of its
    ``"<experiment>/<condition>"``, each chirp ``chirp_s``; the sum shared
    by ``workers`` (module docstring)."""
    serial = (sum(trial_s[f"{s.experiment}/{s.condition}"] for s in trials)
              + chirp_s * n_chirps)
    return {"projected_s": serial / workers, "serial_s": serial,
            "trials": len(trials), "chirps": int(n_chirps)}


def project_protocol(*, trial_duration: float, chirp_period: float,
                     log: Callable[[str], None] = print) -> dict:
    """Projected wall time of :func:`protocol_config` (module docstring):
    ``{"projected_s", "serial_s", "workers", "trials", "chirps",
    "conditions": {"<experiment>/<condition>": {"realtime_factor",
    "overhead_s", "trial_s"}}, "chirp_s", "paper"}``; ``"paper"``: the
    :func:`projected` of the paper's protocol alone
    (``PAPER_CONDITIONS``)."""
    full = protocol_config()
    short = dc.replace(full, duration=float(trial_duration),
                       friction_period=float(chirp_period),
                       discard_s=0.0).validate()
    with tempfile.TemporaryDirectory() as tmp:
        planned = plan_trials(full, tmp)
        chirps = plan_friction(full, tmp)
        paper = protocol_config(PAPER_CONDITIONS)
        paper_trials = plan_trials(paper, tmp)
        paper_chirps = plan_friction(paper, tmp)
        specs: dict = {}
        for spec in plan_trials(short, tmp):
            specs.setdefault(f"{spec.experiment}/{spec.condition}", spec)
        chirp_spec = plan_friction(short, tmp)[0]
        workers = full.n_jobs
        log(f"protocol projection: one {trial_duration:g} s trial of each "
            f"of {len(specs)} conditions and one {chirp_period:g} s friction "
            f"chirp, {workers} at a time on a local cluster ...")
        tasks = [*specs.values(), chirp_spec]
        with dask_client(jobs=workers, log_dir=tmp) as client:
            done, interrupted = run_tasks(client, tasks, run_task,
                                          key=lambda t: t.key,
                                          progress=False, desc="projection")
        if interrupted:
            raise KeyboardInterrupt
        outcomes = {}
        for name, task in (*specs.items(), ("friction chirp", chirp_spec)):
            res = done[task.key]
            out = res.value if res.status == "ok" else None
            if out is None or out.status != "ok":
                why = (f"{out.status}: {out.error}" if out is not None
                       else f"{res.status}: {res.error}")
                raise ProjectionError(f"{name}: {why}")
            outcomes[name] = out
        chirp = outcomes.pop("friction chirp")
        measured = {}
        for key, out in outcomes.items():
            if not out.realtime_factor:
                raise ProjectionError(f"{key}: no real-time factor")
            rtf = float(out.realtime_factor)
            overhead = max(out.wall_time - trial_duration / rtf, 0.0)
            measured[key] = {"realtime_factor": rtf, "overhead_s": overhead}
    for m in measured.values():
        m["trial_s"] = m["overhead_s"] + full.duration / m["realtime_factor"]
    chirp_s = chirp.wall_time * full.friction_period / float(chirp_period)
    trial_s = {k: m["trial_s"] for k, m in measured.items()}
    out = projected(planned, len(chirps), trial_s=trial_s, chirp_s=chirp_s,
                    workers=workers)
    out.update(workers=workers, conditions=measured, chirp_s=chirp_s,
               paper=dict(projected(paper_trials, len(paper_chirps),
                                    trial_s=trial_s, chirp_s=chirp_s,
                                    workers=workers),
                          conditions=list(paper.conditions)))
    return out

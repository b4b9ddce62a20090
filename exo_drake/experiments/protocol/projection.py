"""The paper's protocol's wall time on this machine, projected from short
measured tasks (``exo-drake bench``).

The protocol is ``exo-drake experiment all`` with its defaults: the tasks
:func:`~exo_drake.experiments.protocol.experiment.plan_trials` and
:func:`~exo_drake.experiments.protocol.experiment.plan_friction` make for
it (3 subjects x 3 trials of 65 s in each of the seven conditions: the
five of Section IV and the closed-chain WECC in both experiments; and the
friction chirps of both legs). One task of each
condition is run here, shortened to ``trial_duration``, by the worker's own
:func:`~exo_drake.experiments.protocol.tasks.run_task` (simulation,
run folder, per-trial analysis), and one chirp of ``chirp_period``:

* a walking trial costs its overhead (its wall time less the simulated time
  over its real-time factor: build, analysis, run folder) plus the full
  trial's simulated time over that real-time factor;
* a chirp costs its measured wall time scaled by the full period over the
  measured one (its build included: an upper bound);
* the tasks share ``workers`` processes: projected = their sum / workers
  (the two cores of this machine run two trials at 1.84-2.06 times one's
  throughput, docs/performance.md), with the kernels warm in the cache (a
  cold cache adds one compilation, ``exo-drake bench``'s compile row).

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
        measured = {}
        for spec in plan_trials(short, tmp):
            key = f"{spec.experiment}/{spec.condition}"
            if key in measured:
                continue
            log(f"protocol projection: one {trial_duration:g} s trial, "
                f"{key} ...")
            out = run_task(spec)
            if out.status != "ok" or not out.realtime_factor:
                raise ProjectionError(f"{key}: {out.status}: {out.error}")
            rtf = float(out.realtime_factor)
            overhead = max(out.wall_time - trial_duration / rtf, 0.0)
            measured[key] = {"realtime_factor": rtf, "overhead_s": overhead}
        log(f"protocol projection: one {chirp_period:g} s friction chirp ...")
        chirp = run_task(plan_friction(short, tmp)[0])
        if chirp.status != "ok":
            raise ProjectionError(f"friction chirp: {chirp.status}: "
                                  f"{chirp.error}")
    for m in measured.values():
        m["trial_s"] = m["overhead_s"] + full.duration / m["realtime_factor"]
    chirp_s = chirp.wall_time * full.friction_period / float(chirp_period)
    trial_s = {k: m["trial_s"] for k, m in measured.items()}
    workers = full.n_jobs
    out = projected(planned, len(chirps), trial_s=trial_s, chirp_s=chirp_s,
                    workers=workers)
    out.update(workers=workers, conditions=measured, chirp_s=chirp_s,
               paper=dict(projected(paper_trials, len(paper_chirps),
                                    trial_s=trial_s, chirp_s=chirp_s,
                                    workers=workers),
                          conditions=list(paper.conditions)))
    return out

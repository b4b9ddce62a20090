"""The paper's protocol's wall time on this machine, projected from short
measured tasks (``exo-drake bench``).

The protocol is ``exo-drake experiment all`` with its defaults: the tasks
:func:`~exo_drake.experiments.protocol.experiment.plan_trials` and
:func:`~exo_drake.experiments.protocol.experiment.plan_friction` make for
it (3 subjects x 3 trials of 65 s in each of the seven conditions: the
five of Section IV and the closed-chain WECC in both experiments; and the
friction chirps of both legs). One task of each
condition is run here, shortened to ``trial_duration``, by the worker's own
:func:`~exo_drake.experiments.protocol.experiment.run_task` (simulation,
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
"""

from __future__ import annotations

import dataclasses as dc
import tempfile
from typing import Callable

from exo_drake.experiments.protocol.experiment import (plan_friction,
                                                       plan_trials, run_task)
from exo_drake.experiments.protocol.options import ExperimentConfig


class ProjectionError(RuntimeError):
    """A measured task did not finish (its error is in the message)."""


def protocol_config() -> ExperimentConfig:
    """The protocol as ``exo-drake experiment all`` runs it by default."""
    return ExperimentConfig(experiments=("transparency", "haptic",
                                         "friction")).validate()


def project_protocol(*, trial_duration: float, chirp_period: float,
                     log: Callable[[str], None] = print) -> dict:
    """Projected wall time of :func:`protocol_config` (module docstring):
    ``{"projected_s", "serial_s", "workers", "trials", "chirps",
    "conditions": {"<experiment>/<condition>": {"realtime_factor",
    "overhead_s", "trial_s"}}, "chirp_s"}``."""
    full = protocol_config()
    short = dc.replace(full, duration=float(trial_duration),
                       friction_period=float(chirp_period),
                       discard_s=0.0).validate()
    with tempfile.TemporaryDirectory() as tmp:
        planned = plan_trials(full, tmp)
        chirps = plan_friction(full, tmp)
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
    serial = (sum(measured[f"{s.experiment}/{s.condition}"]["trial_s"]
                  for s in planned) + chirp_s * len(chirps))
    workers = full.n_jobs
    return {"projected_s": serial / workers, "serial_s": serial,
            "workers": workers, "trials": len(planned),
            "chirps": len(chirps), "conditions": measured,
            "chirp_s": chirp_s}

"""The tasks of an experiment or sweep, as they run in a worker.

A task is a plain picklable dataclass -- :class:`TrialSpec` (a resolved
:class:`~exo_drake.config.scenario.Scenario` and its run folder) or
:class:`FrictionSpec` (one chirp of the hanging-exo rig) -- and
:func:`run_task` (:func:`run_trial` / :func:`run_friction_chirp`) builds
every Drake object from it inside the worker and returns a
:class:`TaskOutcome` holding only numbers (the
:class:`~exo_drake.experiments.protocol.trial_result.TrialResult` or
:class:`~exo_drake.experiments.friction.data.FrictionData`). This module
and what it imports are all a worker loads: no pandas, statsmodels,
matplotlib's plotting or friction identification (the main process builds
the tables, the figures and the fits). Any exception is
returned as an ``error`` outcome with its traceback; a ``KeyboardInterrupt``
(the stop of :mod:`exo_drake.runs.cluster`) as ``interrupted``, after
:func:`~exo_drake.runs.simulation.run_simulation` has written the log so far.
"""

from __future__ import annotations

import dataclasses as dc
import json
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from exo_drake.experiments.friction.csv_log import load_friction_csv
from exo_drake.experiments.friction.data import FrictionData
from exo_drake.experiments.friction.rig import (RigConfig,
                                                simulate_hanging_chirp)
from exo_drake.experiments.protocol.trial_result import (TrialMeta,
                                                         measure_trial)
from exo_drake.logs.log_schema import load_log
from exo_drake.config.params import load_params
from exo_drake.runs.run_folder import is_complete
from exo_drake.runs.simulation import is_interrupt, run_simulation
from exo_drake.station.anthropometry import make_anthropometry
from exo_drake.config.scenario import load_scenario
from exo_drake.station.assembly import fit_params

REPLAY_FILE = "replay.html"   # a recorded trial's Meshcat replay
NOISE_FIELDS = ("torque_noise_std", "imu_pitch_noise_std",
                "imu_rate_noise_std", "grf_noise_std")


# -- tasks ------------------------------------------------------------------------
@dc.dataclass
class TrialSpec:
    """One walking trial: what to simulate and where its run folder goes."""

    experiment: str
    condition: str
    subject: str
    trial: int          # 1-based
    scenario: Any       # exo_drake.config.scenario.Scenario (picklable)
    out_dir: str
    discard_s: float
    reuse: bool = False  # analyse the existing run folder, do not simulate
    overwrite: bool = False  # replace a run already in the folder
    record: bool = False     # save the trial's Meshcat replay (REPLAY_FILE)

    @property
    def key(self) -> str:
        return f"{self.experiment}/{self.condition}/{self.subject}/trial{self.trial}"


@dc.dataclass
class FrictionSpec:
    """One chirp of the hanging-exo rig (one leg, one amplitude)."""

    leg: str
    index: int          # position in the amplitude list
    amplitude: float
    period: float
    params_file: str = ""
    reuse_csv: str = ""  # --report-only: take segment ``index`` of this CSV

    @property
    def key(self) -> str:
        return f"friction/{self.leg}/A{self.amplitude:g}"


@dc.dataclass
class TaskOutcome:
    """What came back for one task (``status`` ok | error | interrupted |
    cancelled). ``analysis`` is a TrialResult (trials) or FrictionData
    (friction chirps)."""

    key: str
    status: str
    analysis: Any = None
    error: str | None = None
    traceback: str | None = None
    wall_time: float = 0.0
    realtime_factor: float | None = None
    n_cycles: int | None = None
    out_dir: str | None = None
    seed: int | None = None

    def row(self) -> dict:
        return {"task": self.key, "status": self.status, "error": self.error,
                "wall_time_s": round(self.wall_time, 2),
                "realtime_factor": self.realtime_factor,
                "n_cycles": self.n_cycles, "out_dir": self.out_dir,
                "seed": self.seed}


def cancelled_outcome(task) -> TaskOutcome:
    """The outcome of a task that never ran."""
    sc = getattr(task, "scenario", None)
    return TaskOutcome(task.key, "cancelled", error="not run",
                       out_dir=getattr(task, "out_dir", None),
                       seed=sc.seed if sc is not None else None)


# -- worker side ---------------------------------------------------------------
def run_task(task: TrialSpec | FrictionSpec) -> TaskOutcome:
    """One task in a worker (what the experiment submits)."""
    return run_trial(task) if isinstance(task, TrialSpec) \
        else run_friction_chirp(task)


def run_trial(spec: TrialSpec) -> TaskOutcome:
    """Simulate one trial into its run folder and analyse it (worker)."""
    seed = spec.scenario.seed
    t0 = time.perf_counter()
    try:
        if spec.reuse:
            sc, log, rtf, interrupted = _load_run_folder(Path(spec.out_dir))
            seed = sc.seed
        else:
            sc = spec.scenario
            result = run_simulation(
                sc, out_dir=spec.out_dir, progress=False,
                overwrite=spec.overwrite,
                record_html=(Path(spec.out_dir) / REPLAY_FILE if spec.record
                             else None))
            log, rtf = result.log, float(result.realtime_factor)
            interrupted = result.interrupted
        base = dict(out_dir=spec.out_dir, seed=seed, realtime_factor=rtf)
        if interrupted:
            return TaskOutcome(spec.key, "interrupted",
                               error="stopped before the end; the partial log "
                                     "is in the run folder",
                               wall_time=time.perf_counter() - t0, **base)
        sub = sc.subject
        params = fit_params(load_params(sc.params_file or None),
                            make_anthropometry(sub.body_mass, sub.height,
                                               thigh_length=sub.thigh_length,
                                               shank_length=sub.shank_length))
        noise = {f: float(getattr(sc.sensors, f)) for f in NOISE_FIELDS
                 if getattr(sc.sensors, f) > 0}
        meta = TrialMeta(spec.experiment, spec.condition, spec.subject,
                         spec.trial, sub.body_mass, seed, noise)
        analysis = measure_trial(log, meta, discard_s=spec.discard_s,
                                 params=params)
        return TaskOutcome(spec.key, "ok", analysis,
                           wall_time=time.perf_counter() - t0,
                           n_cycles=analysis.n_cycles, **base)
    except KeyboardInterrupt:
        return TaskOutcome(spec.key, "interrupted", error="stopped",
                           wall_time=time.perf_counter() - t0,
                           out_dir=spec.out_dir, seed=seed)
    except Exception as e:  # reported, never dropped
        if is_interrupt(e):   # the stop, wrapped by a compiled kernel
            return TaskOutcome(spec.key, "interrupted", error="stopped",
                               wall_time=time.perf_counter() - t0,
                               out_dir=spec.out_dir, seed=seed)
        return TaskOutcome(spec.key, "error", error=f"{type(e).__name__}: {e}",
                           traceback=traceback.format_exc(),
                           wall_time=time.perf_counter() - t0,
                           out_dir=spec.out_dir, seed=seed)


def _load_run_folder(d: Path):
    """(scenario, log, realtime factor, interrupted) of a run folder
    (``--report-only``, a resumed experiment): a complete run
    (:func:`~exo_drake.runs.run_folder.is_complete`), or one that says it
    was interrupted; anything else is not a run to analyse."""
    for f in ("scenario.yaml", "metrics.json", "log.npz"):
        if not (d / f).is_file():
            raise FileNotFoundError(f"no {f} in {d} (trial never simulated?)")
    if not is_complete(d):
        try:
            m = json.loads((d / "metrics.json").read_text())
        except ValueError:
            m = {}
        if not (isinstance(m, dict) and m.get("interrupted")):
            raise FileNotFoundError(
                f"{d}: the run is not complete (no complete.json: it was "
                "stopped, ran out of disk, or was written before run folders "
                "were marked complete); rerun the experiment to run it again")
    sc = load_scenario(d / "scenario.yaml", recorded=True)
    m = json.loads((d / "metrics.json").read_text())
    return (sc, load_log(d / "log.npz"), m.get("realtime_factor"),
            bool(m.get("interrupted", False)))


def _csv_segment(spec: FrictionSpec):
    """Segment ``spec.index`` of a saved ``chirp_<leg>.csv``, checked to be
    the chirp of ``spec.amplitude``."""
    d = load_friction_csv(spec.reuse_csv)
    sel = d.segment == spec.index
    if not sel.any():
        raise ValueError(f"{spec.reuse_csv}: no segment {spec.index} "
                         f"(the chirp of A = {spec.amplitude:g} Nm)")
    amp = float(np.max(np.abs(d.tau_motor[sel])))
    if abs(amp - spec.amplitude) > 0.02 * spec.amplitude:
        raise ValueError(f"{spec.reuse_csv}: segment {spec.index} peaks at "
                         f"{amp:.2f} Nm, expected A = {spec.amplitude:g} Nm "
                         "(different --friction-amplitudes than the run?)")
    return FrictionData(d.t[sel], d.q[sel], d.tau_motor[sel],
                        None if d.v is None else d.v[sel], d.theta0[sel],
                        np.zeros(int(sel.sum()), dtype=int), source=d.source)


def run_friction_chirp(spec: FrictionSpec) -> TaskOutcome:
    """One chirp of the hanging exo (worker); ``analysis`` = FrictionData."""
    t0 = time.perf_counter()
    try:
        if spec.reuse_csv:
            data = _csv_segment(spec)
        else:
            params = load_params(spec.params_file or None)
            cfg = RigConfig(amplitudes=(spec.amplitude,), period=spec.period)
            data = simulate_hanging_chirp(params, leg=spec.leg, config=cfg)
        wall = time.perf_counter() - t0
        rtf = spec.period / wall if wall > 0 and not spec.reuse_csv else None
        return TaskOutcome(spec.key, "ok", data, wall_time=wall,
                           realtime_factor=rtf)
    except KeyboardInterrupt:
        return TaskOutcome(spec.key, "interrupted", error="stopped",
                           wall_time=time.perf_counter() - t0)
    except Exception as e:
        return TaskOutcome(spec.key, "error", error=f"{type(e).__name__}: {e}",
                           traceback=traceback.format_exc(),
                           wall_time=time.perf_counter() - t0)

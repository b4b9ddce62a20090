"""Per-trial analysis of an experiment (Section IV-C): who a trial was
(:class:`TrialMeta`), its per-cycle tables and time-normalised curves
(:class:`TrialAnalysis`, small and picklable: no raw log, so a worker can
return it), from a log (:func:`analyze_trial`) or a ``log.npz``
(:func:`analyze_log_file`), and the trials pooled. The report
(:mod:`exo_drake.experiments.protocol.report`) and the figures
(:mod:`exo_drake.experiments.protocol.figures`) take these."""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.control.reestimate import (add_gamma0_estimate,
                                           add_inertia_estimate,
                                           add_whole_body_estimate)
from exo_drake.logs.log_schema import JOINTS, load_log, validate_log
from exo_drake.logs.paper_values import CLOSED_CHAIN
from exo_drake.logs.cycle_curves import cycle_curves
from exo_drake.logs.cycle_tables import (cycle_table, human_effort_table,
                                         window_table)
from exo_drake.logs.metrics import SIGNALS, auto_discard
from exo_drake.logs.segmentation import SegmentationConfig, segment

EXPERIMENTS = ("transparency", "haptic")
CONDITIONS = ("no-drive", "simplified", "wecc", CLOSED_CHAIN)
EXPERIMENT_CONDITIONS = {"transparency": ("no-drive", "simplified", "wecc",
                                          CLOSED_CHAIN),
                         "haptic": ("simplified", "wecc", CLOSED_CHAIN)}
CURVE_SIGNALS = ("tau_true", "tau_est", "tau_desired", "tracking_error",
                 "est_error", "power", "q")


@dc.dataclass
class TrialMeta:
    """Who/what a trial was. ``body_mass`` [kg] normalises torques."""

    experiment: str
    condition: str
    subject: str
    trial: int
    body_mass: float
    seed: int | None = None
    # What makes this trial differ from the others of its condition and
    # subject: the scenario's non-zero sensor noise levels
    # (``SensorOptions`` field -> std), seeded by ``seed``; empty = none.
    noise: dict = dc.field(default_factory=dict)

    def __post_init__(self):
        if self.experiment not in EXPERIMENTS:
            raise ValueError(f"TrialMeta.experiment: one of {EXPERIMENTS}, got "
                             f"{self.experiment!r}")
        if self.condition not in EXPERIMENT_CONDITIONS[self.experiment]:
            raise ValueError(f"TrialMeta.condition: one of "
                             f"{EXPERIMENT_CONDITIONS[self.experiment]} for "
                             f"{self.experiment}, got {self.condition!r}")
        m = float(self.body_mass)
        if not (math.isfinite(m) and m > 0):
            raise ValueError(f"TrialMeta.body_mass: must be > 0 kg, got {self.body_mass}")
        self.subject = str(self.subject)


def scenario_meta(scenario, trial: int = 1) -> TrialMeta:
    """The :class:`TrialMeta` of a simulated scenario: experiment from its
    mode, condition from its controller and drive (no controller or no
    drive: ``"no-drive"``; WECC with its double stance on the closed chain:
    ``"wecc-closed-chain"``, c4). ``ValueError`` for a combination the
    paper did not run (no-drive haptic rendering)."""
    experiment = ("haptic" if scenario.controller.mode == "haptic"
                  else "transparency")
    condition = ("no-drive" if scenario.controller_name == "none"
                 or scenario.drive == "no-drive"
                 else scenario.controller_name)
    if (condition == "wecc"
            and scenario.controller.double_stance == "closed_chain"):
        condition = CLOSED_CHAIN
    return TrialMeta(experiment, condition, scenario.subject.name, trial,
                     scenario.subject.body_mass, seed=scenario.seed)


@dc.dataclass
class TrialAnalysis:
    """Per-trial results; small and picklable (no raw log)."""

    meta: TrialMeta
    cycles: pd.DataFrame      # cycle_table rows + meta columns
    effort: pd.DataFrame      # human_effort_table rows + meta columns
    curves: dict[str, dict[str, np.ndarray]]  # signal -> joint -> (n, 101)
    stance_fraction: np.ndarray  # per curve row (same order as curves)
    step_times: np.ndarray    # s
    n_cycles: int
    duration_s: float
    discard_s: float
    n_fault_samples: int
    max_abs_motor_torque: float
    # window_table rows + meta columns (initial double stance, single
    # stance, terminal double stance, swing)
    windows: pd.DataFrame = dc.field(default_factory=pd.DataFrame)


def _with_meta(df: pd.DataFrame, meta: TrialMeta) -> pd.DataFrame:
    df = df.copy()
    df["experiment"] = meta.experiment
    df["condition"] = meta.condition
    df["subject"] = meta.subject
    df["trial"] = int(meta.trial)
    return df


def analyze_trial(log: Mapping[str, np.ndarray], meta: TrialMeta, *,
                  config: SegmentationConfig | None = None,
                  discard_s: float | None = None,
                  params=None) -> TrialAnalysis:
    """Validate ``log`` (:mod:`log_schema`), segment it and compute every
    per-cycle table and curve the report needs. ``discard_s=None`` ->
    :func:`exo_drake.logs.metrics.auto_discard` (5 s for runs ≥ 10 s).

    Passing the trial's ``params`` (:class:`ExoParams`, subject link
    lengths) re-runs the whole-body estimator on a log with
    ``joint_torque_measured`` (:mod:`exo_drake.control.reestimate`): the
    paper's basis ``tau_int_estimate_wb`` and its measured-inertia variant
    ``tau_int_estimate_wb_inertia`` when the log has none, and for a
    WECC trial without ``tau_int_estimate_gamma0`` the γ = 0 estimate of
    Fig. 10."""
    log = validate_log(log)
    if params is not None and "joint_torque_measured" in log:
        if "tau_int_estimate_wb" not in log:
            add_whole_body_estimate(log, params)
        if "tau_int_estimate_wb_inertia" not in log:
            add_inertia_estimate(log, params)
        if (meta.condition == "wecc"
                and "tau_int_estimate_gamma0" not in log):
            add_gamma0_estimate(log, params)
    t = log["t"]
    d = auto_discard(t) if discard_s is None else float(discard_s)
    seg = segment(log, config, discard_s=d)
    m = float(meta.body_mass)
    cyc = _with_meta(cycle_table(log, m, seg), meta)
    win = _with_meta(window_table(log, m, seg), meta)
    eff = human_effort_table(log, seg)
    eff["effort_nm_per_kg"] = eff["effort"] / m
    eff = _with_meta(eff, meta)
    signals = list(CURVE_SIGNALS)
    if "tau_int_estimate_wb" in log:     # the paper's basis (Figs. 5, 8)
        signals += ["tau_wb", "tracking_error_wb"]
    if "tau_int_joint_true" in log and "felt" in SIGNALS:   # felt torque
        signals.append("felt")
    if "tau_int_estimate_gamma0" in log and np.all(
            np.isfinite(log["tau_int_estimate_gamma0"])):
        signals.append("tau_est_gamma0")
    curves: dict[str, dict[str, np.ndarray]] = {}
    fr = np.zeros(0)
    for s in signals:
        curves[s] = {}
        for j in JOINTS:
            c, fr = cycle_curves(log, seg, s, j, m)
            curves[s][j] = c
    return TrialAnalysis(
        meta=meta, cycles=cyc, effort=eff, curves=curves, stance_fraction=fr,
        step_times=seg.step_times(), n_cycles=len(seg.cycles),
        duration_s=float(t[-1] - t[0]), discard_s=d,
        n_fault_samples=int(np.count_nonzero(log["fault"])),
        max_abs_motor_torque=float(np.max(np.abs(log["motor_torque"]))),
        windows=win)


def analyze_log_file(path: str | Path, meta: TrialMeta, **kw) -> TrialAnalysis:
    """:func:`analyze_trial` of a ``log.npz`` written by the simulation."""
    return analyze_trial(load_log(path), meta, **kw)


# -- pooling and statistics ----------------------------------------------------
def pooled_cycles(analyses: Sequence[TrialAnalysis]) -> pd.DataFrame:
    frames = [a.cycles for a in analyses if len(a.cycles)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["experiment", "condition", "subject", "trial", "joint", "phase"])


def pooled_windows(analyses: Sequence[TrialAnalysis]) -> pd.DataFrame:
    """The trials' :func:`~exo_drake.logs.metrics.window_table` rows."""
    frames = [a.windows for a in analyses if len(a.windows)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["experiment", "condition", "subject", "trial", "joint",
                 "window"])


def pooled_effort(analyses: Sequence[TrialAnalysis]) -> pd.DataFrame:
    frames = [a.effort for a in analyses if len(a.effort)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["experiment", "condition", "subject", "trial", "joint", "phase",
                 "effort", "effort_nm_per_kg"])

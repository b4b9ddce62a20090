"""What a worker computes of one trial (Section IV-C), without the analysis
stack: who the trial was (:class:`TrialMeta`), its per-cycle rows and
time-normalised curves (:class:`TrialResult`: plain dicts and NumPy arrays,
small and picklable, no raw log) from a log (:func:`measure_trial`). The
main process turns a result into the pandas tables of
:class:`~exo_drake.experiments.protocol.trial_analysis.TrialAnalysis` for
the report; a worker never imports pandas (docs/performance.md, "An
experiment's worker imports no analysis stack")."""

from __future__ import annotations

import dataclasses as dc
import math
from typing import Mapping

import numpy as np

from exo_drake.control.reestimate import (add_gamma0_estimate,
                                           add_inertia_estimate,
                                           add_whole_body_estimate)
from exo_drake.experiments.protocol.options import (PROTOCOL_CONDITIONS,
                                                    PROTOCOLS)
from exo_drake.logs.cycle_curves import cycle_curves
from exo_drake.logs.log_schema import JOINTS, validate_log
from exo_drake.logs.metrics import (SIGNALS, auto_discard, cycle_rows,
                                    human_effort_rows, window_rows)
from exo_drake.logs.paper_values import CLOSED_CHAIN
from exo_drake.logs.segmentation import SegmentationConfig, segment

# The walking experiments and their conditions, as the protocol runs them.
EXPERIMENTS = tuple(PROTOCOLS)
CONDITIONS = PROTOCOL_CONDITIONS
EXPERIMENT_CONDITIONS = {e: tuple(c) for e, c in PROTOCOLS.items()}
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
class TrialNumbers:
    """What a trial's result and its tables share: the meta, the curves and
    the scalars."""

    meta: TrialMeta
    curves: dict[str, dict[str, np.ndarray]]  # signal -> joint -> (n, 101)
    stance_fraction: np.ndarray  # per curve row (same order as curves)
    step_times: np.ndarray    # s
    n_cycles: int
    duration_s: float
    discard_s: float
    n_fault_samples: int
    max_abs_motor_torque: float

    def numbers(self) -> dict:
        """The shared fields by name (to build the other form)."""
        return {f.name: getattr(self, f.name)
                for f in dc.fields(TrialNumbers)}


@dc.dataclass
class TrialResult(TrialNumbers):
    """One trial's numbers as a worker returns them: the rows of
    :func:`~exo_drake.logs.metrics.cycle_rows`,
    :func:`~exo_drake.logs.metrics.human_effort_rows` and
    :func:`~exo_drake.logs.metrics.window_rows` as they came (one dict
    each), beside the curves and the scalars."""

    cycle_rows: list[dict]
    effort_rows: list[dict]
    window_rows: list[dict]


def measure_trial(log: Mapping[str, np.ndarray], meta: TrialMeta, *,
                  config: SegmentationConfig | None = None,
                  discard_s: float | None = None,
                  params=None) -> TrialResult:
    """Validate ``log`` (:mod:`log_schema`), segment it and compute every
    per-cycle row and curve the report needs. ``discard_s=None`` ->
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
    cyc = cycle_rows(log, m, seg)
    win = window_rows(log, m, seg)
    eff = human_effort_rows(log, seg)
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
    return TrialResult(
        meta=meta, cycle_rows=cyc, effort_rows=eff, window_rows=win,
        curves=curves,
        stance_fraction=fr, step_times=seg.step_times(),
        n_cycles=len(seg.cycles), duration_s=float(t[-1] - t[0]),
        discard_s=d, n_fault_samples=int(np.count_nonzero(log["fault"])),
        max_abs_motor_torque=float(np.max(np.abs(log["motor_torque"]))))

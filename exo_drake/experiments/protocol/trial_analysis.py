"""Per-trial analysis of an experiment (Section IV-C): a trial's per-cycle
tables and time-normalised curves as the report needs them
(:class:`TrialAnalysis`, pandas tables: built in the main process from the
:class:`~exo_drake.experiments.protocol.trial_result.TrialResult` a worker
returns, :meth:`TrialAnalysis.from_result`), from a log
(:func:`analyze_trial`) or a ``log.npz`` (:func:`analyze_log_file`), and the
trials pooled. The report (:mod:`exo_drake.experiments.protocol.report`) and
the figures (:mod:`exo_drake.experiments.protocol.figures`) take these.
Who a trial was (:class:`TrialMeta`) and the computation itself are
:mod:`exo_drake.experiments.protocol.trial_result`'s."""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.experiments.protocol.trial_result import (CONDITIONS,
                                                         CURVE_SIGNALS,
                                                         EXPERIMENT_CONDITIONS,
                                                         EXPERIMENTS,
                                                         TrialMeta,
                                                         TrialNumbers,
                                                         TrialResult,
                                                         measure_trial,
                                                         scenario_meta)
from exo_drake.logs.cycle_tables import (cycles_frame, effort_frame,
                                         windows_frame)
from exo_drake.logs.log_schema import load_log
from exo_drake.logs.segmentation import SegmentationConfig

__all__ = ["CONDITIONS", "CURVE_SIGNALS", "EXPERIMENT_CONDITIONS",
           "EXPERIMENTS", "TrialAnalysis", "TrialMeta", "analyze_log_file",
           "analyze_trial", "pooled_cycles", "pooled_effort",
           "pooled_windows", "scenario_meta"]


@dc.dataclass
class TrialAnalysis(TrialNumbers):
    """Per-trial results; small and picklable (no raw log): the shared
    numbers of :class:`TrialNumbers` and the tables."""

    cycles: pd.DataFrame      # cycle_table rows + meta columns
    effort: pd.DataFrame      # human_effort_table rows + meta columns
    # window_table rows + meta columns (initial double stance, single
    # stance, terminal double stance, swing)
    windows: pd.DataFrame = dc.field(default_factory=pd.DataFrame)

    @classmethod
    def from_result(cls, r: TrialResult) -> "TrialAnalysis":
        """The tables of a worker's :class:`TrialResult`: its rows with the
        trial's meta columns, the effort also per kg of body mass."""
        meta = r.meta
        eff = effort_frame(r.effort_rows)
        eff["effort_nm_per_kg"] = eff["effort"] / float(meta.body_mass)
        return cls(
            **r.numbers(),
            cycles=_with_meta(cycles_frame(r.cycle_rows), meta),
            effort=_with_meta(eff, meta),
            windows=_with_meta(windows_frame(r.window_rows), meta))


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
    """:func:`~exo_drake.experiments.protocol.trial_result.measure_trial`
    of ``log`` (its arguments) as tables (:meth:`TrialAnalysis.from_result`)."""
    return TrialAnalysis.from_result(measure_trial(
        log, meta, config=config, discard_s=discard_s, params=params))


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

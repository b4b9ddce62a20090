"""Blocks of the protocol's ``results.json`` computed from the pooled
per-cycle tables (:mod:`exo_drake.experiments.protocol.report` assembles
them): the control-law floor ratios, the per-window interaction torques
and net forces."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from exo_drake.logs.log_schema import JOINTS
from exo_drake.logs.metrics import PHASES
from exo_drake.logs.segmentation import WINDOWS


def floor_ratios(d: pd.DataFrame, conds: Sequence[str]) -> dict:
    """Per condition, joint and phase: mean |τ_int − τ_int*| (true and the
    controller's estimate) over the mean control-law floor m_virt |q̈|."""
    out: dict = {}
    for c in conds:
        out[c] = {}
        for j in JOINTS:
            for ph in PHASES:
                x = d[(d["condition"] == c) & (d["joint"] == j) & (d["phase"] == ph)]
                fl = float(x["floor"].mean()) if len(x) else float("nan")
                out[c][f"{j}/{ph}"] = {
                    "true": mean_or_none(x["tracking_error"]) / fl if fl > 0 else None,
                    "estimated": (mean_or_none(x["tracking_error_est"]) / fl
                                  if fl > 0 else None)}
    return out


def window_results(wd: pd.DataFrame, conds: Sequence[str]) -> dict:
    """Per condition, joint and window (segmentation.WINDOWS): the mean over
    all cycles (both legs, all subjects) of the per-cycle mean |true|,
    |felt|, |estimate| and |whole-body estimate| [Nm/kg]; and per window
    the person's mean |net force| on the exo, horizontal and vertical
    [N/kg] (``person_net_force_n_per_kg``)."""
    out: dict = {"interaction_torque_nm_per_kg": {},
                 "person_net_force_n_per_kg": {}}
    for c in conds:
        dc_ = wd[wd["condition"] == c]
        out["interaction_torque_nm_per_kg"][c] = {
            j: {w: {"true": mean_or_none(x["tau_true"]),
                    "felt": mean_or_none(x["felt"]),
                    "estimated": mean_or_none(x["tau_est"]),
                    "paper_basis": mean_or_none(x["tau_wb"])}
                for w in WINDOWS
                for x in [dc_[(dc_["joint"] == j) & (dc_["window"] == w)]]}
            for j in JOINTS}
        out["person_net_force_n_per_kg"][c] = {
            w: {"horizontal": mean_or_none(x["force_x"]),
                "vertical": mean_or_none(x["force_z"])}
            for w in WINDOWS
            for x in [dc_[(dc_["joint"] == "hip") & (dc_["window"] == w)]]}
    return out


def mean_or_none(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None

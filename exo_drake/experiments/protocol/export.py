"""Exports other tools read: a run's or an experiment's trials as OpenSim
storage files and one tidy per-cycle table.

:func:`export_folder` writes, for every run folder under the exported one,
``<name>_coordinates.mot`` and ``<name>_interaction_torques.sto``
(:mod:`exo_drake.logs.opensim`), and for all of them ``cycles.csv`` /
``cycles.parquet``: one row per cycle, leg, joint and phase (Section IV-C's
data points), columns ``TIDY_COLUMNS`` -- mean |τ_int| per cycle [Nm/kg]
as ``true``, ``felt``, ``estimated`` and ``paper_basis``.
"""

from __future__ import annotations

import dataclasses as dc
import re
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from exo_drake.config.scenario import load_scenario
from exo_drake.experiments.protocol.trial_analysis import (TrialAnalysis,
                                                           analyze_trial,
                                                           scenario_meta)
from exo_drake.logs.log_schema import load_log
from exo_drake.logs.opensim import write_run_storage

TIDY_COLUMNS = ("experiment", "condition", "subject", "trial", "leg", "cycle",
                "joint", "phase", "t_start_s", "duration_s",
                "true_nm_per_kg", "felt_nm_per_kg", "estimated_nm_per_kg",
                "paper_basis_nm_per_kg")
_FROM = {"t_start": "t_start_s", "duration": "duration_s",
         "tau_true": "true_nm_per_kg", "felt": "felt_nm_per_kg",
         "tau_est": "estimated_nm_per_kg", "tau_wb": "paper_basis_nm_per_kg"}
TABLE_NAME = "cycles"


class ExportError(ValueError):
    """Nothing to export, or a run folder that cannot be read."""


@dc.dataclass
class ExportResult:
    storage: dict[str, dict[str, Path]]   # run name -> {"mot", "sto"}
    table: pd.DataFrame                    # the tidy per-cycle table
    files: dict[str, Path]                 # "csv", "parquet"
    skipped: list[str]                     # runs without per-cycle rows, why


def tidy_cycles(analyses: Sequence[TrialAnalysis]) -> pd.DataFrame:
    """The tidy table of ``analyses`` (module doc), ``TIDY_COLUMNS`` in
    order; no rows (the columns still) when there is no cycle."""
    frames = []
    for a in analyses:
        d = a.cycles.rename(columns=_FROM)
        if "felt_nm_per_kg" not in d:
            d["felt_nm_per_kg"] = np.nan
        frames.append(d)
    if not frames:
        return pd.DataFrame({c: [] for c in TIDY_COLUMNS})
    df = pd.concat(frames, ignore_index=True)
    df = df[list(TIDY_COLUMNS)].copy()
    df["trial"] = df["trial"].astype(int)
    df["cycle"] = df["cycle"].astype(int)
    return df


def write_tidy(df: pd.DataFrame, out_dir: str | Path,
               name: str = TABLE_NAME) -> dict[str, Path]:
    """``<name>.csv`` and ``<name>.parquet`` of ``df`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv, parquet = out / f"{name}.csv", out / f"{name}.parquet"
    df.to_csv(csv, index=False)
    df.to_parquet(parquet, index=False)
    return {"csv": csv, "parquet": parquet}


def run_folders(folder: str | Path) -> list[Path]:
    """``folder`` itself if it is a run folder, else every run folder
    below it (an experiment's ``trials/...``), sorted."""
    root = Path(folder)
    if (root / "log.npz").is_file():
        return [root]
    return sorted(p.parent for p in root.rglob("log.npz")
                  if (p.parent / "scenario.yaml").is_file())


def _trial_number(folder: Path) -> int:
    m = re.fullmatch(r"trial(\d+)", folder.name)
    return int(m.group(1)) if m else 1


def export_folder(folder: str | Path, out_dir: str | Path) -> ExportResult:
    """Every run folder of ``folder`` as OpenSim files and the tidy table
    in ``out_dir`` (module doc). ``ExportError`` naming the folder when it
    holds no run."""
    root, out = Path(folder), Path(out_dir)
    runs = run_folders(root)
    if not runs:
        raise ExportError(f"{root}: no run folder (log.npz and scenario.yaml) "
                          "in it or below it")
    storage: dict[str, dict[str, Path]] = {}
    analyses, skipped = [], []
    for run in runs:
        rel = run.relative_to(root) if run != root else Path(".")
        parts = rel.parts[1:] if rel.parts[:1] == ("trials",) else rel.parts
        name = "_".join(parts) if run != root else "run"
        try:
            log = load_log(run / "log.npz")
            scenario = load_scenario(run / "scenario.yaml", recorded=True)
        except (OSError, ValueError) as e:
            raise ExportError(f"{run}: {e}") from e
        storage[name] = write_run_storage(log, out / rel, name=name,
                                          source=str(run))
        try:
            meta = scenario_meta(scenario, trial=_trial_number(run))
        except ValueError as e:   # a condition the protocol has no name for
            skipped.append(f"{name}: {e}")
            continue
        a = analyze_trial(log, meta)
        if a.n_cycles == 0:
            skipped.append(f"{name}: no complete gait cycle")
        analyses.append(a)
    table = tidy_cycles(analyses)
    files = write_tidy(table, out)
    return ExportResult(storage, table, files, skipped)

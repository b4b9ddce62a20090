"""Experiment report: statistics, tables and figures of the trials' analyses.

The runner calls :func:`analyze_trial` in each worker (a small picklable
:class:`TrialAnalysis`; :func:`analyze_log_file` from a ``log.npz``) and
:func:`write_report` once (``report.md``, ``results.json``, ``fig*.png``).
Conditions no-drive (c1), simplified (c2), wecc (c3) and
``wecc-closed-chain`` (c4, not in the paper; logs/paper_values.py); data
points are per-cycle mean absolute values of each leg (Section IV-C). Human
effort (Table VII stand-in): mean |person joint torque| per cycle over the
subject's no-drive mean (Nm/kg without no-drive trials).
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.logs import paper_values as pv
from exo_drake.experiments.protocol import figures as plots
from exo_drake.logs.log_schema import JOINTS
from exo_drake.logs.metrics import PHASES
from exo_drake.config.params import JOINT_NAMES
from exo_drake.runs.run_folder import write_text
from exo_drake.experiments.protocol.tables import (floor_markdown,
                                                   inertia_markdown,
                                                   notes_markdown, pairwise_p,
                                                   plain_table, step_line,
                                                   table_iii_markdown,
                                                   table_vi_markdown,
                                                   table_vii_markdown,
                                                   table_viii_markdown,
                                                   window_markdown)
from exo_drake.experiments.protocol.result_blocks import (floor_ratios,
                                                           mean_or_none,
                                                           window_results)
from exo_drake.experiments.protocol.statistics import compare_conditions

from exo_drake.experiments.protocol.trial_analysis import (CONDITIONS,
                                                           EXPERIMENT_CONDITIONS,
                                                           EXPERIMENTS,
                                                           TrialAnalysis,
                                                           pooled_cycles,
                                                           pooled_effort,
                                                           pooled_windows)


def normalized_effort(effort: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """Whole-cycle transparency effort with column ``effort_norm``: divided
    by the subject's no-drive mean per joint (unit "no-drive = 1"), or Nm/kg
    when that subject has no no-drive data."""
    d = effort[(effort["experiment"] == "transparency")
               & (effort["phase"] == "whole")].copy()
    if d.empty:
        d["effort_norm"] = []
        return d, "no-drive = 1"
    ref = (d[d["condition"] == "no-drive"].groupby(["subject", "joint"])["effort"]
           .mean())
    have_ref = all((s, j) in ref.index for s, j in
                   d[["subject", "joint"]].drop_duplicates().itertuples(index=False))
    if have_ref and len(ref):
        den = [ref[(s, j)] for s, j in zip(d["subject"], d["joint"])]
        d["effort_norm"] = d["effort"].to_numpy() / np.asarray(den, dtype=float)
        return d, "no-drive = 1"
    d["effort_norm"] = d["effort_nm_per_kg"]
    return d, "Nm/kg"


def _compare(df: pd.DataFrame, value: str, conds: Sequence[str],
             posthoc: bool, unit: str) -> dict:
    out = {}
    for j in JOINTS:
        for ph in PHASES:
            d = df[(df["joint"] == j) & (df["phase"] == ph)]
            r = compare_conditions(d, value, conds, labels=pv.CONDITION_LABELS,
                                   posthoc=posthoc, unit=unit)
            out[f"{j}/{ph}"] = r.to_dict()
    return out


def trial_variation(analyses: Sequence[TrialAnalysis]) -> str:
    """One sentence on what makes the trials of a condition and subject
    differ (their seeded sensor noise), for the report."""
    if not analyses:
        return ""
    levels = sorted({tuple(sorted(a.meta.noise.items())) for a in analyses})
    if levels == [()]:
        return ("The trials of one condition and subject are identical: the "
                "simulated person walks the same way every trial and the "
                "sensors are noiseless, so there is no trial-to-trial "
                "variance to test against (add e.g. --set "
                "sensors.torque_noise_std=0.1).")
    text = "; ".join(", ".join(f"{k} = {v:g}" for k, v in lv) or "no noise"
                     for lv in levels)
    return ("Trials differ only by their sensor noise, drawn from each "
            f"trial's seed ({text}); under no-drive the exo is passive and "
            "the noise changes only the readings and the estimate, not the "
            "motion. The simulated person walks the same way every trial, "
            "so trial-to-trial variance is far below a real cohort's and a p "
            "value says whether a difference is systematic in the "
            "simulation, not whether it would be in people.")


def build_results(analyses: Sequence[TrialAnalysis], *, friction=None,
                  friction_truth=None, statistics: str = "trial") -> dict:
    """Everything of the report as a JSON-ready dict (``results.json``);
    ``statistics``: the sample unit of the tests, ``"trial"`` (per-trial
    means) or ``"cycle"`` (pooled cycles, as the paper;
    :mod:`exo_drake.experiments.protocol.statistics`)."""
    cyc = pooled_cycles(analyses)
    u = statistics
    res: dict = {"statistics": {"unit": u,
                                "trial_variation": trial_variation(analyses)},
                 "trials": [
        {**dc.asdict(a.meta), "n_cycles": a.n_cycles, "duration_s": a.duration_s,
         "discard_s": a.discard_s, "n_fault_samples": a.n_fault_samples,
         "max_abs_motor_torque_nm": a.max_abs_motor_torque,
         "step_time_s": mean_or_none(a.step_times)} for a in analyses]}
    for exp in EXPERIMENTS:
        d = cyc[cyc["experiment"] == exp] if len(cyc) else cyc
        if d.empty:
            continue
        conds = [c for c in EXPERIMENT_CONDITIONS[exp] if (d["condition"] == c).any()]
        r: dict = {"conditions": conds}
        if exp == "transparency":
            # The paper's basis: the whole-body estimate for every condition
            # (Appendix A); the simulation's ground truth beside it.
            if d["tau_wb"].notna().all():
                r["paper_basis_interaction_torque_nm_per_kg"] = _compare(
                    d, "tau_wb", conds, True, u)
            r["interaction_torque_nm_per_kg"] = _compare(d, "tau_true", conds,
                                                         True, u)
            r["estimated_interaction_torque_nm_per_kg"] = _compare(
                d, "tau_est", conds, False, u)
            if "felt" in d and d["felt"].notna().all():
                # The moment of the person's wrenches about each exo joint.
                r["felt_interaction_torque_nm_per_kg"] = _compare(
                    d, "felt", conds, True, u)
            r["human_effort"] = _effort_results(pooled_effort(analyses), u)
        else:
            if d["tracking_error_wb"].notna().all():
                r["paper_basis_tracking_error_nm_per_kg"] = _compare(
                    d, "tracking_error_wb", conds, False, u)
            r["tracking_error_nm_per_kg"] = _compare(d, "tracking_error", conds,
                                                     False, u)
            r["desired_torque_nm_per_kg"] = _compare(d, "desired", conds,
                                                     False, u)
        if (d["est_error_wb"].notna().all()
                and d["est_error_inertia"].notna().all()):
            # Section VI: the whole-body estimate with and without the
            # measured inertial term M_i q̈, against the truth.
            r["estimator_error_inertia_nm_per_kg"] = {
                "none": _compare(d, "est_error_wb", conds, False, u),
                "measured": _compare(d, "est_error_inertia", conds, False, u)}
        active = [c for c in conds if c != "no-drive"]
        if active:
            r["estimator_error_nm_per_kg"] = _compare(d, "est_error", active,
                                                      len(active) > 2, u)
            r["control_law_floor_nm_per_kg"] = _compare(d, "floor", active,
                                                        False, u)
            r["floor_ratio"] = floor_ratios(d, active)
        wd = pooled_windows(analyses)
        wd = wd[wd["experiment"] == exp] if len(wd) else wd
        if len(wd):
            r["windows"] = window_results(wd, conds)
        r["hip_power_w_per_kg"] = {
            c: mean_or_none(d[(d["condition"] == c) & (d["joint"] == "hip")
                               & (d["phase"] == "whole")]["power"]) for c in conds}
        st = {}
        for c in conds:
            x = np.concatenate([a.step_times for a in analyses
                                if a.meta.experiment == exp
                                and a.meta.condition == c] or [np.zeros(0)])
            st[c] = {"mean": mean_or_none(x),
                     "sd": float(np.std(x, ddof=1)) if x.size > 1 else None}
        r["step_time_s"] = st
        res[exp] = r
    if friction is not None:
        res["friction"] = _friction_results(friction, friction_truth)
    res["paper"] = {
        "table_iii": pv.TABLE_III,
        "table_vi": {f"{j}/{p}": v for (j, p), v in pv.TABLE_VI.items()},
        "table_viii": {f"{j}/{p}": v for (j, p), v in pv.TABLE_VIII.items()},
        "step_times": pv.STEP_TIMES,
    }
    return res


def _effort_results(effort: pd.DataFrame, statistics: str) -> dict:
    d, unit = normalized_effort(effort)
    if d.empty:
        return {}
    conds = [c for c in CONDITIONS if (d["condition"] == c).any()]
    out = {"unit": unit, "joints": {}}
    for j in ("hip", "knee", "ankle"):
        dj = d[d["joint"] == j]
        if dj.empty:
            continue
        out["joints"][j] = compare_conditions(
            dj, "effort_norm", conds, labels=pv.CONDITION_LABELS,
            unit=statistics).to_dict()
    return out


def _friction_results(friction, truth) -> dict:
    out = friction.to_dict()
    if truth is not None:
        for name, f in out["joints"].items():
            k = JOINT_NAMES.index(name)
            f["c0_true"] = float(truth.drive.coulomb[k])
            f["c1_true"] = float(truth.drive.viscous[k])
            f["c0_rel_error"] = f["c0"] / f["c0_true"] - 1 if f["c0_true"] else None
            f["c1_rel_error"] = f["c1"] / f["c1_true"] - 1 if f["c1_true"] else None
    return out


def _representative(analyses: Sequence[TrialAnalysis], experiment: str) -> str | None:
    """The subject whose curves are drawn: the cohort-mean one if present."""
    subs = sorted({a.meta.subject for a in analyses if a.meta.experiment == experiment})
    if "mean" in subs:
        return "mean"
    return subs[0] if subs else None


_UNIT_TEXT = {
    "trial": ("p: condition effect of the two-way ANOVA (condition × subject, "
              "fixed effects) on per-trial means (each trial's mean over its "
              "cycles, both legs: the cycles of one trial are not independent "
              "samples); Tukey's HSD ordering at α = 0.05 on the same means"),
    "cycle": ("p: condition effect of the two-way ANOVA (condition × subject, "
              "fixed effects) with every cycle a data point, pooled as in the "
              "paper's Section IV-C; cycles of one trial are not independent, "
              "so these p values overstate the evidence (pseudo-replication); "
              "Tukey's HSD ordering at α = 0.05"),
}


class _Figures:
    """Draws the report's figures; one that fails is skipped with a note
    in the report, never stopping it (the trials have already run)."""

    def __init__(self, out: Path, md: list[str]):
        self.out, self.md, self.files = out, md, {}

    def draw(self, key: str, make) -> None:
        try:
            path = make()
        except Exception as e:  # matplotlib / too little data
            self.md += [f"_{key} skipped: {type(e).__name__}: {e}._", ""]
            return
        if path is not None:
            self.files[key] = Path(path).name


def _table(md: list[str], table: str, block: Mapping) -> None:
    md += [table, ""]
    notes = notes_markdown(block)
    if notes:
        md += [notes, ""]


def write_report(out_dir: str | Path, analyses: Sequence[TrialAnalysis], *,
                 friction=None, friction_truth=None,
                 title: str = "exo_drake experiments",
                 statistics: str = "trial") -> dict:
    """Write ``report.md``, ``results.json`` and the figures into
    ``out_dir``; returns the results dict with ``"files"`` added.

    ``friction``: a :class:`exo_drake.experiments.friction.identification.FrictionResult`;
    ``friction_truth``: the :class:`ExoParams` the rig simulated (for the
    "true" columns), ``None`` for a user's recording. ``statistics``: the
    sample unit of the tests (:func:`build_results`). With too few trials
    or cycles for a test the tables are written with "–" and a note why; a
    figure that cannot be drawn is skipped with a note.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = build_results(analyses, friction=friction, friction_truth=friction_truth,
                        statistics=statistics)
    cyc = pooled_cycles(analyses)
    md = [f"# {title}", ""]
    figs = _Figures(out, md)
    n_subj = len({a.meta.subject for a in analyses})
    if analyses:  # (a user's friction recording alone has no trials)
        md += [f"{len(analyses)} trials, {n_subj} subject(s). Values are "
               "per-cycle mean absolute values (both legs and all subjects "
               "pooled), Nm/kg of body mass, mean (SD) over cycles after "
               "removing inter-subject variability (Section IV-C); "
               f"{_UNIT_TEXT[statistics]}. The paper's Tables VI and "
               "VIII are the whole-body model's estimate for every condition "
               "(Appendix A): the first table of each section is on that "
               "basis (WECC's online estimate; for no-drive and simplified "
               "the WECC estimator run on the trial's logged sensors); the "
               "simulation's ground truth follows it. Paper: Küçüktabak et "
               "al., T-RO 2024.", ""]
        md += [res["statistics"]["trial_variation"], ""]
    if "transparency" in res:
        r = res["transparency"]
        conds = r["conditions"]
        rep = _representative(analyses, "transparency")
        md += ["## Transparency (Table VI)", ""]
        if "paper_basis_interaction_torque_nm_per_kg" in r:
            md += ["The paper's basis -- the whole-body estimate of the "
                   "interaction torque, Nm/kg:", ""]
            _table(md, table_vi_markdown(
                r["paper_basis_interaction_torque_nm_per_kg"], conds),
                r["paper_basis_interaction_torque_nm_per_kg"])
        md += ["Ground truth -- the interaction torque between the person and "
               "the exo in the simulation (cuffs, trunk brace; strap and shoe "
               "of a lifted foot), Nm/kg:", ""]
        _table(md, table_vi_markdown(r["interaction_torque_nm_per_kg"], conds),
               r["interaction_torque_nm_per_kg"])
        if "felt_interaction_torque_nm_per_kg" in r:
            md += ["Felt -- the moment of the person's wrenches about each "
                   "exo joint (the ground truth above is this minus the "
                   "moment of the person's net force about the stance "
                   "ankle), Nm/kg:", ""]
            _table(md, plain_table(r["felt_interaction_torque_nm_per_kg"],
                                   conds, True),
                   r["felt_interaction_torque_nm_per_kg"])
        md += window_markdown(r, conds)
        md += ["Controller's own estimate of the same quantity (what each "
               "controller believes), Nm/kg:", ""]
        _table(md, plain_table(r["estimated_interaction_torque_nm_per_kg"],
                               conds, False),
               r["estimated_interaction_torque_nm_per_kg"])
        if "estimator_error_nm_per_kg" in r:
            act = [c for c in conds if c != "no-drive"]
            md += ["Estimator error |estimate − truth|, Nm/kg:", ""]
            _table(md, plain_table(r["estimator_error_nm_per_kg"], act,
                                   len(act) > 2), r["estimator_error_nm_per_kg"])
            md += floor_markdown(r, act)
        md += inertia_markdown(r, conds)
        md += ["### Human effort (Table VII stand-in)", "",
               "The person's mean |joint torque| per whole cycle, normalised "
               f"per subject to the no-drive mean (unit: {r['human_effort'].get('unit', '–')}); "
               "the paper reports EMG (Table VII).", ""]
        _table(md, table_vii_markdown(r["human_effort"]),
               r["human_effort"].get("joints", {}))
        md += [step_line(r["step_time_s"], "transparency"), ""]
        tested = statistics == "trial"   # stars only from independent samples
        felt = "felt" if plots._has_column(cyc, "felt") else None
        figs.draw("fig5", lambda: plots.interaction_figure(
            analyses, cyc, out / "fig5_transparency.png",
            experiment="transparency", basis="tau_wb", truth="tau_true",
            felt=felt, conditions=conds, representative=rep,
            title="Interaction torques during transparency (Fig. 5): the "
                  "paper's basis, then the ground truth",
            pairwise_p={v: pairwise_p(r[k]) for v, k in (
                ("tau_wb", "paper_basis_interaction_torque_nm_per_kg"),
                ("tau_true", "interaction_torque_nm_per_kg"),
                ("felt", "felt_interaction_torque_nm_per_kg"))
                if tested and k in r}))
        ed, unit = normalized_effort(pooled_effort(analyses))
        if len(ed):
            figs.draw("fig6", lambda: plots.human_effort_figure(
                ed, out / "fig6_human_effort.png", unit=unit,
                pairwise_p=(pairwise_p(r["human_effort"].get("joints", {}))
                            if tested else None)))
        figs.draw("fig9", lambda: plots.hip_power_figure(
            analyses, out / "fig9_hip_power.png"))
        figs.draw("fig10", lambda: plots.gamma_figure(analyses,
                                                      out / "fig10_gamma.png"))
        if "fig10" not in figs.files and not md[-2].startswith("_fig10"):
            md += ["_Fig. 10 skipped: no WECC transparency trial logged "
                   "`tau_int_estimate_gamma0`._", ""]
    if "haptic" in res:
        r = res["haptic"]
        conds = r["conditions"]
        rep = _representative(analyses, "haptic")
        md += ["## Haptic rendering (Table VIII)", ""]
        if "paper_basis_tracking_error_nm_per_kg" in r:
            md += ["The paper's basis -- |whole-body estimate − τ_int*|, Nm/kg:",
                   ""]
            _table(md, table_viii_markdown(
                r["paper_basis_tracking_error_nm_per_kg"], conds),
                r["paper_basis_tracking_error_nm_per_kg"])
        md += ["Ground truth -- |τ_int − τ_int*|, Nm/kg:", ""]
        _table(md, table_viii_markdown(r["tracking_error_nm_per_kg"], conds),
               r["tracking_error_nm_per_kg"])
        md += window_markdown(r, conds)
        if "estimator_error_nm_per_kg" in r:
            md += ["Estimator error |estimate − truth|, Nm/kg:", ""]
            _table(md, plain_table(r["estimator_error_nm_per_kg"], conds,
                                   len(conds) > 2), r["estimator_error_nm_per_kg"])
            md += floor_markdown(r, conds)
        md += inertia_markdown(r, conds)
        md += [step_line(r["step_time_s"], "haptic"), ""]
        figs.draw("fig7", lambda: plots.desired_torque_figure(
            analyses, out / "fig7_desired_torque.png"))
        tested = statistics == "trial"
        figs.draw("fig8", lambda: plots.interaction_figure(
            analyses, cyc, out / "fig8_haptic.png", experiment="haptic",
            basis="tracking_error_wb", truth="tracking_error",
            conditions=conds, representative=rep, error=True,
            title="Interaction torque error during haptic rendering (Fig. 8): "
                  "the paper's basis, then the ground truth",
            pairwise_p={v: pairwise_p(r[k]) for v, k in (
                ("tracking_error_wb", "paper_basis_tracking_error_nm_per_kg"),
                ("tracking_error", "tracking_error_nm_per_kg"))
                if tested and k in r}))
    if any(a.meta.condition != "no-drive" for a in analyses):
        figs.draw("fig12", lambda: plots.joint_position_figure(
            analyses, out / "fig12_joint_positions.png",
            representative=_representative(analyses, "transparency")
            or _representative(analyses, "haptic")))
    if "friction" in res:
        fr = res["friction"]
        md += ["## Friction identification (Table III)", ""]
        for w in fr.get("warnings") or ():
            md += [f"**WARNING (identified with --force): {w}**", ""]
        if fr.get("notes"):
            md += ["Reading the recording: " + "; ".join(fr["notes"]) + ".", ""]
        md += ["Chirp torques of eq. 12 on one leg at a time, the exo hung by the "
               "backpack; least squares on eq. 14 (friction resisting motion, "
               f"rotor inertia {'included' if fr['include_rotor'] else 'ignored'}, "
               f"{fr['cutoff_hz']:g} Hz zero-phase low-pass, filtering: "
               f"{fr['filtering']}).", "", table_iii_markdown(fr), ""]
    files = figs.files
    if files:
        md += ["## Figures", ""] + [f"![{k}]({v})" for k, v in files.items()] + [""]
    res["files"] = {"report": "report.md", "results": "results.json", **files}
    write_text(out / "report.md", "\n".join(md))
    write_text(out / "results.json", json.dumps(_jsonable(res), indent=1,
                                                 allow_nan=False))
    return res


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k) if not isinstance(k, tuple) else "/".join(map(str, k)):
                _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x

"""The outputs of ``exo-drake tune`` (:mod:`exo_drake.experiments.batch.tune`).

``results.csv`` (one row per walk: scales, masses, verdict, the four
stability indicators, ``metrics.json``), ``tune_result.json`` (Table IV,
each mass's bracket [kg], the tuned set, stability), ``fig_boundary.png``
(worst indicator / threshold against the mass, a line per subject),
``report.md`` (minimum stable masses beside Table IV, transparency).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import NullFormatter

from exo_drake.experiments.batch.sweep_report import JOINTS, PHASES, flatten
from exo_drake.experiments.protocol import style
from exo_drake.logs.stability import StabilityCriterion
from exo_drake.runs.run_folder import atomic_output, write_text

TABLE_IV = "table_iv"   # the point of the parameter file's masses
TUNED = "tuned"         # the point of the tuned set
JOINT = "joint_t"       # the points of the joint step (batch/tune.py, step 4)


def results_table(result) -> pd.DataFrame:
    rows = []
    for e in result.evaluations:
        row = {"point": e.point, "subject": e.subject, "status": e.status,
               "error": e.error, "out_dir": e.trial.out_dir}
        for m in result.table_iv:
            s = e.scales.get(m, 1.0)
            row[f"scale.{m}"] = s
            row[f"mass_kg.{m}"] = s * result.table_iv[m]
        if e.metrics:
            row.update(flatten(e.metrics))
        rows.append(row)
    return pd.DataFrame(rows)


def _figure(result, df: pd.DataFrame, path: Path) -> bool:
    ok = df[df.status == "ok"]
    if ok.empty or "stability.worst_ratio" not in ok:
        return False
    masses = list(result.brackets)
    ncol = min(3, len(masses))
    nrow = int(np.ceil(len(masses) / ncol))
    with style.figure_style():
        fig, axes = style.new_figure(nrow, ncol, (4.2 * ncol, 3.2 * nrow))
        for ax, m in zip(axes.flat, masses):
            # the walks that vary only this mass, and Table IV
            sel = ok[ok.point.isin([TABLE_IV]) | ok.point.str.fullmatch(
                rf"{m}=[0-9.e+-]+")]
            for n, (subj, g) in enumerate(sel.groupby("subject")):
                g = g.sort_values(f"mass_kg.{m}")
                y = g["stability.worst_ratio"].astype(float).fillna(10.0)
                ax.plot(g[f"mass_kg.{m}"], np.minimum(y, 10.0), "o-", ms=4,
                        color=style.OTHER_COLORS[n % len(style.OTHER_COLORS)],
                        label=f"subject {subj}")
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
            ax.axvline(result.table_iv[m], color="0.5", lw=0.8)
            ax.text(result.table_iv[m], 0.02, " Table IV", color="0.4",
                    fontsize=7, transform=ax.get_xaxis_transform())
            if m in result.final_scales:
                ax.axvline(result.final_scales[m] * result.table_iv[m],
                           color=style.color("wecc"), lw=0.8)
            ax.set_xscale("log")
            ax.set_yscale("log")
            for axis in (ax.xaxis, ax.yaxis):   # decade labels only
                axis.set_minor_formatter(NullFormatter())
            ax.set_title(m)
            ax.set_xlabel(f"virtual mass {m} (Table IV, eq. 21) [kg]")
            ax.set_ylabel("worst stability indicator / its threshold [–]")
        for ax in list(axes.flat)[len(masses):]:
            ax.set_visible(False)
        axes.flat[0].legend()
        fig.suptitle("WECC stability boundary: > 1 unstable (dashed); grey "
                     "Table IV, vermillion the final set")
        style.save(fig, path)
    return True


def final_point(result) -> str:
    """The point of the final set: the tuned set if stable, else the
    lowest stable joint step, else Table IV."""
    if result.tuned_stable:
        return TUNED if any(s != 1.0 for s in result.tuned_scales.values()) \
            else TABLE_IV
    stable = [t for t, ok in result.joint_history if ok]
    return f"{JOINT}={min(stable):.4g}" if stable else TABLE_IV


def _kg(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def _transparency(df: pd.DataFrame, point: str) -> dict:
    sel = df[(df.point == point) & (df.status == "ok")]
    out = {}
    for j in JOINTS:
        for p in PHASES:
            for label, col in (("basis", f"paper_basis_nm_per_kg.{j}.{p}"),
                               ("true", f"interaction_torque_nm_per_kg.{j}.{p}"
                                        ".true")):
                v = sel[col].astype(float).mean() if col in sel and len(
                    sel) else None
                out[f"{j}.{p}.{label}"] = None if v is None or not np.isfinite(
                    v) else float(v)
    return out


def write_tune_report(result) -> dict:
    """results.csv, tune_result.json, fig_boundary.png and report.md."""
    out = Path(result.out_dir)
    cfg = result.config
    df = results_table(result)
    with atomic_output(out / "results.csv") as tmp:
        df.to_csv(tmp, index=False)
    summary = {
        "table_iv_kg": result.table_iv,
        "baseline_stable": result.baseline_stable,
        "brackets_kg": {m: {"unstable": None if b.unstable is None
                            else b.unstable * result.table_iv[m],
                            "stable": result.minimum(m),
                            "history": [[s * result.table_iv[m], ok]
                                        for s, ok in b.history]}
                        for m, b in result.brackets.items()},
        "tuned_kg": {m: s * result.table_iv[m]
                     for m, s in result.tuned_scales.items()},
        "tuned_stable": result.tuned_stable,
        "joint_steps": [[t, ok] for t, ok in result.joint_history],
        "final_kg": {m: s * result.table_iv[m]
                     for m, s in result.final_scales.items()},
        "final_point": final_point(result),
        "final_stable": result.final_stable,
        "transparency": {TABLE_IV: _transparency(df, TABLE_IV),
                         "final": _transparency(df, final_point(result))},
        "criterion": StabilityCriterion().__dict__,
        "interrupted": result.interrupted,
    }
    write_text(out / "tune_result.json", json.dumps(summary, indent=1))
    fig = _figure(result, df, out / "fig_boundary.png")
    md = ["# exo_drake tune: the virtual masses of Table IV", ""]
    if cfg.command:
        md += [f"Command: `{cfg.command}`", ""]
    n_ok = int((df.status == "ok").sum())
    md += [f"{len(df)} walk(s) of {cfg.duration:g} s on "
           f"{', '.join(cfg.subjects)}: {n_ok} finished, {result.n_run} run "
           f"now in {result.wall_time_s / 60:.1f} min. Bisection in log scale "
           f"from {cfg.lowest:g}x Table IV, {cfg.steps} step(s); a mass is "
           "stable when the walk of every subject is (criterion below); the "
           f"tuned set is each minimum x {cfg.margin:g} (at most Table IV); "
           "if it is unstable, a common factor moves every mass back towards "
           "Table IV by bisection until stable: the final set.", ""]
    if result.interrupted:
        md += ["**Interrupted: the same command again resumes.**", ""]
    failed = df[~df.status.isin(["ok"])]
    if len(failed):
        md += [f"**{len(failed)} walk(s) did not finish**: " + "; ".join(
            f"`{r.point}/{r.subject}` {r.status} {r.error or ''}".strip()
            for _, r in failed.iterrows()), ""]
    if result.baseline_stable is False:
        md += ["**Table IV itself is unstable on this scenario**: no mass was "
               "lowered.", ""]
    md += ["## Minimum stable virtual masses", "",
           "| mass | Table IV [kg] | highest unstable [kg] | lowest stable "
           "[kg] | lowest stable / Table IV | tuned [kg] | final [kg] |",
           "|---|---|---|---|---|---|---|"]
    for m, b in result.brackets.items():
        lo = None if b.unstable is None else b.unstable * result.table_iv[m]
        st = result.minimum(m)
        ratio = "–" if st is None else f"{st / result.table_iv[m]:.2f}"
        note = " (stable at the lowest tried)" if b.unstable is None and \
            st is not None else ""
        tuned = result.tuned_scales.get(m)
        fin = result.final_scales.get(m)
        md.append(f"| {m} | {result.table_iv[m]:.3g} | {_kg(lo)} | "
                  f"{_kg(st)}{note} | {ratio} | "
                  f"{_kg(None if tuned is None else tuned * result.table_iv[m])}"
                  f" | {_kg(None if fin is None else fin * result.table_iv[m])} |")
    md += ["", f"Table IV stable on every subject: {result.baseline_stable}; "
           f"the tuned set: {result.tuned_stable}"
           + ("; joint steps (t, stable): " + ", ".join(
               f"({t:.4g}, {ok})" for t, ok in result.joint_history)
              if result.joint_history else "")
           + f"; the final set ({final_point(result)}): {result.final_stable}.",
           ""]
    tr = summary["transparency"]
    md += ["## Transparency: Table IV and the final set", "",
           "Mean |τ_int| per cycle [Nm/kg], mean over the subjects; basis: the "
           "whole-body estimate (the paper's Table VI), true: ground truth.", "",
           "| | Table IV basis | Table IV true | final basis | final true |",
           "|---|---|---|---|---|"]
    for j in JOINTS:
        for p in PHASES:
            cells = [tr[pt][f"{j}.{p}.{k}"] for pt in (TABLE_IV, "final")
                     for k in ("basis", "true")]
            md.append(f"| {j} {p} | " + " | ".join(
                "–" if c is None else f"{c:.3f}" for c in cells) + " |")
    c = StabilityCriterion()
    md += ["", "## Criterion (exo_drake/logs/stability.py, docs/tuning.md)", "",
           f"Unstable if, after the first {c.discard_s:g} s, the share of the "
           f"command's power above {c.cutoff_hz:g} Hz exceeds "
           f"{c.max_hf_share:g} (chatter), the share of ticks whose command "
           f"jumps by more than {c.jump_nm:g} Nm exceeds {c.max_jump_share:g}, "
           f"the share of ticks at the torque limit exceeds "
           f"{c.max_saturated_share:g}, or any tick has QP_FAILED or "
           "SPEED_LIMITED.", ""]
    if fig:
        md += ["![stability boundary](fig_boundary.png)", ""]
    md += ["## Walks", "",
           "| point | subject | status | stable | tripped | chatter | jumps | "
           "limit | run folder |", "|---|---|---|---|---|---|---|---|---|"]
    for e in result.evaluations:
        s = e.stability or {}

        def f(k):
            v = s.get(k)
            return "–" if v is None else f"{v:.3f}"
        where = os.path.relpath(e.trial.out_dir, out)
        md.append(f"| {e.point} | {e.subject} | {e.status} | "
                  f"{s.get('stable', '–')} | {', '.join(s.get('tripped', []))}"
                  f" | {f('hf_share')} | {f('jump_share')} | "
                  f"{f('saturated_share')} | {where} |")
    write_text(out / "report.md", "\n".join(md) + "\n")
    return summary

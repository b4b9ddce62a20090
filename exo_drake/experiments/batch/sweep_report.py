"""The outputs of a sweep (:mod:`exo_drake.experiments.batch.sweep`).

``results.csv`` (and ``.parquet`` with pyarrow): one row per point and seed,
every number of ``metrics.json`` as dotted columns; ``fig_<field>.png``:
mean |τ_int| per cycle [Nm/kg] (Table VI's measure), paper basis and ground
truth, against the field, per joint (rows) and phase (columns);
``report.md``: the definition, what ran and failed, the means, the figures.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
from exo_drake.runs.run_folder import atomic_output, write_text

from exo_drake.experiments.protocol import style

JOINTS = ("hip", "knee")
PHASES = ("stance", "swing")
# (label, column pattern) of the figures' two series
SERIES = (("paper basis (whole-body estimate)", "paper_basis_nm_per_kg.{j}.{p}"),
          ("ground truth", "interaction_torque_nm_per_kg.{j}.{p}.true"))
SERIES_QUANTITIES = ("tau_wb", "tau_true")   # style.QUANTITIES of SERIES


def flatten(d: dict, prefix: str = "") -> dict:
    """Nested dict -> {dotted key: leaf}."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def results_table(result) -> pd.DataFrame:
    rows = []
    for t in result.trials:
        st = result.status.get(t.key, {"status": "cancelled", "error": "not run"})
        row = {"point": t.point, "seed_index": t.seed_index,
               "seed": t.scenario.seed, **t.values, "status": st["status"],
               "error": st.get("error"), "out_dir": t.out_dir}
        m = Path(t.out_dir) / "metrics.json"
        if st["status"] == "ok" and m.is_file():
            row.update(flatten(json.loads(m.read_text())))
        rows.append(row)
    return pd.DataFrame(rows)


def _condition(row) -> str:
    """The protocol condition of a trial's metrics (no controller or no
    drive: no-drive), for its colour."""
    ctrl, drive = row.get("controller"), row.get("drive")
    if ctrl == "none" or drive == "no-drive":
        return "no-drive"
    return str(ctrl) if isinstance(ctrl, str) else "wecc"


def _figure(df: pd.DataFrame, field: str, path: Path) -> bool:
    ok = df[df.status == "ok"]
    cols = [pat.format(j=j, p=p) for _, pat in SERIES for j in JOINTS
            for p in PHASES]
    if ok.empty or not any(c in ok and ok[c].notna().any() for c in cols):
        return False
    numeric = pd.api.types.is_numeric_dtype(ok[field])
    cats = list(dict.fromkeys(ok[field]))
    x = ok[field].astype(float) if numeric else ok[field].map(cats.index)
    conds = ok.apply(_condition, axis=1)
    with style.figure_style():
        fig, axes = style.new_figure(len(JOINTS), len(PHASES), (9, 6),
                                     sharex=True)
        for i, j in enumerate(JOINTS):
            for k, p in enumerate(PHASES):
                ax = axes[i, k]
                for cond in dict.fromkeys(conds):
                    sel = conds == cond
                    for (key, pat) in zip(SERIES_QUANTITIES, (s[1] for s in SERIES)):
                        c = pat.format(j=j, p=p)
                        if c not in ok or not ok.loc[sel, c].notna().any():
                            continue
                        q = style.QUANTITIES[key]
                        y = ok.loc[sel, c].astype(float)
                        xs = x[sel]
                        ax.plot(xs, y, q.marker, color=style.color(cond),
                                alpha=0.35, ms=3)
                        mean = y.groupby(xs).mean()
                        ax.plot(mean.index, mean.values, ls=q.linestyle,
                                marker=q.marker, ms=4, color=style.color(cond),
                                label=f"{style.condition_name(cond)}, {q.short}")
                ax.set_title(f"{j} {p}")
                if k == 0:
                    ax.set_ylabel("mean |τ_int| per cycle [Nm/kg]")
                if i == len(JOINTS) - 1:
                    ax.set_xlabel(style.field_label(field))
                    if not numeric:
                        ax.set_xticks(range(len(cats)), [str(c) for c in cats])
        handles, labels = axes[0, 0].get_legend_handles_labels()
        for a in axes.flat:
            if not handles:
                handles, labels = a.get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="lower center", ncol=2)
        fig.suptitle(f"Mean |τ_int| per cycle against {field}; small markers: "
                     "trials, lines: means over seeds and the other fields")
        style.save(fig, path, rect=(0, 0.08, 1, 1))
    return True


def write_sweep_report(config, result, axes) -> dict:
    """results.csv, figures and report.md of ``result`` (a SweepResult) over
    the swept ``axes`` (``sweep.axes_of(config)``)."""
    out = Path(result.out_dir)
    df = results_table(result)
    with atomic_output(out / "results.csv") as tmp:
        df.to_csv(tmp, index=False)
    try:
        import pyarrow  # noqa: F401, PLC0415  (optional: parquet if installed)
        df.to_parquet(out / "results.parquet", index=False)
    except ImportError:
        pass
    figs = {}
    for a in axes:
        path = out / f"fig_{a.field}.png"
        if _figure(df, a.field, path):
            figs[a.field] = path.name
    n_ok = int((df.status == "ok").sum())
    resumed = sum(1 for s in result.status.values() if s.get("resumed"))
    failed = [(k, s) for k, s in result.status.items() if s["status"] == "error"]
    md = ["# exo_drake sweep", ""]
    if config.command:
        md += [f"Command: `{config.command}`", ""]
    md += [f"{len(df)} trial(s): {n_ok} finished ({resumed} from an earlier "
           f"run, {result.n_run} run now in {result.wall_time_s / 60:.1f} "
           "min).", ""]
    if result.interrupted:
        md += ["**Interrupted (Ctrl-C or SIGTERM): the unfinished trials are "
               "run by the same command again.**", ""]
    if failed:
        md += [f"**{len(failed)} trial(s) FAILED**: " + "; ".join(
            f"`{k}`: {s['error']}" for k, s in failed), ""]
    md += ["## Definition", ""]
    for a in axes:
        md.append(f"- `{a.field}` ({a.kind}): {', '.join(a.values)}")
    fixed = [*config.overrides,
             *[f"{k}={v}" for k, v in (("controller", config.controller),
                                       ("mode", config.mode)) if v]]
    md += [f"- fixed: {', '.join(f'`{o}`' for o in fixed) or 'none'}; "
           f"duration {config.duration:g} s; {config.seeds} seed(s) a point"
           + ("" if any(a.field == "sensors.torque_noise_std" for a in axes)
              else f"; gauge noise {config.noise:g} Nm"), ""]
    md += _means_table(df, [a.field for a in axes])
    if figs:
        md += ["## Figures", "", "Mean |τ_int| per cycle [Nm/kg] (metrics.json, "
               "Table VI's measure) on the paper's basis and in ground truth "
               "against each swept field; dots: trials, lines: means over "
               "seeds and the other fields.", ""]
        md += [f"![{f}]({p})" for f, p in figs.items()] + [""]
    md += ["## Trials", "", "| trial | status | run folder / error |",
           "|---|---|---|"]
    for _, r in df.iterrows():
        where = (os.path.relpath(r.out_dir, out) if r.status == "ok"
                 else (r.error or "–"))
        md.append(f"| {r.point}/seed{r.seed_index} | {r.status} | {where} |")
    write_text(out / "report.md", "\n".join(md) + "\n")
    return {"figures": figs, "n_ok": n_ok, "n": len(df)}


def _means_table(df: pd.DataFrame, fields: list[str]) -> list[str]:
    cols = [(f"{j} {p} {'basis' if s == 0 else 'true'}",
             pat.format(j=j, p=p))
            for s, (_, pat) in enumerate(SERIES) for j in JOINTS for p in PHASES]
    cols = [(n, c) for n, c in cols if c in df]
    ok = df[df.status == "ok"]
    if ok.empty or not cols:
        return []
    g = ok.groupby("point", sort=False)
    md = ["## Mean |τ_int| per point [Nm/kg] (mean over seeds)", "",
          "| " + " | ".join([*fields, "seeds", *(n for n, _ in cols)]) + " |",
          "|" + "---|" * (len(fields) + 1 + len(cols))]
    for point, rows in g:
        vals = [str(rows[f].iloc[0]) for f in fields]
        nums = []
        for _, c in cols:
            v = pd.to_numeric(rows[c], errors="coerce").mean()
            nums.append("–" if not np.isfinite(v) else f"{v:.3f}")
        md.append("| " + " | ".join([*vals, str(len(rows)), *nums]) + " |")
    return md + [""]

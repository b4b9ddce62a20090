"""``exo-drake sweep --protocol transparency|haptic``: the paper's protocol
at every point of a sweep.

Each point (the ``--grid`` / ``--random`` values of
:mod:`exo_drake.experiments.batch.sweep`) runs
:func:`~exo_drake.experiments.protocol.experiment.run_experiment` into
``OUT/points/<field=value,...>/``, a complete experiment folder. Outputs:
``results.csv`` (per point and condition the protocol's table cell, paper
basis and ground truth, with the paper's value), ``fig_<field>.png``,
``report.md``. Resumable per point (docs/sweeps.md, "--protocol").
"""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from exo_drake.experiments.protocol.options import (ExperimentConfig,
                                                    ExperimentError)
from exo_drake.experiments.protocol.experiment import (plan_trials,
                                                       run_experiment)
from exo_drake.experiments.batch.sweep import (LINK, PARAMS_PREFIX,
                                               SweepConfig, SweepError,
                                               _check_definition,
                                               _points, _value, axes_of,
                                               point_name,
                                               point_trial_overrides)
from exo_drake.experiments.batch.sweep_report import JOINTS, PHASES
from exo_drake.config.scenario import fields_clash
from exo_drake.experiments.protocol import style
from exo_drake.experiments.protocol.trial_analysis import EXPERIMENT_CONDITIONS
from exo_drake.logs import paper_values as pv
from exo_drake.runs.run_folder import atomic_output, write_text

PROTOCOLS = ("transparency", "haptic")
# results.json keys of the protocol's table: (paper basis, ground truth)
TABLE_KEYS = {"transparency": ("paper_basis_interaction_torque_nm_per_kg",
                               "interaction_torque_nm_per_kg"),
              "haptic": ("paper_basis_tracking_error_nm_per_kg",
                         "tracking_error_nm_per_kg")}
PAPER_TABLE: dict[str, dict] = {"transparency": pv.TABLE_VI,
                               "haptic": pv.TABLE_VIII}


@dc.dataclass
class ProtocolPoint:
    """One point: its values and the experiment run at it."""

    point: str
    values: dict
    experiment: ExperimentConfig
    out_dir: str
    finished: bool = False
    status: str = "planned"
    error: str | None = None


def _finished(out: Path, n_trials: int) -> bool:
    f = out / "results.json"
    try:
        r = json.loads(f.read_text())
    except (OSError, ValueError):
        return False
    run = r.get("run", {})
    return (run.get("n_tasks") == n_trials and run.get("n_ok") == n_trials
            and not run.get("interrupted"))


def plan_protocol_sweep(config: SweepConfig, out_dir: str | Path, *,
                        overwrite: bool = False) -> list[ProtocolPoint]:
    """Every point's experiment (validated), marked ``finished`` when its
    folder already holds it. ``SweepError`` names the bad flag or field."""
    config.validate()
    if config.protocol not in PROTOCOLS:
        raise SweepError(f"--protocol: one of {list(PROTOCOLS)}, got "
                         f"{config.protocol!r}")
    for flag, v in (("--controller", config.controller),
                    ("--mode", config.mode)):
        if v:
            raise SweepError(f"{flag}: the protocol sets the conditions; "
                             "leave it out with --protocol")
    axes = axes_of(config)
    for f in (f for a in axes for f in a.field.split(LINK)):
        # the conditions' fields, whichever spelling (controller.mode too)
        if any(fields_clash(f, k) for k in ("controller", "mode", "drive",
                                      "subject")):
            raise SweepError(f"--grid {f}: the protocol sets it")
    out = Path(out_dir)
    _check_definition(out, config, overwrite)
    fixed = [o for o in config.overrides if not o.startswith(PARAMS_PREFIX)]
    points = []
    for point in _points(axes):
        name = point_name(point)
        pdir = out / "points" / name
        over = point_trial_overrides(config, point, pdir, fixed)
        ecfg = ExperimentConfig(
            experiments=(config.protocol,), subjects=config.subjects,
            trials=config.seeds, duration=float(config.duration),
            jobs=config.jobs, seed=config.seed,
            overrides=tuple([*fixed, *over]),
            scenario_file=config.scenario_file, progress=config.progress,
            noise=config.noise, scheduler=config.scheduler,
            command=config.command)
        try:
            n = len(plan_trials(ecfg.validate(), pdir))
        except ExperimentError as e:
            raise SweepError(f"{name}: {str(e).splitlines()[0]}") from e
        points.append(ProtocolPoint(
            name, {f: _value(v) for f, v in point}, ecfg, str(pdir),
            finished=not overwrite and _finished(pdir, n)))
    return points


@dc.dataclass
class ProtocolSweepResult:
    out_dir: Path
    points: list
    table: pd.DataFrame
    interrupted: bool
    n_run: int

    @property
    def failed(self) -> list[str]:
        return [p.point for p in self.points if p.status == "error"]


def run_protocol_sweep(config: SweepConfig, points: Sequence[ProtocolPoint],
                       out_dir: str | Path) -> ProtocolSweepResult:
    """Run the unfinished points one after the other (each on its own
    Dask cluster of ``--jobs`` workers), then the table and report."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "sweep.json", json.dumps(config.definition(), indent=1))
    interrupted, n_run = False, 0
    for p in points:
        if p.finished:
            p.status = "ok"
            continue
        if interrupted:
            p.status = "cancelled"
            continue
        try:
            r = run_experiment(p.experiment, p.out_dir)
        except Exception as e:   # reported per point, the others go on
            p.status, p.error = "error", f"{type(e).__name__}: {e}"
            continue
        n_run += 1
        interrupted = r.interrupted
        bad = [k for k, o in r.outcomes.items() if o.status != "ok"]
        p.status = "interrupted" if interrupted else ("error" if bad else "ok")
        if bad:
            p.error = f"{len(bad)} trial(s) not ok: {', '.join(bad)}"
    protocol = str(config.protocol)   # checked by plan_protocol_sweep
    table = protocol_table(protocol, points)
    with atomic_output(out / "results.csv") as tmp:
        table.to_csv(tmp, index=False)
    fields = [a.field for a in axes_of(config)]
    figs = [f for f in fields if _figure(protocol, table, f,
                                         out / f"fig_{f}.png")]
    _report(config, points, table, fields, figs, out, interrupted)
    return ProtocolSweepResult(out, list(points), table, interrupted, n_run)


def protocol_table(protocol: str, points: Sequence[ProtocolPoint]
                   ) -> pd.DataFrame:
    """One row per point and condition (module docstring)."""
    basis_key, true_key = TABLE_KEYS[protocol]
    rows = []
    for p in points:
        f = Path(p.out_dir) / "results.json"
        res = json.loads(f.read_text()).get(protocol, {}) if f.is_file() \
            else {}
        for c in EXPERIMENT_CONDITIONS[protocol]:
            row = {"point": p.point, **p.values, "condition": c,
                   "status": p.status}
            for j in JOINTS:
                for ph in PHASES:
                    cell = f"{j}/{ph}"
                    for label, key in (("basis", basis_key),
                                       ("true", true_key)):
                        v = res.get(key, {}).get(cell, {}).get("mean", {}).get(c)
                        row[f"{j}.{ph}.{label}"] = (float(v) if v is not None
                                                    and np.isfinite(v)
                                                    else None)
                    paper = PAPER_TABLE[protocol].get((j, ph), {}).get(c)
                    row[f"{j}.{ph}.paper"] = (None if paper is None
                                              else float(paper[0]))
            rows.append(row)
    return pd.DataFrame(rows)


def _figure(protocol: str, df: pd.DataFrame, field: str, path: Path) -> bool:
    if field not in df or df.empty:
        return False
    x = pd.to_numeric(df[field], errors="coerce")
    numeric = bool(x.notna().all())
    basis, truth = style.QUANTITIES["tau_wb"], style.QUANTITIES["tau_true"]
    measure = ("mean |τ_int| per cycle" if protocol == "transparency"
               else "mean |τ_int − τ_int*| per cycle")
    with style.figure_style():
        fig, axes = style.new_figure(len(JOINTS), len(PHASES), (9, 6.5))
        for i, j in enumerate(JOINTS):
            for k, ph in enumerate(PHASES):
                ax = axes[i][k]
                for c in EXPERIMENT_CONDITIONS[protocol]:
                    d = df[df.condition == c].copy()
                    d["_x"] = x[d.index] if numeric else d[field].astype(str)
                    d = d.sort_values("_x")
                    col = style.color(c)
                    name = style.condition_name(c)
                    ax.plot(d["_x"], d[f"{j}.{ph}.basis"].astype(float),
                            ls=basis.linestyle, marker=basis.marker, color=col,
                            ms=4, label=f"{name}, {basis.short}")
                    ax.plot(d["_x"], d[f"{j}.{ph}.true"].astype(float),
                            ls=truth.linestyle, marker=truth.marker, color=col,
                            ms=3, label=f"{name}, {truth.short}")
                    paper = d[f"{j}.{ph}.paper"].dropna()
                    if len(paper):
                        ax.axhline(float(paper.iloc[0]), color=col, lw=0.7,
                                   ls=":")
                ax.set_title(f"{j} {ph}")
                ax.set_xlabel(style.field_label(field))
                ax.set_ylabel(f"{measure} [Nm/kg]")
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=3)
        title = ("Table VI: mean |τ_int| per cycle" if protocol == "transparency"
                 else "Table VIII: tracking error")
        fig.suptitle(f"{title} against {field}; dashed: {basis.short}, "
                     f"solid: {truth.short}, dotted: the paper's value")
        style.save(fig, path, rect=(0, 0.1, 1, 1))
    return True


def _report(config: SweepConfig, points, df: pd.DataFrame, fields, figs,
            out: Path, interrupted: bool) -> None:
    md = [f"# exo_drake sweep of the {config.protocol} protocol", ""]
    if config.command:
        md += [f"Command: `{config.command}`", ""]
    n_ok = sum(p.status == "ok" for p in points)
    md += [f"{len(points)} point(s), {n_ok} complete; each the {config.protocol}"
           f" protocol on {config.subjects} subject(s) x {config.seeds} "
           f"trial(s) of {config.duration:g} s (its folder under points/ has "
           "the full experiment report).", ""]
    if interrupted:
        md += ["**Interrupted: the same command again resumes.**", ""]
    for p in points:
        if p.status not in ("ok",):
            md += [f"- `{p.point}`: {p.status} {p.error or ''}".rstrip()]
    cells = [f"{j}.{ph}" for j in JOINTS for ph in PHASES]
    md += ["", "Each cell: paper basis / ground truth [Nm/kg] (paper).", "",
           "| " + " | ".join([*fields, "condition", *cells]) + " |",
           "|" + "---|" * (len(fields) + 1 + len(cells))]
    for _, r in df.iterrows():
        def cell(c):
            b, t, p = r[f"{c}.basis"], r[f"{c}.true"], r[f"{c}.paper"]
            s = "–" if b is None or pd.isna(b) else f"{b:.3f}"
            s += " / " + ("–" if t is None or pd.isna(t) else f"{t:.3f}")
            return s + ("" if p is None or pd.isna(p) else f" ({p:g})")
        md.append("| " + " | ".join([*(str(r[f]) for f in fields),
                                     r.condition, *(cell(c) for c in cells)])
                  + " |")
    md += [""] + [f"![{f}](fig_{f}.png)" for f in figs] + [""]
    write_text(out / "report.md", "\n".join(md) + "\n")

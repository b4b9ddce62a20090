"""Figures of Section V as PNG (matplotlib, object API, Agg canvas).

No pyplot and no global backend switch: each function builds a
``matplotlib.figure.Figure``, draws and saves it, so importing this module
never changes anyone's matplotlib state and it runs headless.

Every function takes the per-trial :class:`exo_drake.experiments.protocol.trial_analysis.TrialAnalysis`
list (or the pooled tables built from it) and a file path, and returns the
path. Conditions are drawn in ``CONDITION_ORDER`` with fixed colours.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from exo_drake.logs.paper_values import CONDITION_LABELS, CONDITION_NAMES
from exo_drake.experiments.protocol.statistics import remove_intersubject_variability
from exo_drake.runs.run_folder import atomic_output

if TYPE_CHECKING:  # pragma: no cover
    from exo_drake.experiments.protocol.trial_analysis import TrialAnalysis

CONDITION_ORDER = ("no-drive", "simplified", "wecc")
COLORS = {"no-drive": "#7f7f7f", "simplified": "#1f77b4", "wecc": "#d62728"}
JOINT_TITLES = {"hip": "Hip", "knee": "Knee", "ankle": "Ankle"}
PHASE_TITLES = {"stance": "Stance", "swing": "Swing", "whole": "Whole cycle"}
X = np.linspace(0.0, 100.0, 101)


def _new(nrows: int, ncols: int, size: tuple[float, float]):
    fig = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    with atomic_output(path) as tmp:   # whole or absent (run_folder.py)
        fig.savefig(tmp, format="png")
    return path


def _name(c: str) -> str:
    return f"{CONDITION_NAMES.get(c, c)} ({CONDITION_LABELS[c]})" \
        if c in CONDITION_LABELS else c


def pooled_curves(analyses: Iterable["TrialAnalysis"], signal: str, joint: str,
                  *, scale_by_mass: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Stack the stored curves of ``signal``/``joint`` of ``analyses``;
    ``scale_by_mass`` multiplies Nm/kg curves back to Nm. Returns (curves,
    stance fractions)."""
    cs, fr = [], []
    for a in analyses:
        c = a.curves.get(signal, {}).get(joint)
        if c is None or c.shape[0] == 0:
            continue
        cs.append(c * (a.meta.body_mass if scale_by_mass else 1.0))
        fr.append(a.stance_fraction)
    if not cs:
        return np.zeros((0, X.size)), np.zeros(0)
    return np.vstack(cs), np.concatenate(fr)


def _band(ax, curves: np.ndarray, color: str, label: str, ls: str = "-"):
    m = curves.mean(axis=0)
    s = curves.std(axis=0, ddof=1) if curves.shape[0] > 1 else np.zeros_like(m)
    ax.plot(X, m, color=color, ls=ls, lw=1.6, label=f"{label} (n={curves.shape[0]})")
    ax.fill_between(X, m - s, m + s, color=color, alpha=0.2, lw=0)


def _curve_panel(ax, by_cond: Mapping[str, Sequence["TrialAnalysis"]], signal: str,
                 joint: str, ylabel: str, *, scale_by_mass: bool = False):
    toe = []
    for c in CONDITION_ORDER:
        if c not in by_cond:
            continue
        curves, fr = pooled_curves(by_cond[c], signal, joint,
                                   scale_by_mass=scale_by_mass)
        if curves.shape[0]:
            _band(ax, curves, COLORS[c], _name(c))
            toe.extend(fr.tolist())
    if toe:
        ax.axvline(100 * float(np.mean(toe)), color="k", lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlim(0, 100)
    ax.set_xlabel("gait cycle [%] (heel strike to heel strike; dotted: toe-off)")
    ax.set_ylabel(ylabel)
    ax.set_title(JOINT_TITLES[joint])


def _stars(p: float) -> str:
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else ""


def _pair_stars(ax, pairs: Mapping[tuple[str, str], float], pos: Mapping[str, float],
                present: Sequence[str], top: float, span: float):
    h = 0
    for i, a in enumerate(present):
        for b in present[i + 1:]:
            p = pairs.get((a, b), pairs.get((b, a)))
            s = _stars(p) if p is not None else ""
            if not s:
                continue
            h += 1
            y = top + 0.08 * span * h
            ax.plot([pos[a], pos[b]], [y, y], color="k", lw=0.7)
            ax.text(0.5 * (pos[a] + pos[b]), y, s, ha="center", va="bottom",
                    fontsize=7)


def _box_panel(ax, df: pd.DataFrame, value: str, joint: str,
               conditions: Sequence[str], ylabel: str,
               pairwise_p: Mapping[str, Mapping[tuple[str, str], float]] | None):
    """Box plots of the adjusted per-cycle values, grouped by phase; stars
    (* p<0.05, ** p<0.01, *** p<0.001) from ``pairwise_p["joint/phase"]``
    (Tukey HSD, or the ANOVA p for two conditions, as in the paper)."""
    d = df[(df["joint"] == joint)]
    width = 0.8 / max(1, len(conditions))
    ticks = []
    # Significance bars are spaced by the panel's whole data range (not one
    # phase's, which can be tiny and stack the bars on top of each other).
    panel = d[d["condition"].isin(conditions)][value].to_numpy(dtype=float)
    panel = panel[np.isfinite(panel)]
    panel_span = float(np.ptp(panel)) if panel.size else 0.0
    for k, ph in enumerate(("stance", "swing", "whole")):
        dp = d[(d["phase"] == ph) & d["condition"].isin(conditions)].copy()
        if dp.empty:
            continue
        dp["_adj"] = remove_intersubject_variability(dp, value)
        present = [c for c in conditions if (dp["condition"] == c).any()]
        pos = {c: k + (i - (len(conditions) - 1) / 2) * width
               for i, c in enumerate(conditions)}
        for c in present:
            vals = dp.loc[dp["condition"] == c, "_adj"].to_numpy()
            bp = ax.boxplot([vals], positions=[pos[c]], widths=width * 0.8,
                            patch_artist=True, showfliers=False)
            for patch in bp["boxes"]:
                patch.set_facecolor(COLORS.get(c, "C0"))
                patch.set_alpha(0.6)
        ticks.append((k, PHASE_TITLES[ph]))
        pairs = (pairwise_p or {}).get(f"{joint}/{ph}", {})
        if pairs:
            hi = float(dp["_adj"].quantile(0.99))
            span = panel_span or float(hi - dp["_adj"].quantile(0.01)) or abs(hi) or 1.0
            _pair_stars(ax, pairs, pos, present, hi, span)
    ax.set_xticks([k for k, _ in ticks], [t for _, t in ticks])
    ax.set_ylabel(ylabel)
    ax.set_title(JOINT_TITLES[joint])
    # Head room for a one-row legend above the boxes and their stars.
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.18 * (hi - lo))
    handles = [ax.plot([], [], color=COLORS[c], lw=6, alpha=0.6)[0]
               for c in conditions]
    ax.legend(handles, [_name(c) for c in conditions], fontsize=7,
              loc="upper center", ncol=len(conditions), frameon=False)


def _by_condition(analyses, experiment: str, subject: str | None = None):
    out: dict[str, list] = {}
    for a in analyses:
        if a.meta.experiment != experiment:
            continue
        if subject is not None and a.meta.subject != subject:
            continue
        out.setdefault(a.meta.condition, []).append(a)
    return out


def interaction_figure(analyses: Sequence["TrialAnalysis"], cycles: pd.DataFrame,
                       path: str | Path, *, experiment: str, signal: str,
                       value: str, conditions: Sequence[str],
                       representative: str | None, ylabel: str,
                       title: str,
                       pairwise_p: Mapping[str, Mapping[tuple[str, str], float]]
                       | None = None) -> Path:
    """Figs. 5 and 8: top row the signal vs normalised gait cycle (mean ±
    SD over every cycle of both legs of the ``representative`` subject),
    bottom row box plots per phase of the per-cycle mean absolute values
    after removing inter-subject variability (all subjects)."""
    fig, ax = _new(2, 2, (11, 7.5))
    by = _by_condition(analyses, experiment, representative)
    for j, joint in enumerate(("hip", "knee")):
        _curve_panel(ax[0, j], by, signal, joint, ylabel)
        _box_panel(ax[1, j], cycles[cycles["experiment"] == experiment], value,
                   joint, conditions, "mean |.| per cycle [Nm/kg]", pairwise_p)
    ax[0, 0].legend(fontsize=7)
    fig.suptitle(title + (f" — curves: subject {representative}"
                          if representative else ""), fontsize=10)
    return _save(fig, path)


def desired_torque_figure(analyses: Sequence["TrialAnalysis"],
                          path: str | Path) -> Path:
    """Fig. 7: desired interaction torque τ_int* (Nm) over the gait cycle,
    haptic trials, both legs and all subjects, per condition."""
    fig, ax = _new(1, 2, (11, 4))
    by = _by_condition(analyses, "haptic")
    for j, joint in enumerate(("hip", "knee")):
        _curve_panel(ax[0, j], by, "tau_desired", joint, "τ_int* [Nm]",
                     scale_by_mass=True)
    ax[0, 0].legend(fontsize=7)
    fig.suptitle("Desired interaction torque of the rendered springs and "
                 "dampers (Table V, 5 Hz filter)", fontsize=10)
    return _save(fig, path)


def hip_power_figure(analyses: Sequence["TrialAnalysis"], path: str | Path) -> Path:
    """Fig. 9: hip interaction power τ_int · q̇ [W/kg] during transparency
    (positive: the user works on the exo = resistance; negative: assist)."""
    fig, ax = _new(1, 1, (7, 4))
    by = _by_condition(analyses, "transparency")
    _curve_panel(ax[0, 0], by, "power", "hip", "hip interaction power [W/kg]")
    ax[0, 0].legend(fontsize=7)
    ax[0, 0].set_title("Hip interaction power (+ resistance, − assistance)")
    return _save(fig, path)


def gamma_figure(analyses: Sequence["TrialAnalysis"], path: str | Path) -> Path | None:
    """Fig. 10: WECC interaction torque estimate with the measured GRF
    direction γ = Fx/Fz vs γ = 0, transparency trials of all subjects.
    Returns ``None`` (no file) when no trial logged the γ = 0 estimate."""
    trials = [a for a in analyses if a.meta.experiment == "transparency"
              and a.meta.condition == "wecc" and "tau_est_gamma0" in a.curves]
    if not trials:
        return None
    fig, ax = _new(1, 2, (11, 4))
    for j, joint in enumerate(("hip", "knee")):
        for sig, col, lab in (("tau_est", "#d62728", "γ = Fx/Fz (measured)"),
                              ("tau_est_gamma0", "#2ca02c", "γ = 0")):
            curves, _ = pooled_curves(trials, sig, joint)
            if curves.shape[0]:
                _band(ax[0, j], curves, col, lab)
        ax[0, j].axhline(0.0, color="k", lw=0.5)
        ax[0, j].set_xlim(0, 100)
        ax[0, j].set_xlabel("gait cycle [%]")
        ax[0, j].set_ylabel("estimated τ_int [Nm/kg]")
        ax[0, j].set_title(JOINT_TITLES[joint])
    ax[0, 0].legend(fontsize=7)
    fig.suptitle("WECC estimate: measured GRF direction vs horizontal GRF "
                 "neglected", fontsize=10)
    return _save(fig, path)


def joint_position_figure(analyses: Sequence["TrialAnalysis"], path: str | Path,
                          *, representative: str | None) -> Path:
    """Fig. 12: hip and knee angles [deg] over the gait cycle for the
    simplified and WECC controllers, transparency (solid) and haptic
    rendering (dashed), one representative subject."""
    fig, ax = _new(1, 2, (11, 4))
    for j, joint in enumerate(("hip", "knee")):
        for exp, ls in (("transparency", "-"), ("haptic", "--")):
            by = _by_condition(analyses, exp, representative)
            for c in ("simplified", "wecc"):
                curves, _ = pooled_curves(by.get(c, []), "q", joint)
                if curves.shape[0]:
                    _band(ax[0, j], np.degrees(curves), COLORS[c],
                          f"{_name(c)} {exp}", ls)
        ax[0, j].set_xlim(0, 100)
        ax[0, j].set_xlabel("gait cycle [%]")
        ax[0, j].set_ylabel("exo joint angle [deg] (hip + flexion, knee − flexion)")
        ax[0, j].set_title(JOINT_TITLES[joint])
    if ax[0, 0].get_legend_handles_labels()[0]:  # no complete cycle: no curve
        ax[0, 0].legend(fontsize=7)
    return _save(fig, path)


def human_effort_figure(table: pd.DataFrame, path: str | Path, *, unit: str,
                        pairwise_p: Mapping[str, Mapping[tuple[str, str], float]]
                        | None = None) -> Path:
    """Fig. 6 stand-in: mean (SD) of the person's mean |joint torque| per
    cycle, normalised (column ``effort_norm``), bars per joint and
    condition with Tukey HSD stars from ``pairwise_p[joint]``; ``table``
    holds whole-cycle rows of the transparency trials."""
    joints = [j for j in ("hip", "knee", "ankle") if (table["joint"] == j).any()]
    conds = [c for c in CONDITION_ORDER if (table["condition"] == c).any()]
    fig, ax = _new(1, 1, (8, 4))
    a = ax[0, 0]
    w = 0.8 / max(1, len(conds))
    for k, joint in enumerate(joints):
        d = table[table["joint"] == joint].copy()
        d["_adj"] = remove_intersubject_variability(d, "effort_norm")
        for i, c in enumerate(conds):
            vals = d.loc[d["condition"] == c, "_adj"]
            x = k + (i - (len(conds) - 1) / 2) * w
            a.bar(x, vals.mean(), w * 0.9, yerr=vals.std(ddof=1) if len(vals) > 1 else 0,
                  color=COLORS[c], alpha=0.8, capsize=3,
                  label=_name(c) if k == 0 else None)
        pairs = (pairwise_p or {}).get(joint, {})
        if pairs:
            g = d.groupby("condition")["_adj"]
            top = float((g.mean() + g.std().fillna(0)).max())
            pos = {c: k + (i - (len(conds) - 1) / 2) * w for i, c in enumerate(conds)}
            _pair_stars(a, pairs, pos, conds, top, abs(top) or 1.0)
    a.set_xticks(range(len(joints)), [JOINT_TITLES[j] for j in joints])
    a.set_ylabel(f"person's mean |joint torque| [{unit}]")
    a.set_title("Human effort during transparency (simulation stand-in for "
                "the EMG of Fig. 6)")
    a.legend(fontsize=7)
    return _save(fig, path)

"""Figures of Section V as PNG (matplotlib object API, Agg canvas; no pyplot).

Each function takes the per-trial
:class:`~exo_drake.experiments.protocol.trial_analysis.TrialAnalysis` list and
a path, draws inside :func:`~exo_drake.experiments.protocol.style.figure_style`
and returns the path. Box plots (Figs. 5, 8): per-cycle values after
removing inter-subject variability, dots the per-trial means; significance
marks only from a test on per-trial means (``pairwise_p``).
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.experiments.protocol import style
from exo_drake.experiments.protocol.statistics import remove_intersubject_variability
from exo_drake.experiments.protocol.style import (CONDITION_ORDER,
                                                  GAIT_CYCLE_LABEL, QUANTITIES,
                                                  color, condition_handles,
                                                  condition_name, figure_style,
                                                  new_figure, save)

if TYPE_CHECKING:  # pragma: no cover
    from exo_drake.experiments.protocol.trial_analysis import TrialAnalysis

JOINT_TITLES = {"hip": "Hip", "knee": "Knee", "ankle": "Ankle"}
PHASE_TITLES = {"stance": "Stance", "swing": "Swing", "whole": "Whole cycle"}
X = np.linspace(0.0, 100.0, 101)
BOX_ALPHA = 0.55
PHASES = ("stance", "swing", "whole")


def pooled_curves(analyses: Iterable["TrialAnalysis"], signal: str, joint: str,
                  *, scale_by_mass: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Stack the stored curves of ``signal``/``joint`` of ``analyses``;
    ``scale_by_mass`` multiplies Nm/kg curves back to Nm. Returns (curves,
    stance fractions)."""
    cs, fr = [], []
    for a in analyses:
        c = a.curves.get(signal, {}).get(joint)
        if c is None or c.shape[0] == 0 or not np.all(np.isfinite(c)):
            continue
        cs.append(c * (a.meta.body_mass if scale_by_mass else 1.0))
        fr.append(a.stance_fraction)
    if not cs:
        return np.zeros((0, X.size)), np.zeros(0)
    return np.vstack(cs), np.concatenate(fr)


def _band(ax, curves: np.ndarray, colour: str, label: str, ls: str = "-",
          *, band: bool = True):
    m = curves.mean(axis=0)
    s = curves.std(axis=0, ddof=1) if curves.shape[0] > 1 else np.zeros_like(m)
    ax.plot(X, m, color=colour, ls=ls, label=f"{label} (n={curves.shape[0]})")
    if band:
        ax.fill_between(X, m - s, m + s, color=colour, alpha=0.18, lw=0)


def curve_panel(ax, by_cond: Mapping[str, Sequence["TrialAnalysis"]],
                 signals: Sequence[str], joint: str, ylabel: str, *,
                 scale_by_mass: bool = False, legend_quantity: bool = False):
    """Mean ± SD over cycles of each condition, one line style per signal
    (``style.QUANTITIES``; the first signal has the SD band)."""
    toe = []
    for c in CONDITION_ORDER:
        if c not in by_cond:
            continue
        for k, sig in enumerate(signals):
            curves, fr = pooled_curves(by_cond[c], sig, joint,
                                       scale_by_mass=scale_by_mass)
            if not curves.shape[0]:
                continue
            q = QUANTITIES.get(sig)
            label = condition_name(c) + (f", {q.short}" if legend_quantity and q
                                         else "")
            _band(ax, curves, color(c), label, q.linestyle if q else "-",
                  band=k == 0)
            if k == 0:
                toe.extend(fr.tolist())
    if toe:
        ax.axvline(100 * float(np.mean(toe)), color="k", lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlim(0, 100)
    ax.set_xlabel(GAIT_CYCLE_LABEL + "; dotted line: toe-off")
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
            y = top + 0.07 * span * h
            ax.plot([pos[a], pos[b]], [y, y], color="k", lw=0.7)
            ax.text(0.5 * (pos[a] + pos[b]), y, s, ha="center", va="bottom",
                    fontsize=7)


def trial_means(d: pd.DataFrame, value: str) -> pd.DataFrame:
    """The per-trial means of the adjusted column ``value`` of ``d``: the
    samples of the project's tests (one per trial)."""
    return (d.groupby(["condition", "subject", "trial"], sort=False)[value]
            .mean().reset_index())


def _box_panel(ax, df: pd.DataFrame, value: str, joint: str,
               conditions: Sequence[str], ylabel: str,
               pairwise_p: Mapping[str, Mapping[tuple[str, str], float]] | None):
    """Boxes of the adjusted per-cycle values, grouped by phase, with the
    per-trial means as dots; stars (* p<0.05, ** p<0.01, *** p<0.001) from
    ``pairwise_p["joint/phase"]`` (Tukey HSD on the per-trial means, or the
    ANOVA p for two conditions, as in the paper)."""
    d = df[(df["joint"] == joint)]
    width = 0.8 / max(1, len(conditions))
    ticks = []
    panel = d[d["condition"].isin(conditions)][value].to_numpy(dtype=float)
    panel = panel[np.isfinite(panel)]
    panel_span = float(np.ptp(panel)) if panel.size else 0.0
    for k, ph in enumerate(PHASES):
        dp = d[(d["phase"] == ph) & d["condition"].isin(conditions)].copy()
        dp = dp[np.isfinite(dp[value].astype(float))]
        if dp.empty:
            continue
        dp["_adj"] = remove_intersubject_variability(dp, value)
        means = trial_means(dp, "_adj")
        present = [c for c in conditions if (dp["condition"] == c).any()]
        pos = {c: k + (i - (len(conditions) - 1) / 2) * width
               for i, c in enumerate(conditions)}
        for c in present:
            vals = dp.loc[dp["condition"] == c, "_adj"].to_numpy()
            _box_or_points(ax, vals, pos[c], width * 0.8, color(c))
            m = means.loc[means["condition"] == c, "_adj"].to_numpy()
            jitter = np.linspace(-0.15, 0.15, m.size) * width if m.size > 1 \
                else np.zeros(m.size)
            ax.plot(pos[c] + jitter, m, "o", ms=3.5, mfc="white", mec="k",
                    mew=0.8, zorder=5)
        ticks.append((k, PHASE_TITLES[ph]))
        pairs = (pairwise_p or {}).get(f"{joint}/{ph}", {})
        if pairs:
            hi = float(dp["_adj"].max())
            span = panel_span or abs(hi) or 1.0
            _pair_stars(ax, pairs, pos, present, hi, span)
    ax.set_xticks([k for k, _ in ticks], [t for _, t in ticks])
    ax.set_xlabel("gait phase")
    ax.set_ylabel(ylabel)
    ax.set_title(JOINT_TITLES[joint])
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.22 * (hi - lo))
    handles = condition_handles(conditions, alpha=BOX_ALPHA)
    handles.append(ax.plot([], [], "o", ms=3.5, mfc="white", mec="k",
                           mew=0.8, label="trial mean")[0])
    ax.legend(handles=handles, loc="upper center", ncol=len(handles),
              fontsize=6.5, handlelength=1.2, columnspacing=0.8)


MIN_BOX = 5   # fewer values than this: drawn one by one, not as a box


def _box_or_points(ax, vals: np.ndarray, x: float, width: float,
                   colour: str) -> None:
    """A box of ``vals`` (quartiles, whiskers at 1.5 IQR, outliers) in the
    condition's colour, or, with fewer than ``MIN_BOX`` values, the values
    themselves as small filled markers of that colour (a box of two or
    three values would hide them)."""
    if vals.size >= MIN_BOX:
        bp = ax.boxplot([vals], positions=[x], widths=width,
                        patch_artist=True, showfliers=True,
                        flierprops={"markersize": 2, "alpha": 0.5},
                        medianprops={"color": "k", "lw": 1.0})
        for patch in bp["boxes"]:
            patch.set_facecolor(colour)
            patch.set_alpha(BOX_ALPHA)
    else:
        off = (np.linspace(-0.3, 0.3, vals.size) * width if vals.size > 1
               else np.zeros(vals.size))
        ax.plot(x + off, vals, "s", ms=4, color=colour, alpha=0.8)
    ax.text(x, 0.0, f"n={vals.size}", transform=ax.get_xaxis_transform(),
            ha="center", va="bottom", fontsize=5.5, color="0.3")


def by_condition(analyses, experiment: str, subject: str | None = None):
    out: dict[str, list] = {}
    for a in analyses:
        if a.meta.experiment != experiment:
            continue
        if subject is not None and a.meta.subject != subject:
            continue
        out.setdefault(a.meta.condition, []).append(a)
    return out


def _has(analyses, signal: str) -> bool:
    return any(np.size(a.curves.get(signal, {}).get("hip", np.zeros(0)))
               and np.all(np.isfinite(a.curves[signal]["hip"]))
               for a in analyses)


def _has_column(cycles: pd.DataFrame, value: str) -> bool:
    return value in cycles and bool(cycles[value].notna().any())


BOX_NOTE = ("boxes (or, under 5 values, squares): per-cycle values of both "
            "legs after removing inter-subject variability, n cycles; open "
            "dots: trial means")


def _stars_note(pairwise_p) -> str:
    return ("; stars: Tukey HSD on the trial means (* p<0.05, ** p<0.01, "
            "*** p<0.001)" if pairwise_p else "; no significance marks: no "
            "test on independent samples")


def interaction_figure(analyses: Sequence["TrialAnalysis"], cycles: pd.DataFrame,
                       path: str | Path, *, experiment: str,
                       basis: str | None, truth: str | None,
                       felt: str | None = None,
                       conditions: Sequence[str],
                       representative: str | None, title: str,
                       error: bool = False,
                       pairwise_p: Mapping[str, Mapping[str, Mapping[tuple[str, str], float]]]
                       | None = None) -> Path:
    """Figs. 5 and 8 in the paper's form (curves over the gait cycle above,
    boxes per phase below), one block of rows per basis: the paper's basis
    ``basis`` (the whole-body estimate: ``"tau_wb"`` for Fig. 5,
    ``"tracking_error_wb"`` for Fig. 8) and the ground truth ``truth``
    (``"tau_true"``, ``"tracking_error"``; with ``felt`` dotted beside it
    in the curves); a basis whose column is absent is left out. Curves:
    mean ± SD over every cycle of both legs of the ``representative``
    subject; boxes: all subjects. ``error``: the quantity is τ_int −
    τ_int* (Fig. 8), not τ_int. ``pairwise_p[value]["joint/phase"]``: the
    test's pair p values per box column."""
    blocks = [(v, curve_sigs) for v, curve_sigs in
              ((basis, [basis]), (truth, [truth] + ([felt] if felt else [])))
              if v is not None and _has_column(cycles, v)]
    if not blocks:
        raise ValueError("no per-cycle values of the paper's basis or the "
                         "ground truth to draw")
    by = by_condition(analyses, experiment, representative)
    exp_cycles = cycles[cycles["experiment"] == experiment]
    with figure_style():
        fig, ax = new_figure(2 * len(blocks), 2, (11, 3.6 * 2 * len(blocks)))
        for b, (value, sigs) in enumerate(blocks):
            sigs = [s for s in sigs if _has(analyses, _curve_name(s))]
            what = " and ".join(QUANTITIES[_BASE[v]].short for v in sigs)
            for j, joint in enumerate(("hip", "knee")):
                curve_panel(ax[2 * b, j], by, [_curve_name(s) for s in sigs],
                             joint, _axis(value, error, None),
                             legend_quantity=len(sigs) > 1)
                ax[2 * b, j].set_title(f"{JOINT_TITLES[joint]}: {what}")
                _box_panel(ax[2 * b + 1, j], exp_cycles, value, joint,
                           conditions, _axis(value, error, "mean"),
                           (pairwise_p or {}).get(value))
                ax[2 * b + 1, j].set_title(
                    f"{JOINT_TITLES[joint]}: {QUANTITIES[_BASE[value]].short}")
            ax[2 * b, 0].legend(loc="best")
        note = ((f"curves: subject {representative}, mean ± SD over cycles; "
                 if representative else "") + BOX_NOTE + _stars_note(pairwise_p))
        fig.suptitle(title + "\n" + textwrap.fill(note, 150))
        return save(fig, path)


_CURVES = {"tracking_error_wb": "tracking_error_wb"}


def _curve_name(value: str) -> str:
    """The curve signal of a per-cycle column (the same name)."""
    return _CURVES.get(value, value)


_BASE = {"tau_true": "tau_true", "tracking_error": "tau_true",
         "tau_wb": "tau_wb", "tracking_error_wb": "tau_wb",
         "felt": "felt", "tau_est": "tau_est", "tracking_error_est": "tau_est"}


def _axis(value: str, error: bool, measure: str | None) -> str:
    """Two lines: the quantity (``style.QUANTITIES``' short name: ground
    truth, felt, the paper's basis) and the measure with its unit."""
    q = QUANTITIES[_BASE[value]].short
    sym = "τ_int − τ_int*" if error else "τ_int"
    what = f"mean |{sym}| per cycle" if measure else sym
    return f"{q}\n{what} [Nm/kg]"


def desired_torque_figure(analyses: Sequence["TrialAnalysis"],
                          path: str | Path) -> Path:
    """Fig. 7: desired interaction torque τ_int* (Nm) over the gait cycle,
    haptic trials, both legs and all subjects, per condition."""
    by = by_condition(analyses, "haptic")
    with figure_style():
        fig, ax = new_figure(1, 2, (11, 4))
        for j, joint in enumerate(("hip", "knee")):
            curve_panel(ax[0, j], by, ["tau_desired"], joint,
                         "desired τ_int* (Table V spring-damper, 5 Hz "
                         "filter) [Nm]", scale_by_mass=True)
        ax[0, 0].legend()
        fig.suptitle("Desired interaction torque of the rendered springs and "
                     "dampers (Fig. 7), mean ± SD over cycles")
        return save(fig, path)


def hip_power_figure(analyses: Sequence["TrialAnalysis"], path: str | Path) -> Path:
    """Fig. 9: hip interaction power τ_int · q̇ [W/kg] during transparency
    (positive: the user works on the exo = resistance; negative: assist)."""
    by = by_condition(analyses, "transparency")
    with figure_style():
        fig, ax = new_figure(1, 1, (7, 4))
        curve_panel(ax[0, 0], by, ["power"], "hip",
                     "hip interaction power, ground-truth τ_int · q̇ [W/kg]")
        ax[0, 0].legend()
        ax[0, 0].set_title("Hip interaction power during transparency (Fig. 9;"
                           " + resistance, − assistance)")
        return save(fig, path)


def gamma_figure(analyses: Sequence["TrialAnalysis"], path: str | Path) -> Path | None:
    """Fig. 10: WECC interaction torque estimate with the measured GRF
    direction γ = Fx/Fz vs γ = 0, transparency trials of all subjects.
    Returns ``None`` (no file) when no trial logged the γ = 0 estimate."""
    trials = [a for a in analyses if a.meta.experiment == "transparency"
              and a.meta.condition == "wecc" and "tau_est_gamma0" in a.curves]
    if not trials:
        return None
    with figure_style():
        fig, ax = new_figure(1, 2, (11, 4))
        for j, joint in enumerate(("hip", "knee")):
            for sig, ls, lab in (("tau_est", "-", "γ = Fx/Fz (measured)"),
                                 ("tau_est_gamma0", "--", "γ = 0")):
                curves, _ = pooled_curves(trials, sig, joint)
                if curves.shape[0]:
                    _band(ax[0, j], curves, color("wecc"), f"WECC, {lab}", ls)
            ax[0, j].axhline(0.0, color="k", lw=0.5)
            ax[0, j].set_xlim(0, 100)
            ax[0, j].set_xlabel(GAIT_CYCLE_LABEL)
            ax[0, j].set_ylabel("WECC's estimate of τ_int (whole-body model) "
                                "[Nm/kg]")
            ax[0, j].set_title(JOINT_TITLES[joint])
        ax[0, 0].legend()
        fig.suptitle("WECC estimate: measured GRF direction vs horizontal GRF "
                     "neglected (Fig. 10), mean ± SD over cycles")
        return save(fig, path)


def joint_position_figure(analyses: Sequence["TrialAnalysis"], path: str | Path,
                          *, representative: str | None) -> Path:
    """Fig. 12: hip and knee angles [deg] over the gait cycle for the
    simplified and WECC controllers, transparency (solid) and haptic
    rendering (dashed), one representative subject."""
    with figure_style():
        fig, ax = new_figure(1, 2, (11, 4))
        for j, joint in enumerate(("hip", "knee")):
            for exp, ls in (("transparency", "-"), ("haptic", "--")):
                by = by_condition(analyses, exp, representative)
                for c in CONDITION_ORDER:
                    if c == "no-drive":
                        continue
                    curves, _ = pooled_curves(by.get(c, []), "q", joint)
                    if curves.shape[0]:
                        _band(ax[0, j], np.degrees(curves), color(c),
                              f"{condition_name(c)}, {exp}", ls)
            ax[0, j].set_xlim(0, 100)
            ax[0, j].set_xlabel(GAIT_CYCLE_LABEL)
            ax[0, j].set_ylabel("exo joint angle, measured [deg] "
                                "(hip + flexion, knee − flexion)")
            ax[0, j].set_title(JOINT_TITLES[joint])
        if ax[0, 0].get_legend_handles_labels()[0]:  # no complete cycle: no curve
            ax[0, 0].legend()
        fig.suptitle("Joint angles (Fig. 12), mean ± SD over cycles"
                     + (f", subject {representative}" if representative else ""))
        return save(fig, path)


def human_effort_figure(table: pd.DataFrame, path: str | Path, *, unit: str,
                        pairwise_p: Mapping[str, Mapping[tuple[str, str], float]]
                        | None = None) -> Path:
    """Fig. 6 stand-in: the person's mean |joint torque| per cycle,
    normalised (column ``effort_norm``), boxes over cycles per joint and
    condition with the trial means as dots and Tukey HSD stars from
    ``pairwise_p[joint]`` (a test on the trial means); ``table`` holds
    whole-cycle rows of the transparency trials."""
    joints = [j for j in ("hip", "knee", "ankle") if (table["joint"] == j).any()]
    conds = [c for c in CONDITION_ORDER if (table["condition"] == c).any()]
    with figure_style():
        fig, ax = new_figure(1, 1, (8, 4.2))
        a = ax[0, 0]
        w = 0.8 / max(1, len(conds))
        for k, joint in enumerate(joints):
            d = table[table["joint"] == joint].copy()
            d["_adj"] = remove_intersubject_variability(d, "effort_norm")
            means = trial_means(d, "_adj")
            pos = {c: k + (i - (len(conds) - 1) / 2) * w
                   for i, c in enumerate(conds)}
            for c in conds:
                vals = d.loc[d["condition"] == c, "_adj"].to_numpy()
                _box_or_points(a, vals, pos[c], w * 0.8, color(c))
                m = means.loc[means["condition"] == c, "_adj"].to_numpy()
                a.plot(np.full(m.size, pos[c]), m, "o", ms=3.5, mfc="white",
                       mec="k", mew=0.8, zorder=5)
            pairs = (pairwise_p or {}).get(joint, {})
            if pairs:
                top = float(d["_adj"].max())
                _pair_stars(a, pairs, pos, conds, top, abs(top) or 1.0)
        a.set_xticks(range(len(joints)), [JOINT_TITLES[j] for j in joints])
        a.set_xlabel("the person's joint")
        a.set_ylabel("person's mean |joint torque| per cycle, "
                     f"ground truth [{unit}]")
        a.set_title("Human effort during transparency (simulation stand-in "
                    "for the EMG of Fig. 6)\n"
                    + textwrap.fill(BOX_NOTE + _stars_note(pairwise_p), 110),
                    fontsize=8)
        lo, hi = a.get_ylim()
        a.set_ylim(lo, hi + 0.15 * (hi - lo))
        handles = condition_handles(conds, alpha=BOX_ALPHA)
        a.legend(handles=handles, loc="upper center", ncol=len(handles))
        return save(fig, path)


__all__ = ["pooled_curves", "interaction_figure", "desired_torque_figure",
           "hip_power_figure", "gamma_figure", "joint_position_figure",
           "human_effort_figure", "trial_means",
           "style"]

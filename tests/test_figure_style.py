"""The figures' one look: every axis names its quantity and unit, one colour
per condition in every figure, significance marks only from a test on
independent samples, the sweep axes' units."""

import re

import matplotlib
import numpy as np
import pandas as pd
import pytest
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.colors import to_hex

from exo_drake.experiments.protocol import figures, style
from exo_drake.experiments.protocol.report import write_report
from exo_drake.experiments.protocol.trial_analysis import (TrialMeta,
                                                           analyze_trial)
from exo_drake.experiments.batch import sweep_report
from exo_drake.logs.synthetic import Levels, synthetic_log

UNIT = re.compile(r"\[[^\]]+\]")


def _categorical(axis) -> bool:
    """An axis whose ticks are named categories (gait phases, joints):
    named, no unit to give."""
    texts = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
    return bool(texts) and all(re.search(r"[A-Za-z]", t) for t in texts)


def _axes_labels_ok(fig) -> list[str]:
    """The labels of every visible axis that lack a unit in brackets (a
    categorical axis needs a name only)."""
    bad = []
    fig.canvas.draw()
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for axis, label in ((ax.xaxis, ax.get_xlabel()),
                            (ax.yaxis, ax.get_ylabel())):
            if _categorical(axis):
                if not label:
                    bad.append("(empty categorical)")
            elif not UNIT.search(label):
                bad.append(label or "(empty)")
    return bad


def _condition_colors(fig) -> dict[str, set[str]]:
    """condition -> the colours its legend entries are drawn in."""
    names = {style.condition_name(c): c for c in style.CONDITION_ORDER}
    out: dict[str, set[str]] = {}
    for ax in fig.axes:
        leg = ax.get_legend()
        entries = []
        if leg is not None:
            entries = list(zip(leg.legend_handles, [t.get_text() for t in
                                                    leg.get_texts()]))
        for h, text in entries:
            cond = next((c for n, c in names.items() if text.startswith(n)), None)
            if cond is None:
                continue
            if isinstance(h, Patch):
                col = h.get_facecolor()
            elif isinstance(h, Line2D):
                col = h.get_color()
            else:
                continue
            out.setdefault(cond, set()).add(to_hex(col))
    return out


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """The report's figures of 3 conditions x 1 subject x 3 trials
    (synthetic logs, whole-body estimate = 0.8 x the truth), kept as Figure
    objects, for both sample units of the tests."""
    analyses = []
    for c, level in (("no-drive", 10.0), ("simplified", 12.0), ("wecc", 6.0)):
        for k in range(3):
            lv = Levels(tau_true={"hip": (level + 0.3 * k, 4.0), "knee": (5.0, 2.0)},
                        human={"hip": (20.0, 8.0), "knee": (10.0, 5.0)})
            log, _ = synthetic_log(duration=14.0, levels=lv, seed=k)
            log["tau_int_estimate_wb"] = 0.8 * log["tau_int_true"]
            analyses.append(analyze_trial(log, TrialMeta("transparency", c,
                                                         "s1", k, 70.0)))
    out = {}
    for unit in ("trial", "cycle"):
        figs = {}
        saved = figures.save

        def keep(fig, path, **kw):
            figs[path.name] = fig
            return saved(fig, path, **kw)
        figures.save = keep
        try:
            write_report(tmp_path_factory.mktemp(unit), analyses,
                         statistics=unit)
        finally:
            figures.save = saved
        out[unit] = figs
    return out


def test_report_figures_name_their_quantity_and_unit(drawn):
    figs = drawn["trial"]
    assert {"fig5_transparency.png", "fig6_human_effort.png",
            "fig9_hip_power.png", "fig12_joint_positions.png"} <= set(figs)
    for name, fig in figs.items():
        assert _axes_labels_ok(fig) == [], name
    fig5 = figs["fig5_transparency.png"]
    labels = " ".join(ax.get_ylabel() for ax in fig5.axes)
    # Fig. 5 on the paper's basis with the ground truth beside it
    assert "paper's basis (whole-body estimate)" in labels
    assert "ground truth" in labels
    assert len(fig5.axes) == 8   # (curves + boxes) x (basis, truth) x 2 joints


def test_one_colour_per_condition_in_every_figure(drawn):
    seen: dict[str, set[str]] = {}
    for fig in drawn["trial"].values():
        for c, cols in _condition_colors(fig).items():
            seen.setdefault(c, set()).update(cols)
    assert set(seen) == {"no-drive", "simplified", "wecc"}
    for c, cols in seen.items():
        assert cols == {style.PALETTE[c]}, (c, cols)


def _stars(fig) -> int:
    return sum(t.get_text() in ("*", "**", "***") for ax in fig.axes
               for t in ax.texts)


def test_stars_only_from_a_test_on_trial_means(drawn):
    # per-trial means, 3 trials a condition: Tukey ran, the 4 Nm-level
    # gaps between the conditions (3 Nm x 3 trials, SD 0.3 Nm) are marked
    assert _stars(drawn["trial"]["fig5_transparency.png"]) > 0
    # pooled cycles (pseudo-replication): no marks at all
    assert _stars(drawn["cycle"]["fig5_transparency.png"]) == 0
    assert _stars(drawn["cycle"]["fig6_human_effort.png"]) == 0


def test_palette_has_a_slot_for_the_closed_chain_condition():
    assert style.CLOSED_CHAIN == "wecc-closed-chain"
    assert style.CLOSED_CHAIN in style.CONDITION_ORDER
    cols = [style.PALETTE[c] for c in style.CONDITION_ORDER]
    assert len(set(cols)) == len(cols) == 4
    assert style.condition_name("wecc") == "WECC (c3)"


@pytest.mark.parametrize("field, unit", [
    ("cuffs.thigh.stiffness", "N/m"),
    ("cuffs.trunk_brace.torsional_stiffness", "N m/rad"),
    ("cuffs.thigh.stiffness+cuffs.shank.stiffness", "N/m"),
    ("person.joint_stiffness", "N m/(rad kg)"),
    ("sensors.torque_noise_std", "Nm"),
    ("params.virtual_mass_single.thigh", "kg"),
    ("plant_config.time_step", "s"),
    ("cuffs.thigh.stiffness+sensors.torque_noise_std", None),
    ("controller.kind", None),
])
def test_field_units(field, unit):
    assert style.field_unit(field) == unit
    label = style.field_label(field)
    assert label.startswith(field) and UNIT.search(label)


def test_sweep_figure_axes_have_units(tmp_path, monkeypatch):
    rows = []
    for k, v in enumerate((1000.0, 5000.0, 20000.0)):
        rows.append({"point": f"p{k}", "status": "ok", "controller": "wecc",
                     "drive": "on", "cuffs.thigh.stiffness": v,
                     **{f"paper_basis_nm_per_kg.{j}.{p}": 0.1 + 1e-5 * v
                        for j in ("hip", "knee") for p in ("stance", "swing")},
                     **{f"interaction_torque_nm_per_kg.{j}.{p}.true": 0.3
                        for j in ("hip", "knee") for p in ("stance", "swing")}})
    kept = {}
    saved = style.save

    def keep(fig, path, **kw):
        kept["fig"] = fig
        return saved(fig, path, **kw)
    monkeypatch.setattr(style, "save", keep)
    assert sweep_report._figure(pd.DataFrame(rows), "cuffs.thigh.stiffness",
                                tmp_path / "f.png")
    fig = kept["fig"]
    xlabels = [ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()]
    assert xlabels and all(x == "cuffs.thigh.stiffness [N/m]" for x in xlabels)
    assert all(UNIT.search(ax.get_ylabel()) for ax in fig.axes
               if ax.get_ylabel())
    colours = {to_hex(line.get_color()) for ax in fig.axes for line in ax.lines}
    assert colours == {style.PALETTE["wecc"]}
    styles = {line.get_linestyle() for ax in fig.axes for line in ax.lines
              if line.get_label() and not line.get_label().startswith("_")}
    assert styles == {"--", "-"}   # the paper's basis dashed, truth solid


def test_figure_style_leaves_global_rcparams_alone():
    before = dict(matplotlib.rcParams)
    with style.figure_style():
        assert matplotlib.rcParams["axes.grid"] is True
    assert dict(matplotlib.rcParams) == before
    assert np.isfinite(figures.X).all()

"""ANOVA, Tukey HSD and inter-subject adjustment (exo_drake.experiments.protocol.statistics);
the test unit (per-trial means vs pooled cycles) and data that cannot be
tested."""

import numpy as np
import pandas as pd
import pytest

from exo_drake.experiments.protocol.statistics import (TukeyResult,
                                                       anova_two_way,
                                                       compare_conditions,
                                                       hsd_ordering,
                                                       remove_intersubject_variability,
                                                       tukey_hsd)

LABELS = {"no-drive": "c1", "simplified": "c2", "wecc": "c3"}


def _data(effects, subjects, n=40, sd=0.01, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for c, m in effects.items():
        for s, o in subjects.items():
            for _ in range(n):
                rows.append({"condition": c, "subject": s,
                             "value": m + o + sd * rng.standard_normal()})
    return pd.DataFrame(rows)


def test_table_vi_like_effects_are_found_and_ordered():
    # Hip/stance of Table VI: c1 0.13, c2 0.16, c3 0.08, subjects offset.
    df = _data({"no-drive": 0.13, "simplified": 0.16, "wecc": 0.08},
               {"s1": 0.0, "s2": 0.03, "s3": -0.02})
    r = compare_conditions(df, "value", ["no-drive", "simplified", "wecc"],
                           labels=LABELS, unit="cycle")
    assert r.p_condition < 1e-6
    assert r.ordering == "c3 < c1 < c2"
    # After removing inter-subject variability the condition mean is the
    # pooled mean (offsets average to 0.0033 over three equal subjects)
    # and the SD is the within-cell noise (0.01), not the subject spread.
    assert r.mean["wecc"] == pytest.approx(0.08 + 0.01 / 3, abs=0.003)
    assert r.sd["wecc"] == pytest.approx(0.01, rel=0.2)
    assert r.n["wecc"] == 120
    # Subject effect is in the two-way table too.
    tab = r.anova.table
    assert tab.loc["C(subj)", "PR(>F)"] < 1e-6
    assert "C(cond):C(subj)" in tab.index


def test_no_effect_gives_large_p_and_comma_ordering():
    df = _data({"simplified": 0.07, "wecc": 0.07, "no-drive": 0.07},
               {"s1": 0.0, "s2": 0.02}, seed=4)
    r = compare_conditions(df, "value", ["no-drive", "simplified", "wecc"],
                           labels=LABELS, unit="cycle")
    assert r.p_condition > 0.05
    assert "<" not in r.ordering and r.ordering.count(",") == 2


def test_interaction_only_effect():
    # Condition effect reverses between subjects: interaction significant.
    rows = _data({"simplified": 0.0, "wecc": 0.0}, {"s1": 0.0, "s2": 0.0}, seed=2)
    bump = np.where((rows.condition == "wecc") == (rows.subject == "s1"), 0.05, 0.0)
    rows["value"] += bump
    res = anova_two_way(rows, "value")
    assert res.table.loc["C(cond):C(subj)", "PR(>F)"] < 1e-6


def test_single_subject_falls_back_to_one_way():
    df = _data({"simplified": 0.14, "wecc": 0.07}, {"s1": 0.0})
    res = anova_two_way(df, "value")
    assert res.formula == "y ~ C(cond)"
    assert res.p_condition < 1e-6


def test_intersubject_removal_formula():
    df = pd.DataFrame({"condition": ["a"] * 4 + ["b"] * 2,
                       "subject": ["s1", "s1", "s2", "s2", "s1", "s2"],
                       "value": [1.0, 3.0, 10.0, 14.0, 5.0, 7.0]})
    adj = remove_intersubject_variability(df, "value")
    # a: cell means 2 and 12, condition mean 7 -> [6, 8, 5, 9];
    # b: cells 5 and 7, condition mean 6 -> [6, 6].
    assert adj.tolist() == pytest.approx([6.0, 8.0, 5.0, 9.0, 6.0, 6.0])


def test_tukey_pairs_and_ordering_string():
    df = _data({"no-drive": 0.25, "simplified": 0.14, "wecc": 0.07},
               {"s1": 0.0, "s2": 0.01})
    tk = tukey_hsd(df, "value")
    assert tk.significant("wecc", "no-drive")
    assert tk.pairs[("no-drive", "wecc")][0] == pytest.approx(-0.18, abs=0.005)
    means = {"no-drive": 0.25, "simplified": 0.14, "wecc": 0.07}
    assert hsd_ordering(means, tk, LABELS) == "c3 < c2 < c1"


def test_ordering_reports_non_neighbour_pairs():
    # a ~ b, b ~ c but a < c: the chain "a, b, c" gets "; a < c".
    tk = TukeyResult({("a", "b"): (0.1, 0.3, False), ("a", "c"): (0.2, 0.01, True),
                      ("b", "c"): (0.1, 0.3, False)}, 0.05)
    assert hsd_ordering({"a": 1.0, "b": 2.0, "c": 3.0}, tk) == "a, b, c; a < c"


def _trials(effects, subjects, *, trials=3, cycles=20, trial_sd=0.01,
            cycle_sd=0.001, seed=0):
    """Cycles grouped in trials: each trial has its own offset (a person
    walks a little differently each time), its cycles scatter around it."""
    rng = np.random.default_rng(seed)
    rows = []
    for c, m in effects.items():
        for s, o in subjects.items():
            for k in range(trials):
                off = trial_sd * rng.standard_normal()
                for _ in range(cycles):
                    rows.append({"condition": c, "subject": s, "trial": k,
                                 "value": m + o + off
                                 + cycle_sd * rng.standard_normal()})
    return pd.DataFrame(rows)


def test_pooled_cycles_are_pseudo_replication():
    # the 0.257 vs 0.258: 0.001 apart, trials scatter by 0.01
    df = _trials({"simplified": 0.257, "wecc": 0.258}, {"s1": 0.0, "s2": 0.01},
                 seed=5)
    cyc = compare_conditions(df, "value", ["simplified", "wecc"], unit="cycle")
    tri = compare_conditions(df, "value", ["simplified", "wecc"])
    # 240 cycles tested as independent: "significant"; 12 trial means: not
    assert cyc.p_condition < 1e-3 and tri.p_condition > 0.05
    assert tri.unit == "trial" and tri.n_test == {"simplified": 6, "wecc": 6}
    assert tri.n == {"simplified": 120, "wecc": 120}   # descriptive: cycles
    assert tri.mean == cyc.mean and tri.anova.formula == "y ~ C(cond) * C(subj)"
    # a real effect (0.02, twice the trial scatter) survives the trial unit
    big = _trials({"simplified": 0.257, "wecc": 0.277}, {"s1": 0.0, "s2": 0.01},
                  seed=5)
    assert compare_conditions(big, "value", ["simplified", "wecc"]).p_condition \
        < 0.01


def test_one_trial_one_subject_no_test_but_tables():
    # `--subjects 1 --trials 1`: no residual degrees of freedom
    df = _trials({"no-drive": 0.2, "simplified": 0.3, "wecc": 0.1}, {"s1": 0.0},
                 trials=1, cycles=3)
    r = compare_conditions(df, "value", ["no-drive", "simplified", "wecc"],
                           labels=LABELS)
    assert np.isnan(r.p_condition) and r.ordering == "" and r.tukey is None
    assert "no residual degrees of freedom" in r.note
    assert r.mean["wecc"] == pytest.approx(0.1, abs=0.01) and r.n["wecc"] == 3
    d = r.to_dict()
    assert d["p_condition"] is None and d["test_note"] == r.note


def test_one_trial_two_subjects_uses_the_additive_model():
    df = _trials({"simplified": 0.3, "wecc": 0.1},
                 {"s1": 0.0, "s2": 0.02, "s3": -0.01}, trials=1)
    r = compare_conditions(df, "value", ["simplified", "wecc"])
    assert r.anova.formula == "y ~ C(cond) + C(subj)"   # 2 residual dof
    assert r.p_condition < 0.01


def test_identical_trials_are_not_tested():
    # a deterministic simulation: every trial of a condition the same
    rows = []
    for c, m in {"simplified": 0.257, "wecc": 0.258}.items():
        for k in range(3):
            for i in range(10):
                rows.append({"condition": c, "subject": "s1", "trial": k,
                             "value": m + 0.001 * np.sin(i)})
    df = pd.DataFrame(rows)
    r = compare_conditions(df, "value", ["simplified", "wecc"])
    assert np.isnan(r.p_condition) and "identical" in r.note
    # pooled cycles would call it significant
    assert compare_conditions(df, "value", ["simplified", "wecc"],
                              unit="cycle").p_condition < 0.05

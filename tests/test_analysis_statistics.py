"""ANOVA, Tukey HSD and inter-subject adjustment (exo_drake.analysis.statistics)."""

import numpy as np
import pandas as pd
import pytest

from exo_drake.analysis.statistics import (TukeyResult, anova_two_way,
                                           compare_conditions, hsd_ordering,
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
                           labels=LABELS)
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
                           labels=LABELS)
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

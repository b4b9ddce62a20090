"""Statistics as Section IV-C: two-way ANOVA, Tukey's HSD, display
adjustment for inter-subject variability (statsmodels).

* :func:`anova_two_way`: ``value ~ C(condition) * C(subject)``, ``anova_lm(typ=2)``
  (additive or one-way when no residual degrees of freedom are left);
* :func:`remove_intersubject_variability`: ``x' = x - mean(c, s) + mean(c)``;
* :func:`tukey_hsd` on ``x'``, :func:`hsd_ordering` as ``"c3 < c1 < c2"``.

Test unit (``unit``): ``"trial"`` (default, per-trial means: cycles of one
trial are not independent) or ``"cycle"`` (the paper's pooling). With no
degrees of freedom or identical data no test runs and
:attr:`ConditionComparison.note` says why; nothing raises.
"""

from __future__ import annotations

import dataclasses as dc
import warnings
from itertools import combinations
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from statsmodels.formula.api import ols
from statsmodels.stats.anova import anova_lm
from statsmodels.stats.multicomp import pairwise_tukeyhsd


@dc.dataclass
class AnovaResult:
    """p and F of the condition effect and the full ANOVA table."""

    p_condition: float
    f_condition: float
    table: pd.DataFrame
    formula: str


@dc.dataclass
class TukeyResult:
    """Pairwise HSD: ``pairs[(a, b)] = (mean_b - mean_a, p_adj, reject)``."""

    pairs: dict[tuple[str, str], tuple[float, float, bool]]
    alpha: float

    def significant(self, a: str, b: str) -> bool:
        key = (a, b) if (a, b) in self.pairs else (b, a)
        return bool(self.pairs[key][2])

    def p(self, a: str, b: str) -> float:
        key = (a, b) if (a, b) in self.pairs else (b, a)
        return float(self.pairs[key][1])


UNITS = ("trial", "cycle")


class NoTest(ValueError):
    """The data cannot be tested (the message says why)."""


@dc.dataclass
class ConditionComparison:
    """Everything one row of Table VI / VIII needs."""

    conditions: list[str]
    mean: dict[str, float]
    sd: dict[str, float]
    n: dict[str, int]
    p_condition: float
    ordering: str
    tukey: TukeyResult | None
    anova: AnovaResult | None
    unit: str = "trial"
    n_test: dict[str, int] = dc.field(default_factory=dict)
    note: str = ""           # why no test (or no post-hoc) was run

    def to_dict(self) -> dict:
        return {
            "mean": self.mean, "sd": self.sd, "n": self.n,
            "test_unit": self.unit, "n_test": self.n_test,
            "test_note": self.note or None,
            "p_condition": _json_float(self.p_condition),
            "formula": self.anova.formula if self.anova else None,
            "ordering": self.ordering,
            "tukey": None if self.tukey is None else [
                {"a": a, "b": b, "meandiff": _json_float(d),
                 "p_adj": _json_float(p), "reject": bool(r)}
                for (a, b), (d, p, r) in self.tukey.pairs.items()],
        }


def _json_float(x: float) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _clean(df: pd.DataFrame, value: str, condition: str,
           subject: str) -> pd.DataFrame:
    for c in (value, condition, subject):
        if c not in df.columns:
            raise ValueError(f"data: missing column {c!r}")
    d = df[[value, condition, subject]].copy()
    d = d[np.isfinite(d[value].astype(float))]
    d[condition] = d[condition].astype(str)
    d[subject] = d[subject].astype(str)
    d = d.rename(columns={value: "y", condition: "cond", subject: "subj"})
    return d


def _formula(d: pd.DataFrame) -> str:
    """The richest model with residual degrees of freedom (module doc);
    :class:`NoTest` if there is none."""
    n, nc, ns = len(d), d["cond"].nunique(), d["subj"].nunique()
    cells = len(d[["cond", "subj"]].drop_duplicates())
    if ns > 1 and n - cells >= 1:
        return "y ~ C(cond) * C(subj)"
    if ns > 1 and n - (nc + ns - 1) >= 1:
        return "y ~ C(cond) + C(subj)"
    if n - nc >= 1:
        return "y ~ C(cond)"
    raise NoTest(f"{n} data points for {nc} conditions and {ns} subject(s) "
                 "leave no residual degrees of freedom")


def anova_two_way(df: pd.DataFrame, value: str, *, condition: str = "condition",
                  subject: str = "subject") -> AnovaResult:
    """Two-way ANOVA with interaction, type-2 sums of squares (module doc;
    the additive or one-way model when the data leave no residual degrees
    of freedom for it). Raises :class:`NoTest` for data that cannot be
    tested (module doc)."""
    d = _clean(df, value, condition, subject)
    if d["cond"].nunique() < 2:
        raise NoTest("fewer than two conditions")
    formula = _formula(d)
    y = d["y"].to_numpy(dtype=float)
    if np.ptp(y) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
        # Constant data: no effect (least squares would return F from
        # rounding noise).
        return AnovaResult(1.0, 0.0, pd.DataFrame(), formula)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        model = ols(formula, data=d).fit()
        sst = float(np.sum((y - y.mean()) ** 2))
        if float(model.ssr) <= 1e-20 * sst:
            raise NoTest("the data points of each condition (and subject) "
                         "are identical: no variance to test against")
        table = anova_lm(model, typ=2)
    row = table.loc["C(cond)"]
    p, f = float(row["PR(>F)"]), float(row["F"])
    if not (np.isfinite(p) and np.isfinite(f)):
        raise NoTest(f"the ANOVA gave p = {p}, F = {f}")
    return AnovaResult(p, f, table, formula)


def remove_intersubject_variability(df: pd.DataFrame, value: str, *,
                                    condition: str = "condition",
                                    subject: str = "subject") -> pd.Series:
    """``x - mean(condition, subject) + mean(condition)`` (module doc);
    returned with ``df``'s index."""
    x = df[value].astype(float)
    cell = x.groupby([df[condition], df[subject]]).transform("mean")
    cond = x.groupby(df[condition]).transform("mean")
    return x - cell + cond


def tukey_hsd(df: pd.DataFrame, value: str, *, condition: str = "condition",
              subject: str = "subject", alpha: float = 0.05,
              adjusted: bool = True) -> TukeyResult:
    """Tukey's HSD between conditions (statsmodels ``pairwise_tukeyhsd``)."""
    d = df[np.isfinite(df[value].astype(float))]
    y = (remove_intersubject_variability(d, value, condition=condition,
                                         subject=subject)
         if adjusted else d[value].astype(float))
    groups = d[condition].astype(str).to_numpy()
    sizes = pd.Series(groups).value_counts()
    if len(sizes) < 2 or sizes.min() < 2:
        raise NoTest("Tukey's HSD needs at least two data points per "
                     f"condition, got {dict(sizes)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = pairwise_tukeyhsd(y.to_numpy(), groups, alpha=alpha)
    if not np.all(np.isfinite(np.asarray(res.pvalues, dtype=float))):
        raise NoTest("Tukey's HSD gave no p values (no variance within "
                     "the conditions)")
    names = [str(g) for g in res.groupsunique]
    pairs = {}
    for k, (i, j) in enumerate(combinations(range(len(names)), 2)):
        pairs[(names[i], names[j])] = (float(res.meandiffs[k]),
                                       float(res.pvalues[k]),
                                       bool(res.reject[k]))
    return TukeyResult(pairs, alpha)


def hsd_ordering(means: Mapping[str, float], tukey: TukeyResult,
                 labels: Mapping[str, str] | None = None) -> str:
    """The paper's ordering string (module doc), e.g. ``"c3 < c1 < c2"``."""
    lab = dict(labels or {})
    name = lambda c: lab.get(c, c)  # noqa: E731
    order = sorted(means, key=lambda c: means[c])
    parts = [name(order[0])]
    lt_after = []  # True if '<' follows position i
    for a, b in zip(order, order[1:]):
        sig = tukey.significant(a, b)
        lt_after.append(sig)
        parts.append((" < " if sig else ", ") + name(b))
    text = "".join(parts)
    extra = []
    for i, j in combinations(range(len(order)), 2):
        if j == i + 1 or not tukey.significant(order[i], order[j]):
            continue
        if not any(lt_after[i:j]):
            extra.append(f"{name(order[i])} < {name(order[j])}")
    if extra:
        text += "; " + "; ".join(extra)
    return text


def trial_means(df: pd.DataFrame, value: str, *, condition: str = "condition",
                subject: str = "subject", trial: str = "trial") -> pd.DataFrame:
    """One row per (condition, subject, trial): the mean of ``value`` over
    that trial's rows (its cycles, both legs)."""
    if trial not in df.columns:
        raise ValueError(f"data: missing column {trial!r} (needed for "
                         "unit='trial')")
    d = df[np.isfinite(df[value].astype(float))]
    return (d.groupby([condition, subject, trial], as_index=False)[value]
            .mean())


def compare_conditions(df: pd.DataFrame, value: str,
                       conditions: Sequence[str], *,
                       condition: str = "condition", subject: str = "subject",
                       labels: Mapping[str, str] | None = None,
                       alpha: float = 0.05, posthoc: bool = True,
                       unit: str = "trial", trial: str = "trial"
                       ) -> ConditionComparison:
    """One table row: adjusted mean (SD) per condition over the rows of
    ``df`` (cycles), ANOVA p of the condition effect and (``posthoc``) the
    Tukey HSD ordering, tested on per-trial means (``unit="trial"``, the
    column ``trial`` numbering the trials of a subject) or on the rows
    themselves (``"cycle"``; module doc).

    Conditions in ``conditions`` without data get NaN / 0 and are left out
    of the tests; with fewer than two conditions, or data that cannot be
    tested, p is NaN and ``note`` says why.
    """
    if unit not in UNITS:
        raise ValueError(f"unit: one of {UNITS}, got {unit!r}")
    d = df[df[condition].astype(str).isin([str(c) for c in conditions])]
    d = d[np.isfinite(d[value].astype(float))].copy()
    present = [c for c in conditions if (d[condition].astype(str) == str(c)).any()]
    mean, sd, n = {}, {}, {}
    if len(d):
        adj = remove_intersubject_variability(d, value, condition=condition,
                                              subject=subject)
        for c in conditions:
            sel = adj[d[condition].astype(str) == str(c)]
            mean[c] = float(sel.mean()) if len(sel) else float("nan")
            sd[c] = float(sel.std(ddof=1)) if len(sel) > 1 else float("nan")
            n[c] = int(len(sel))
    else:
        for c in conditions:
            mean[c], sd[c], n[c] = float("nan"), float("nan"), 0
    p, anova, tk, ordering, note = float("nan"), None, None, "", ""
    test = (trial_means(d, value, condition=condition, subject=subject,
                        trial=trial) if unit == "trial" and len(d) else d)
    n_test = {c: int((test[condition].astype(str) == str(c)).sum())
              for c in conditions}
    if len(present) < 2:
        note = "no test: fewer than two conditions with data"
    else:
        try:
            anova = anova_two_way(test, value, condition=condition,
                                  subject=subject)
            p = anova.p_condition
        except NoTest as e:
            note = f"no test: {e}"
        except Exception as e:  # statsmodels on degenerate data
            note = f"no test: the ANOVA failed ({type(e).__name__}: {e})"
        if posthoc and anova is not None:
            try:
                tk = tukey_hsd(test, value, condition=condition,
                               subject=subject, alpha=alpha)
                ordering = hsd_ordering({c: mean[c] for c in present}, tk,
                                        labels)
            except NoTest as e:
                note = f"no post-hoc test: {e}"
            except Exception as e:
                note = (f"no post-hoc test: Tukey's HSD failed "
                        f"({type(e).__name__}: {e})")
    return ConditionComparison(list(conditions), mean, sd, n, p, ordering, tk,
                               anova, unit, n_test, note)

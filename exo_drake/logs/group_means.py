"""Grouped means of plain rows (dicts), equal bit for bit to pandas'
``DataFrame.groupby(by)[columns].mean()``, so the per-cycle metrics a trial
writes (:mod:`exo_drake.logs.metrics`) need no pandas."""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence


def group_means(rows: Iterable[Mapping], by: Sequence[str],
                columns: Sequence[str]) -> dict[tuple, dict[str, float]]:
    """Mean of each of ``columns`` over the rows of each group of equal
    ``by`` values, NaN skipped (NaN where a group has no other value): the
    numbers of pandas' ``DataFrame.groupby(by)[columns].mean()``,
    bit for bit, so ``metrics.json`` is the same with or without a
    DataFrame. pandas sums each group in row order with Kahan's
    compensated summation (the compensation reset to 0 where it is NaN,
    i.e. after an infinite value) and divides by the count;
    ``tests/test_analysis_metrics.py`` checks the equality on random
    values with NaN and infinities."""
    acc: dict[tuple, list] = {}
    for row in rows:
        key = tuple(row[b] for b in by)
        state = acc.setdefault(key, [[0.0, 0.0, 0] for _ in columns])
        for st, col in zip(state, columns):
            val = float(row[col])
            if val != val:                  # NaN: skipped
                continue
            y = val - st[1]
            t = st[0] + y
            comp = t - st[0] - y
            st[1] = 0.0 if comp != comp else comp
            st[0] = t
            st[2] += 1
    return {key: {col: (st[0] / st[2] if st[2] else math.nan)
                  for st, col in zip(state, columns)}
            for key, state in acc.items()}

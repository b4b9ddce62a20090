"""The per-cycle metrics of one trial log as pandas tables, for the
analyses (the protocol's report, statistics and export): the rows of
:func:`exo_drake.logs.metrics.cycle_rows`,
:func:`~exo_drake.logs.metrics.human_effort_rows` and
:func:`~exo_drake.logs.metrics.window_rows`, from a log or from the rows an
experiment's worker returned (``*_frame``). Kept apart from
``logs/metrics.py`` so that a trial process, which only writes
``metrics.json``, and an experiment's worker, which returns the rows, do not
import pandas (docs/performance.md, "Lean trial processes")."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.config.params import ExoParams
from exo_drake.logs.metrics import (CYCLE_COLUMNS, EFFORT_COLUMNS,
                                    WINDOW_COLUMNS, cycle_rows,
                                    human_effort_rows, window_rows)
from exo_drake.logs.segmentation import Segmentation, SegmentationConfig


def cycles_frame(rows: Sequence[Mapping]) -> pd.DataFrame:
    """Rows of :func:`~exo_drake.logs.metrics.cycle_rows` as a table
    (columns ``CYCLE_COLUMNS``)."""
    return pd.DataFrame(rows, columns=list(CYCLE_COLUMNS))


def effort_frame(rows: Sequence[Mapping]) -> pd.DataFrame:
    """Rows of :func:`~exo_drake.logs.metrics.human_effort_rows` as a
    table (columns ``EFFORT_COLUMNS``)."""
    return pd.DataFrame(rows, columns=list(EFFORT_COLUMNS))


def windows_frame(rows: Sequence[Mapping]) -> pd.DataFrame:
    """Rows of :func:`~exo_drake.logs.metrics.window_rows` as a table
    (columns ``WINDOW_COLUMNS``)."""
    return pd.DataFrame(rows, columns=list(WINDOW_COLUMNS))


def cycle_table(log: Mapping[str, np.ndarray], body_mass: float,
                seg: Segmentation | None = None, *,
                config: SegmentationConfig | None = None,
                discard_s: float | None = None,
                params: ExoParams | None = None) -> pd.DataFrame:
    """:func:`~exo_drake.logs.metrics.cycle_rows` as a table: one row per
    (leg, cycle, joint, phase), columns ``CYCLE_COLUMNS``."""
    return cycles_frame(cycle_rows(log, body_mass, seg, config=config,
                                   discard_s=discard_s, params=params))


def human_effort_table(log: Mapping[str, np.ndarray],
                       seg: Segmentation | None = None, *,
                       config: SegmentationConfig | None = None,
                       discard_s: float | None = None) -> pd.DataFrame:
    """:func:`~exo_drake.logs.metrics.human_effort_rows` as a table
    (columns ``EFFORT_COLUMNS``)."""
    return effort_frame(human_effort_rows(log, seg, config=config,
                                          discard_s=discard_s))


def window_table(log: Mapping[str, np.ndarray], body_mass: float,
                 seg: Segmentation | None = None, *,
                 config: SegmentationConfig | None = None,
                 discard_s: float | None = None) -> pd.DataFrame:
    """:func:`~exo_drake.logs.metrics.window_rows` as a table: one row per
    (leg, cycle, joint, window), columns ``WINDOW_COLUMNS``."""
    return windows_frame(window_rows(log, body_mass, seg, config=config,
                                     discard_s=discard_s))

"""The per-cycle metrics of one trial log as pandas tables, for the
analyses (the protocol's report, statistics and export): the rows of
:func:`exo_drake.logs.metrics.cycle_rows` and
:func:`~exo_drake.logs.metrics.human_effort_rows`. Kept apart from
``logs/metrics.py`` so that a trial process, which only writes
``metrics.json``, does not import pandas (docs/performance.md, "Lean trial
processes")."""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd

from exo_drake.config.params import ExoParams
from exo_drake.logs.metrics import (CYCLE_COLUMNS, EFFORT_COLUMNS,
                                    WINDOW_COLUMNS, cycle_rows,
                                    human_effort_rows, window_rows)
from exo_drake.logs.segmentation import Segmentation, SegmentationConfig


def cycle_table(log: Mapping[str, np.ndarray], body_mass: float,
                seg: Segmentation | None = None, *,
                config: SegmentationConfig | None = None,
                discard_s: float | None = None,
                params: ExoParams | None = None) -> pd.DataFrame:
    """:func:`~exo_drake.logs.metrics.cycle_rows` as a table: one row per
    (leg, cycle, joint, phase), columns ``CYCLE_COLUMNS``."""
    return pd.DataFrame(cycle_rows(log, body_mass, seg, config=config,
                                   discard_s=discard_s, params=params),
                        columns=list(CYCLE_COLUMNS))


def human_effort_table(log: Mapping[str, np.ndarray],
                       seg: Segmentation | None = None, *,
                       config: SegmentationConfig | None = None,
                       discard_s: float | None = None) -> pd.DataFrame:
    """:func:`~exo_drake.logs.metrics.human_effort_rows` as a table
    (columns ``EFFORT_COLUMNS``)."""
    return pd.DataFrame(human_effort_rows(log, seg, config=config,
                                          discard_s=discard_s),
                        columns=list(EFFORT_COLUMNS))


def window_table(log: Mapping[str, np.ndarray], body_mass: float,
                 seg: Segmentation | None = None, *,
                 config: SegmentationConfig | None = None,
                 discard_s: float | None = None) -> pd.DataFrame:
    """:func:`~exo_drake.logs.metrics.window_rows` as a table: one row per
    (leg, cycle, joint, window), columns ``WINDOW_COLUMNS``."""
    return pd.DataFrame(window_rows(log, body_mass, seg, config=config,
                                    discard_s=discard_s),
                        columns=list(WINDOW_COLUMNS))

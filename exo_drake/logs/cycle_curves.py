"""Time-normalised gait-cycle curves (Figs. 5, 7-10, 12): any signal over
0..100 % of each cycle, sampled (:func:`normalized_cycle`) or averaged over
1 % bins (:func:`binned_cycle`), pooled over cycles and legs
(:func:`cycle_curves`; the signals of :func:`exo_drake.logs.metrics.
signal`)."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from exo_drake.logs.metrics import signal
from exo_drake.logs.segmentation import LEGS, Cycle, Segmentation


def normalized_cycle(x: np.ndarray, c: Cycle, n_points: int = 101) -> np.ndarray:
    """``x`` over cycle ``c`` resampled to ``n_points`` at 0..100 % of the
    cycle (linear interpolation in sample index, end sample = next heel
    strike)."""
    seg = np.asarray(x, dtype=float)[c.start:c.end + 1]
    if c.end >= np.shape(x)[0]:
        seg = np.asarray(x, dtype=float)[c.start:c.end]
    src = np.linspace(0.0, 1.0, seg.shape[0])
    return np.interp(np.linspace(0.0, 1.0, n_points), src, seg)


def binned_cycle(x: np.ndarray, c: Cycle, n_points: int = 101) -> np.ndarray:
    """``x`` over cycle ``c`` at 0..100 % of the cycle, each point the mean
    of ``x`` (linear between samples) over its bin of 100/(n_points - 1) %
    of the cycle, centred on the point: the curve a 1 % grid can show.

    :func:`normalized_cycle` samples the signal at the grid points; a cycle
    of ~500 samples then shows every fifth sample, so a transient of a
    few samples appears as an isolated spike -- always at 0 and 100 %
    when it follows the heel strike that both ends of the window are
    (WECC's estimate answers the heel-strike impact for ~3 ticks). The
    bins of 0 % and 100 % are centred on the two heel strikes and reach
    into the neighbouring cycles (clipped at the ends of the log), so the
    two ends are averaged the same way as every other point."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    # the integral of the piecewise-linear signal from sample 0 to u
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]))])

    def integral(u: np.ndarray) -> np.ndarray:
        i = np.minimum(np.floor(u).astype(int), n - 2)
        f = u - i
        return cum[i] + x[i] * f + 0.5 * (x[i + 1] - x[i]) * f * f

    centre = c.start + (c.end - c.start) * np.linspace(0.0, 1.0, n_points)
    half = 0.5 * (c.end - c.start) / (n_points - 1)
    lo = np.clip(centre - half, 0.0, n - 1.0)
    hi = np.clip(centre + half, 0.0, n - 1.0)
    width = hi - lo
    mean = (integral(hi) - integral(lo)) / np.where(width > 0, width, 1.0)
    return np.where(width > 0, mean,
                    np.interp(centre, np.arange(n, dtype=float), x))


def cycle_curves(log: Mapping[str, np.ndarray], seg: Segmentation, name: str,
                 joint: str, body_mass: float | None = None, *,
                 legs: tuple[str, ...] = LEGS,
                 n_points: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Time-normalised curves of signal ``name`` over every valid cycle of
    ``legs`` (pooled, :func:`binned_cycle`): returns (curves (n_cycles,
    n_points), stance fractions (n_cycles,))."""
    curves, fr = [], []
    for leg in legs:
        x = signal(log, name, leg, joint, body_mass)
        for c in seg.cycles_of(leg):
            curves.append(binned_cycle(x, c, n_points))
            fr.append(c.stance_fraction())
    if not curves:
        return np.zeros((0, n_points)), np.zeros(0)
    return np.vstack(curves), np.asarray(fr)

"""Cycle-averaged curves at the cycle boundaries (Figs. 5, 7-10, 12 and the
replay plot): no spike at 0 and 100 % of the gait cycle.

WECC's estimate answers the heel-strike impact with a transient of ~3
control ticks (default simulate: +0.3 Nm/kg at the hip, 9 ms, against a
curve that changes by < 0.03 Nm/kg per 1 % of the cycle). Both ends of a
cycle window are heel strikes, and sampling the signal at the 1 % grid
points put the transient's full height on exactly 0 and 100 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_drake.logs.cycle_curves import (binned_cycle, cycle_curves,
                                         normalized_cycle)
from exo_drake.logs.segmentation import Cycle, segment
from exo_drake.logs.synthetic import synthetic_log

A = 0.3      # Nm/kg, height of the heel-strike transient
TICKS = 3    # its length in control ticks
B = 0.1      # Nm/kg, amplitude of the smooth part (a cosine over the cycle)


@pytest.fixture(scope="module")
def log_and_seg():
    log, _ = synthetic_log(duration=20.0)
    seg = segment(log, discard_s=0.0)
    hs0 = seg.events["left"].heel_strikes[0]
    i = np.arange(len(log["t"]))
    x = B * np.cos(2 * np.pi * (i - hs0) / 1000)  # cycles of 1000 samples
    for hs in seg.events["left"].heel_strikes:
        x[hs:hs + TICKS] += A
    return x, seg


def _curve(fn, x, seg):
    return np.mean([fn(x, c) for c in seg.cycles_of("left")], axis=0)


def test_boundary_values_continuous_with_their_neighbours(log_and_seg):
    x, seg = log_and_seg
    cycles = seg.cycles_of("left")
    assert len(cycles) >= 5 and all(c.end - c.start == 1000 for c in cycles)
    m = _curve(binned_cycle, x, seg)
    # 1000 samples per cycle: a 1 % bin is 10 samples, the bins of 0 and
    # 100 % (centred on the heel strikes) hold the 3 ticks of the transient
    # and 7 without: A * 3/10 above the smooth curve, and A * 3/10 is also
    # the most a point can differ from its neighbour's (whose bin misses the
    # transient), plus the smooth part's step per 1 % (2 pi B / 100).
    smooth_step = 2 * np.pi * B / 100
    tol = A * TICKS / 10 + smooth_step + 1e-9
    assert abs(m[0] - m[1]) <= tol and abs(m[100] - m[99]) <= tol
    assert m[0] == pytest.approx(m[100], abs=1e-12)  # the same heel strike
    # the interior is the cosine averaged over its bins
    k = np.arange(5, 96)
    exact = B * np.cos(2 * np.pi * k / 100) * np.sinc(1 / 100)
    np.testing.assert_allclose(m[k], exact, atol=1e-5)
    # The grid-point sampling the figures used put the whole transient on
    # 0 and 100 %: that curve fails the same bound.
    old = _curve(normalized_cycle, x, seg)
    assert old[0] - old[1] == pytest.approx(A + B * (1 - np.cos(0.02 * np.pi)),
                                            abs=1e-9)
    assert abs(old[0] - old[1]) > tol


def test_cycle_curves_pool_the_binned_curves(log_and_seg):
    x, seg = log_and_seg
    log = {"q": np.column_stack([np.zeros_like(x), x, np.zeros((x.size, 3))])}
    curves, _ = cycle_curves(log, seg, "q", "hip", legs=("left",))
    np.testing.assert_allclose(curves.mean(axis=0), _curve(binned_cycle, x, seg))


def test_a_bin_wider_than_the_log_edge_is_clipped():
    x = np.arange(101, dtype=float)
    c = Cycle("left", 0, 50, 100)
    m = binned_cycle(x, c)
    # a ramp's bin mean is its centre, except where the bin is cut by the
    # log's ends: 0 % covers [0, 0.5], 100 % [99.5, 100]
    assert m[0] == pytest.approx(0.25) and m[100] == pytest.approx(99.75)
    np.testing.assert_allclose(m[1:100], np.arange(1, 100))

"""station/periodic_spline.py and station/periodic_smoothing.py compute what
scipy's ``CubicSpline(..., bc_type="periodic")`` (with its ``PPoly``
derivatives and evaluation) and ``gaussian_filter1d(..., mode="wrap")``
compute, bit for bit, so the person's reference -- and every walk -- is
the same without importing scipy.interpolate, scipy.optimize and
scipy.ndimage in a trial (docs/performance.md, issue 27; a trial's modules:
tests/test_trial_imports.py)."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from exo_drake.station.periodic_smoothing import (gaussian_kernel,
                                                  smooth_periodic)
from exo_drake.station.periodic_spline import PeriodicCubicSpline, _gtsv


def _data(rng, n, m, even):
    if even:   # the reference's knots: n − 1 samples of a period, + T
        period = rng.uniform(0.5, 3.0)
        x = np.append(np.arange(n - 1) * period / (n - 1), period)
    else:
        x = np.cumsum(rng.uniform(0.01, 1.0, n)) - rng.uniform()
    y = rng.standard_normal((n, m)) * rng.uniform(0.01, 100.0)
    y[-1] = y[0]
    return x, y


def _same(a, b):
    return a.shape == b.shape and np.array_equal(a, b)


@pytest.mark.parametrize("even", [True, False])
def test_the_spline_is_scipys_bit_for_bit(even):
    rng = np.random.default_rng(7 + even)
    for _ in range(60):
        n, m = int(rng.integers(4, 400)), int(rng.integers(1, 28))
        x, y = _data(rng, n, m, even)
        ours, theirs = PeriodicCubicSpline(x, y), CubicSpline(
            x, y, axis=0, bc_type="periodic")
        assert _same(ours.x, theirs.x) and _same(ours.c, theirs.c)
        # at the knots, inside, outside the period (wrapped), a scalar
        t = np.concatenate([x, rng.uniform(x[0] - 7, x[-1] + 7, 64)])
        for nu in (0, 1, 2):
            a = ours if nu == 0 else ours.derivative(nu)
            b = theirs if nu == 0 else theirs.derivative(nu)
            assert _same(a.c, b.c)
            assert _same(a(t), b(t))
            assert _same(a(float(t[-1])), b(float(t[-1])))
            t2 = t[:2 * (t.size // 2)].reshape(2, -1)
            assert _same(a(t2), b(t2))


def test_uneven_knots_take_dgtsvs_row_swaps():
    # a long interval after two short ones: in the second row the entry
    # below the pivot, h_2 = 7.0, outweighs the pivot 2 (h_0 + h_1) = 0.8
    # (less after the first elimination), so dgtsv swaps the rows
    x = np.array([0.0, 0.2, 0.4, 7.4, 7.6, 7.8, 8.0])
    dx = np.diff(x)
    assert dx[2] > 2 * (dx[0] + dx[1])
    y = np.random.default_rng(3).standard_normal((7, 3))
    y[-1] = y[0]
    assert _same(PeriodicCubicSpline(x, y).c,
                 CubicSpline(x, y, axis=0, bc_type="periodic").c)


def test_the_band_solve_is_a_solve():
    rng = np.random.default_rng(11)
    n = 9
    dl, du = rng.uniform(0.1, 3, n - 1), rng.uniform(0.1, 3, n - 1)
    d = rng.uniform(0.1, 3, n)
    a = np.diag(d) + np.diag(du, 1) + np.diag(dl, -1)
    b = rng.standard_normal((n, 2))
    np.testing.assert_allclose(a @ _gtsv(dl, d, du, b), b, atol=1e-9)


@pytest.mark.parametrize("x, y, field", [
    (np.arange(3.0), np.zeros((3, 1)), "knots"),
    (np.array([0.0, 1.0, 1.0, 2.0]), np.zeros((4, 1)), "increasing"),
    (np.arange(4.0), np.arange(4.0).reshape(4, 1), "periodic"),
    (np.arange(4.0), np.zeros(4), "shape"),
])
def test_bad_spline_data_is_a_clear_error(x, y, field):
    with pytest.raises(ValueError, match=field):
        PeriodicCubicSpline(x, y)


def test_the_smoothing_is_scipys_bit_for_bit():
    rng = np.random.default_rng(5)
    for sigma in (0.3, 1.0, 2.5, 8.0, 33.3, 120.0):   # radius beyond n too
        for shape in ((1200, 9), (50, 3), (17,)):
            q = rng.standard_normal(shape) * 3.0
            assert _same(smooth_periodic(q, sigma),
                         gaussian_filter1d(q, sigma, axis=0, mode="wrap"))


def test_the_smoothing_kernel_sums_to_one_and_keeps_a_constant():
    w = gaussian_kernel(4.0)
    assert w.shape == (2 * 16 + 1,)   # radius ⌊4 σ + ½⌋ = 16
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(smooth_periodic(np.full((40, 2), 2.5), 4.0),
                               2.5, rtol=1e-14)
    with pytest.raises(ValueError, match="sigma"):
        smooth_periodic(np.zeros(5), 0.0)

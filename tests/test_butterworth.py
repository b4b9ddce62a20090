"""exo_drake/logs/butterworth.py computes what scipy.signal's butter,
group_delay and filtfilt compute, bit for bit (so the controller's filters,
the logs and the metrics are the same as with scipy), without importing
scipy.signal (a trial's modules: tests/test_trial_imports.py)."""

import numpy as np
import pytest
import scipy.signal as ss

from exo_drake.logs import butterworth as bw

RNG = np.random.default_rng(20261225)


def _same(x, y) -> bool:
    return x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 6])
def test_the_design_is_scipys_bit_for_bit(order):
    for wn in np.concatenate((RNG.uniform(1e-4, 0.999, 200), [0.06, 0.5])):
        b, a = bw.butter_lowpass(order, wn)
        sb, sa = ss.butter(order, wn)
        assert _same(b, sb) and _same(a, sa), wn
    # in Hz at a sampling rate: the controller's 5 and 10 Hz at 3 ms
    for fc, period in ((5.0, 0.003), (10.0, 0.003), (*RNG.uniform(1, 150, 1),
                                                      0.003)):
        b, a = bw.butter_lowpass(order, fc, fs=1.0 / period)
        sb, sa = ss.butter(order, fc, btype="low", fs=1.0 / period)
        assert _same(b, sb) and _same(a, sa), fc
    # unit gain at DC (sum b = sum a), a monic denominator
    b, a = bw.butter_lowpass(order, 0.2)
    assert a[0] == 1.0 and b.sum() == pytest.approx(a.sum(), rel=1e-12)


def test_bad_designs_name_the_field():
    with pytest.raises(ValueError, match="order: must be a positive integer"):
        bw.butter_lowpass(0, 0.2)
    with pytest.raises(ValueError, match=r"cutoff: .* got 200.0 Hz at fs = "
                       r"333.3 Hz"):
        bw.butter_lowpass(2, 200.0, fs=333.3)


@pytest.mark.parametrize("order", [1, 2, 4])
@pytest.mark.parametrize("shape", [(400,), (900, 5)])
def test_zero_phase_filtering_is_scipys_bit_for_bit(order, shape):
    for wn in RNG.uniform(0.01, 0.9, 8):
        b, a = ss.butter(order, wn)
        x = RNG.standard_normal(shape).cumsum(axis=0)
        for padlen in (None, 0, 7):
            y = bw.filtfilt(b, a, x, padlen=padlen)
            assert _same(y, ss.filtfilt(b, a, x, axis=0, padlen=padlen))
    with pytest.raises(ValueError, match="greater than padlen, which is 15"):
        bw.filtfilt(*ss.butter(4, 0.1), np.zeros(15))


def test_the_group_delay_is_scipys():
    for order in (1, 2):
        for fc in RNG.uniform(1, 100, 10):
            b, a = ss.butter(order, fc, fs=1 / 0.003)
            for w in RNG.uniform(0.001, 3.0, 3):
                assert bw.group_delay(b, a, w) == float(
                    ss.group_delay((b, a), w=[w])[1][0])
    # a first-order low-pass at 10 Hz, 3 ms, b0 (1 + z^-1) / (1 - p z^-1):
    # at DC the zero at -1 delays by 1/2 sample, the pole p by p / (1 - p)
    # (5.29 samples in all)
    b, a = bw.butter_lowpass(1, 10.0, fs=1 / 0.003)
    p = -a[1]
    assert bw.group_delay(b, a, 1e-6) == pytest.approx(0.5 + p / (1 - p),
                                                        rel=1e-6)

"""The low-pass filters of the controller blocks: designed once, stepped by
one compiled function.

* :func:`design_lowpass`: a Butterworth low-pass (b, a) of order 1 or 2,
  ``scipy.signal.butter(order, cutoff, fs=1/period)``, bit for bit
  (:func:`exo_drake.logs.butterworth.butter_lowpass`; bilinear transform,
  pre-warped: the -3 dB point is exactly at the cutoff). Used by the haptic
  reference (Section IV-B, 5 Hz) and the measured-acceleration estimate
  (Section II-C, 10 Hz).
* :func:`df2t_core`: one direct-form-II-transposed step of such a filter
  for n channels at once, the delay line ``z`` (order x n, row-major, flat)
  in the caller's discrete state.
* :func:`lowpass_coefficient`: a of the first-order recursion
  y[k] = a y[k−1] + (1 − a) r[k] (the estimate conditioning).
"""

from __future__ import annotations

import math

import numpy as np

from exo_drake.dynamics.jit import C1, R1, Tuple, config_array, core, kernel
from exo_drake.logs.butterworth import butter_lowpass

ORDERS = (1, 2)


def design_lowpass(cutoff_hz: float, period: float,
                   order: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Butterworth low-pass (b, a) at ``cutoff_hz`` sampled at 1/period
    (``scipy.signal.lfilter`` takes them as they are)."""
    if order not in ORDERS:
        raise ValueError(f"filter_order: must be 1 or 2, got {order}")
    if not (math.isfinite(cutoff_hz) and 0 < cutoff_hz < 0.5 / period):
        raise ValueError(f"cutoff_hz: must be in (0, {0.5 / period:g}) Hz "
                         f"(below Nyquist), got {cutoff_hz}")
    b, a = butter_lowpass(order, cutoff_hz, fs=1.0 / period)
    return config_array(b), config_array(a)


def lowpass_coefficient(cutoff_hz: float, dt: float) -> float:
    """a of y[k] = a y[k−1] + (1 − a) r[k]; 0 (no filtering) for a cutoff
    <= 0."""
    if not cutoff_hz > 0.0:
        return 0.0
    return math.exp(-2.0 * math.pi * float(cutoff_hz) * float(dt))


@core
def df2t_core(b, a, x, z):
    """One step of the filter (b, a) for the n channels of ``x``: delay
    line ``z`` (order x n, flat) -> (y (n), new delay line (flat))."""
    n = x.shape[0]
    order = b.shape[0] - 1
    y = np.empty(n)
    z_new = np.empty(order * n)
    for i in range(n):
        yi = b[0] * x[i] + z[i]
        y[i] = yi
        for j in range(order):
            nxt = z[(j + 1) * n + i] if j + 1 < order else 0.0
            z_new[j * n + i] = b[j + 1] * x[i] - a[j + 1] * yi + nxt
    return y, z_new


lowpass_step = kernel(Tuple((C1, C1))(R1, R1, R1, R1))(df2t_core)

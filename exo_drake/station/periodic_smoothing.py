"""Zero-phase Gaussian smoothing of a periodic signal: the person's
reference samples over one stride (:mod:`exo_drake.station.gait_reference`),
computed operation for operation as ``scipy.ndimage.gaussian_filter1d(q,
sigma, axis=0, mode="wrap")`` 1.17 does: the same numbers bit for bit
(tests/test_periodic_spline.py). Importing ``scipy.ndimage`` costs a trial
process 6.5 MB for this one call (docs/performance.md, issue 27).

The kernel is scipy's: radius ⌊4σ + ½⌋, exp(−x²/2σ²) normalised by its
sum; symmetric, so each output is w₀ q_i + Σ_{j=r..1} (q_{i−j} + q_{i+j}) w_j
in that order (``NI_Correlate1D``'s symmetric branch), the signal wrapped
around its ends.
"""

from __future__ import annotations

import numpy as np

TRUNCATE = 4.0   # the kernel's radius in standard deviations (scipy's default)


def gaussian_kernel(sigma: float) -> np.ndarray:
    """The normalised Gaussian weights at −r .. r (scipy's
    ``_gaussian_kernel1d`` of order 0)."""
    radius = int(TRUNCATE * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (sigma * sigma) * x ** 2)
    return phi / phi.sum()


def smooth_periodic(q: np.ndarray, sigma: float) -> np.ndarray:
    """``q`` (n, ...) smoothed along axis 0 by a Gaussian of ``sigma``
    samples (> 0), the signal periodic in n."""
    if not sigma > 0:
        raise ValueError(f"smoothing sigma: must be > 0 samples, got {sigma}")
    q = np.asarray(q, dtype=float)
    w = gaussian_kernel(sigma)[::-1]
    r = w.shape[0] // 2
    n = q.shape[0]
    ext = q[np.arange(-r, n + r) % n]
    out = ext[r:r + n] * w[r]
    for j in range(-r, 0):
        out += (ext[r + j:r + j + n] + ext[r - j:r - j + n]) * w[r + j]
    return out

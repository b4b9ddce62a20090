"""Butterworth low-pass filters: the design, its group delay, and zero-phase
filtering, computed as ``scipy.signal.butter``, ``group_delay`` and
``filtfilt`` (odd padding) compute them, operation for operation, so the
results are equal bit for bit (tests/test_butterworth.py holds them to
scipy on many cutoffs, orders and signals).

Why not scipy.signal itself: importing it imports ``scipy.stats`` (its peak
finding), 23 MB of resident memory in every trial process, which designs
the controller's filters when it builds and filters the logged rates for
the metrics at its end (docs/performance.md, "A trial without numba").
The recursion is one compiled kernel, the Direct Form II transposed loop of
scipy's ``lfilter`` (``_lfilter.cc``: the same order of additions).
"""

from __future__ import annotations

import math

import numpy as np

from exo_drake.dynamics.jit import C2, R1, R2, kernel


def _poly(roots: np.ndarray) -> np.ndarray:
    """The monic polynomial of ``roots`` (highest power first), by repeated
    convolution; real if the roots come in conjugate pairs (scipy's
    ``_polyutils.poly``)."""
    a = np.ones((1,), dtype=roots.dtype)
    one = np.ones_like(roots[0])
    for zero in roots:
        a = np.convolve(a, np.stack((one, -zero)), mode="full")
    if np.iscomplexobj(a):
        r = np.asarray(roots, dtype=np.complex128)
        if np.all(np.sort(np.imag(r)) == np.sort(np.imag(np.conj(r)))):
            a = np.asarray(np.real(a), copy=True)
    return a


def butter_lowpass(order: int, cutoff: float,
                   fs: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the digital Butterworth low-pass of ``order`` at ``cutoff``
    (Hz with the sampling rate ``fs``; else a fraction of Nyquist): the
    analog prototype's poles, the cutoff pre-warped, the bilinear transform
    (``scipy.signal.butter(order, cutoff, fs=fs)``)."""
    if int(order) != order or order < 1:
        raise ValueError(f"order: must be a positive integer, got {order}")
    wn = np.asarray(cutoff, dtype=np.float64)
    if fs is not None:
        wn = wn / (float(fs) / 2)
    if not 0.0 < float(wn) < 1.0:
        raise ValueError("cutoff: must be between 0 and the Nyquist "
                         f"frequency, got {cutoff}"
                         + ("" if fs is None else f" Hz at fs = {fs} Hz"))
    n = int(order)
    # the analog prototype (buttap): no zeros, poles on the unit circle
    z = np.asarray([], dtype=np.float64)
    m = np.arange(-n + 1, n, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * n))
    k = 1.0
    # pre-warped to the cutoff (lp2lp_zpk), then the bilinear transform at
    # fs = 2 (bilinear_zpk)
    wo = float(2 * 2.0 * np.tan(np.pi * wn / 2.0))
    degree = p.shape[0] - z.shape[0]
    z, p, k = wo * z, wo * p, k * wo ** degree
    fs2 = 2.0 * 2.0
    z_z = np.concatenate(((fs2 + z) / (fs2 - z), -np.ones(degree)))
    p_z = (fs2 + p) / (fs2 - p)
    k_z = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    # zeros, poles and gain to the transfer function (zpk2tf)
    gain = np.atleast_1d(np.asarray(k_z, dtype=np.result_type(
        np.real(z_z), np.real(p_z), k_z)))
    b = np.multiply(gain, _poly(z_z))
    a = np.atleast_1d(np.asarray(_poly(p_z)))
    return b, a


def group_delay(b: np.ndarray, a: np.ndarray, w: float) -> float:
    """Group delay [samples] of the filter (b, a) at ``w`` rad/sample
    (``scipy.signal.group_delay((b, a), w=[w])``)."""
    b, a = np.atleast_1d(b), np.atleast_1d(a)
    ws = 2 * math.pi * np.atleast_1d(float(w)) / (2 * math.pi)
    c = np.convolve(b, np.conjugate(a[::-1]))
    cr = c * np.arange(c.size)
    z = np.exp(-1j * ws)
    num = np.polyval(cr[::-1], z)
    den = np.polyval(c[::-1], z)
    gd = np.real(num / den) - a.size + 1
    return float(gd[0]) if np.isfinite(gd[0]) else 0.0


@kernel(C2(R1, R1, R2, R2))
def lfilter_columns(b, a, x, zi):
    """Each column of ``x`` (samples along axis 0) through the filter
    (b, a), its delay line starting at that column of ``zi`` (order x
    columns): Direct Form II transposed, the coefficients divided by a[0],
    each delay updated as (z[k+1] + x b[k]) - y a[k], as scipy's
    ``lfilter``."""
    nt = max(b.shape[0], a.shape[0])
    bb = np.zeros(nt)
    aa = np.zeros(nt)
    bb[:b.shape[0]] = b
    aa[:a.shape[0]] = a
    a0 = aa[0]
    for i in range(nt):
        bb[i] /= a0
        aa[i] /= a0
    y = np.empty((x.shape[0], x.shape[1]))
    delay = np.empty(max(nt - 1, 1))
    for j in range(x.shape[1]):
        for k in range(nt - 1):
            delay[k] = zi[k, j]
        for t in range(x.shape[0]):
            xn = x[t, j]
            if nt > 1:
                yn = delay[0] + bb[0] * xn
                for k in range(nt - 2):
                    delay[k] = delay[k + 1] + xn * bb[k + 1] - yn * aa[k + 1]
                delay[nt - 2] = xn * bb[nt - 1] - yn * aa[nt - 1]
            else:
                yn = xn * bb[0]
            y[t, j] = yn
    return y


def _lfilter_zi(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The delay line of the filter's step response's steady state
    (``scipy.signal.lfilter_zi``)."""
    while a.shape[0] > 1 and a[0] == 0.0:
        a = a[1:]
    if a[0] != 1.0:
        b = b / a[0]
        a = a / a[0]
    n = max(a.shape[0], b.shape[0])
    if a.shape[0] < n:
        a = np.concatenate((a, np.zeros(n - a.shape[0], dtype=a.dtype)))
    elif b.shape[0] < n:
        b = np.concatenate((b, np.zeros(n - b.shape[0], dtype=b.dtype)))
    companion = np.zeros((n - 1, n - 1))      # scipy.linalg.companion(a)
    companion[0, :] = -a[1:] / (1.0 * a[0:1])
    companion[np.arange(1, n - 1), np.arange(0, n - 2)] = 1
    return np.linalg.solve(np.eye(n - 1) - companion.T, b[1:] - a[1:] * b[0])


def filtfilt(b: np.ndarray, a: np.ndarray, x: np.ndarray, *,
             padlen: int | None = None) -> np.ndarray:
    """``x`` filtered forward and backward along axis 0 (zero phase), its
    ends extended by odd reflection over ``padlen`` samples (default 3 x the
    filter's length), each pass starting in the steady state of its first
    sample (``scipy.signal.filtfilt(b, a, x, axis=0, padlen=padlen)``)."""
    b = np.atleast_1d(np.asarray(b, dtype=np.float64))
    a = np.atleast_1d(np.asarray(a, dtype=np.float64))
    x = np.asarray(x, dtype=np.float64)
    edge = 3 * max(len(a), len(b)) if padlen is None else int(padlen)
    if x.shape[0] <= edge:
        raise ValueError("The length of the input vector x must be greater "
                         f"than padlen, which is {edge}.")
    flat = x.reshape(x.shape[0], -1)
    if edge > 0:
        ext = np.concatenate((2 * flat[0:1] - flat[edge:0:-1], flat,
                              2 * flat[-1:] - flat[-2:-(edge + 2):-1]), axis=0)
    else:
        ext = flat
    zi = _lfilter_zi(b, a).reshape(-1, 1)
    y = lfilter_columns(b, a, ext, zi * ext[0:1])
    y = lfilter_columns(b, a, y[::-1], zi * y[-1:])[::-1]
    if edge > 0:
        y = y[edge:-edge]
    return y.reshape(x.shape)

"""The periodic cubic spline of the person's reference
(:mod:`exo_drake.station.gait_reference`, :mod:`exo_drake.station.person_reference`),
computed operation for operation as ``scipy.interpolate.CubicSpline(x, y,
axis=0, bc_type="periodic")`` 1.17 does, and evaluated as its ``PPoly``:
the same numbers bit for bit (tests/test_periodic_spline.py).

Why not scipy's: importing ``scipy.interpolate`` imports ``scipy.optimize``,
``scipy.special``, ``scipy.spatial`` and ``scipy.fft`` too, 24.5 MB of a
trial process's memory for two splines built once (docs/performance.md,
issue 27).

The first derivatives s at the knots solve the periodic tridiagonal system
of C² continuity: the (n−2)-unknown band system is solved twice (scipy's
``solve_banded((1, 1), ...)``, LAPACK's ``dgtsv``) and the last
unknown from the wrap-around row, as scipy does
(``scipy/interpolate/_cubic.py``). The pieces are the Hermite cubics of
the values and slopes: c[0] (x − x_i)³ + c[1] (x − x_i)² + c[2] (x − x_i) + c[3].
"""

from __future__ import annotations

import numpy as np


def _gtsv(dl: np.ndarray, d: np.ndarray, du: np.ndarray,
          b: np.ndarray) -> np.ndarray:
    """x of the tridiagonal system (sub-diagonal ``dl`` (n−1), diagonal
    ``d`` (n), super-diagonal ``du`` (n−1)) · x = ``b`` (n, m), as LAPACK's
    dgtsv computes it: Gaussian elimination with rows swapped where the
    entry below the pivot is larger (uneven knots; never for even ones),
    the swap's fill-in as a second super-diagonal in the back substitution."""
    dl, d, du, b = dl.copy(), d.copy(), du.copy(), b.copy()
    n = d.shape[0]
    du2 = np.zeros(max(n - 2, 0))
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):
            if d[i] == 0.0:
                raise np.linalg.LinAlgError("spline system: singular")
            fact = dl[i] / d[i]
            d[i + 1] = d[i + 1] - fact * du[i]
            b[i + 1] = b[i + 1] - fact * b[i]
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if i < n - 2:
                du2[i] = du[i + 1]
                du[i + 1] = -fact * du2[i]
            du[i] = temp
            temp = b[i].copy()
            b[i] = b[i + 1]
            b[i + 1] = temp - fact * b[i + 1]
    if d[n - 1] == 0.0:
        raise np.linalg.LinAlgError("spline system: singular")
    b[n - 1] = b[n - 1] / d[n - 1]
    if n > 1:
        b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - du2[i] * b[i + 2]) / d[i]
    return b


def _slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The knots' first derivatives (n, m) of the periodic spline through
    ``y`` (n, m), ``y[-1] == y[0]``, n > 3 (scipy's periodic branch)."""
    n = x.shape[0]
    dx = np.diff(x)
    dxr = dx.reshape(-1, 1)
    slope = np.diff(y, axis=0) / dxr
    # The banded system of i = 1 .. n−2, its first row the wrap-around.
    diag = np.zeros(n)
    upper = np.zeros(n)
    lower = np.zeros(n)
    diag[1:-1] = 2 * (dx[:-1] + dx[1:])
    upper[2:] = dx[:-1]
    lower[:-2] = dx[1:]
    b = np.empty((n, y.shape[1]))
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    diag, upper, lower, b = diag[:-1], upper[:-1], lower[:-1], b[:-1]
    diag[0] = 2 * (dx[-1] + dx[0])
    upper[1] = dx[-1]
    a_m1_0, a_m1_m2 = dx[-2], dx[-1]
    a_m1_m1 = 2 * (dx[-1] + dx[-2])
    a_m2_m1, a_0_m1 = dx[-3], dx[0]
    b[0] = 3 * (dxr[0] * slope[-1] + dxr[-1] * slope[0])
    b[-1] = 3 * (dxr[-1] * slope[-2] + dxr[-2] * slope[-1])
    # The condensed (n−2) system (scipy's ``Ac``), solved for two sides.
    dc, uc, lc = diag[:-1], upper[:-1], lower[:-1]
    b1 = b[:-1]
    b2 = np.zeros_like(b1)
    b2[0] = -a_0_m1
    b2[-1] = -a_m2_m1
    s1 = _gtsv(lc[:-1], dc, uc[1:], b1)
    s2 = _gtsv(lc[:-1], dc, uc[1:], b2)
    s_m1 = ((b[-1] - a_m1_0 * s1[0] - a_m1_m2 * s1[-1])
            / (a_m1_m1 + a_m1_0 * s2[0] + a_m1_m2 * s2[-1]))
    s = np.empty((n, y.shape[1]))
    s[:-2] = s1 + s_m1 * s2
    s[-2] = s_m1
    s[-1] = s[0]
    return s


class PeriodicCubicSpline:
    """``CubicSpline(x, y, axis=0, bc_type="periodic")`` of ``y`` (n, m)
    over the strictly increasing knots ``x`` (n), ``y[-1] == y[0]``, n > 3:
    attributes ``x`` (the breaks) and ``c`` (4, n−1, m), scipy's; called
    at a time or an array of times (wrapped into the period) it gives the
    values, (m) or (len, m)."""

    def __init__(self, x, y, *, c: np.ndarray | None = None):
        self.x = np.ascontiguousarray(x, dtype=float)
        if c is not None:
            self.c = c
            return
        y = np.asarray(y, dtype=float)
        n = self.x.shape[0]
        if self.x.ndim != 1 or n < 4:
            raise ValueError(f"spline knots: need at least 4, got {n}")
        if y.ndim != 2 or y.shape[0] != n:
            raise ValueError(f"spline values: need shape ({n}, m), got "
                             f"{y.shape}")
        dx = np.diff(self.x)
        if not np.all(dx > 0):
            raise ValueError("spline knots: must be strictly increasing")
        if not np.array_equal(y[0], y[-1]):
            raise ValueError("spline values: the last row must equal the "
                             "first (periodic)")
        s = _slopes(self.x, y)
        # The Hermite pieces (scipy's CubicHermiteSpline).
        dxr = dx.reshape(-1, 1)
        slope = np.diff(y, axis=0) / dxr
        t = (s[:-1] + s[1:] - 2 * slope) / dxr
        c = np.empty((4, n - 1, y.shape[1]))
        c[0] = t / dxr
        c[1] = (slope - s[:-1]) / dxr - t
        c[2] = s[:-1]
        c[3] = y[:-1]
        self.c = c

    def derivative(self, nu: int = 1) -> "PeriodicCubicSpline":
        """The ``nu``-th derivative (1 or 2), as scipy's ``PPoly``: the
        leading coefficients times the rising factorials."""
        if nu not in (1, 2):
            raise ValueError(f"spline derivative: nu must be 1 or 2, got {nu}")
        k = self.c.shape[0] - nu
        c = self.c[:k].copy()
        factor = np.array([float(np.prod(np.arange(j, j + nu)))
                           for j in range(k, 0, -1)])
        c *= factor.reshape(-1, 1, 1)
        return PeriodicCubicSpline(self.x, None, c=c)

    def __call__(self, t) -> np.ndarray:
        """The values at ``t`` wrapped into the period, each piece's
        polynomial summed from the constant term up (``PPoly``'s order)."""
        t = np.asarray(t, dtype=float)
        x0 = self.x[0]
        tt = x0 + (t.reshape(-1) - x0) % (self.x[-1] - x0)
        i = np.clip(np.searchsorted(self.x, tt, side="right") - 1, 0,
                    self.x.shape[0] - 2)
        s = (tt - self.x[i]).reshape(-1, 1)
        c = self.c
        k = c.shape[0]
        res = np.zeros((tt.shape[0], c.shape[2]))
        z = np.ones_like(s)
        for kp in range(k):
            res = res + c[k - kp - 1, i] * z * 1.0
            if kp < k - 1:
                z = z * s
        return res[0] if t.ndim == 0 else res.reshape(t.shape + (c.shape[2],))

"""Measured generalized accelerations q̈ from the measured rates, online
(the estimator's ``inertia="measured"``, Section VI).

    d[k] = (q̇[k] − q̇[k−1]) / Δt,      q̈[k] = LP(d)[k]

LP: a Butterworth low-pass at ``cutoff_hz`` (10 Hz, Section II-C) of
``order`` 2 (:func:`group_delay`: 24.0 ms at 3 ms). A first or non-finite
tick gives d = 0 / holds q̈; the output is never NaN. One implementation,
:func:`acceleration_step`, for the LeafSystem, the fused tick and the
offline :func:`acceleration_estimate`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (BasicVector, Context, DiscreteValues,
                                       ValueProducer)

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import C1, C2, R1, R2, Tuple, core, kernel, record
from exo_drake.control.blocks.filters import design_lowpass, df2t_core
from exo_drake.logs import butterworth

NQ = 5
DEFAULT_CUTOFF_HZ = 10.0
DEFAULT_ORDER = 2


class AccelerationConfig(NamedTuple):
    """The difference period and the low-pass (:meth:`make`)."""

    period: float    # Δt [s]
    b: np.ndarray    # Butterworth numerator (order + 1)
    a: np.ndarray    # denominator

    @classmethod
    def make(cls, period: float, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
             order: int = DEFAULT_ORDER) -> "AccelerationConfig":
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: must be a finite value > 0 s, "
                             f"got {period}")
        b, a = design_lowpass(cutoff_hz, float(period), order)
        return cls(float(period), b, a)

    @property
    def order(self) -> int:
        return len(self.b) - 1

    def held_size(self, n: int = NQ) -> int:
        """Size of the held state for ``n`` channels: [q̇ previous (n),
        q̈ output (n), started (1), filter delay line (order x n)]."""
        return 2 * n + 1 + self.order * n


ACCEL_T = record(AccelerationConfig, b=1, a=1)


def group_delay(cfg: AccelerationConfig, frequency_hz: float = 0.5) -> float:
    """Delay [s] of the estimate at ``frequency_hz``: the backward
    difference's Δt/2 plus the low-pass's group delay."""
    w = 2.0 * math.pi * frequency_hz * cfg.period  # rad/sample
    return (0.5 + butterworth.group_delay(cfg.b, cfg.a, w)) * cfg.period


@core
def acceleration_step(cfg, v, held):
    """One tick for the n channels of ``v``: (q̈ (n), new held state);
    ``held`` as :meth:`AccelerationConfig.held_size`."""
    n = v.shape[0]
    new = held.copy()
    ok = True
    for i in range(n):
        if not math.isfinite(v[i]):
            ok = False
    if not ok:
        new[2 * n] = 0.0                      # restart the difference
        return held[n:2 * n].copy(), new
    d = np.zeros(n)
    # No previous rate at the first tick (or after a bad one): d = 0 there.
    if held[2 * n] > 0.0:
        for i in range(n):
            d[i] = (v[i] - held[i]) / cfg.period
    y, z = df2t_core(cfg.b, cfg.a, d, held[2 * n + 1:])
    for i in range(n):
        new[i] = v[i]
        new[n + i] = y[i]
    new[2 * n] = 1.0
    new[2 * n + 1:] = z
    return y, new


acceleration_tick = kernel(Tuple((C1, C1))(ACCEL_T, R1, R1))(acceleration_step)


@kernel(C2(ACCEL_T, R2))
def _estimate_series(cfg, v):
    n = v.shape[1]
    out = np.empty((v.shape[0], n))
    held = np.zeros(2 * n + 1 + (cfg.b.shape[0] - 1) * n)
    for k in range(v.shape[0]):
        y, held = acceleration_step(cfg, v[k], held)
        out[k] = y
    return out


def acceleration_estimate(v_series, period: float, *,
                          cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                          order: int = DEFAULT_ORDER) -> np.ndarray:
    """The online estimate over a logged rate series (offline analysis):
    ``v_series`` (N, n) sampled every ``period`` s (e.g. a run log's ``v``
    at the control period) -> q̈ (N, n), row k what the controller's
    :class:`AccelerationEstimate` outputs at tick k."""
    v = np.ascontiguousarray(np.asarray(v_series, dtype=float))
    if v.ndim != 2:
        raise ValueError(f"v_series: must be (N, n), got shape {v.shape}")
    return _estimate_series(AccelerationConfig.make(
        period, cutoff_hz=cutoff_hz, order=order), v)


class AccelerationEstimate(ExoLeafSystem):
    """q̈ from q̇ (module docstring).

    .. pydrake_system::

        name: AccelerationEstimate
        input_ports:
        - v
        output_ports:
        - qdd

    Input ports:
        v (5): [θ̇0, LH, LK, RH, RK] [rad/s].
    Output ports:
        qdd (5): the low-passed difference [rad/s²] (direct feedthrough,
        cached on the input and the held state).

    Args:
        period: the control period Δt [s] (the periodic update and the
            difference).
        cutoff_hz, order: the low-pass (default 10 Hz, second order).
    """

    def __init__(self, period: float, *,
                 cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                 order: int = DEFAULT_ORDER) -> None:
        super().__init__()
        self._cfg = AccelerationConfig.make(period, cutoff_hz=cutoff_hz,
                                            order=order)
        self._step = acceleration_tick.entry()
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._i_held = self.DeclareDiscreteState(self._cfg.held_size(NQ))
        self._cache = self.DeclareCacheEntry(
            "acceleration estimate",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "qdd", NQ, self._out, prerequisites_of_calc={self._cache.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._cfg.period, offset_sec=0.0, update=self._update)

    @property
    def config(self) -> AccelerationConfig:
        return self._cfg

    def _calc(self, context: Context, value) -> None:
        value.set_value(self._step(
            self._cfg, self._v.Eval(context),
            context.get_discrete_state(self._i_held).get_value()))

    def _out(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._cache.Eval(context)[0])

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        xd.get_mutable_vector(self._i_held).SetFromVector(
            self._cache.Eval(context)[1])

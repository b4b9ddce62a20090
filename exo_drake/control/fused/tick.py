"""The LeafSystem shape both fused controller ticks share
(:class:`~exo_drake.control.fused.wecc.WeccTick`,
:class:`~exo_drake.control.fused.simplified.SimplifiedTick`).

One input port ``sensors`` (the SENSOR_PORTS of :mod:`exo_drake.ports`
concatenated in their order), one discrete state vector (output port
``state``), one periodic discrete update at the control period that
replaces the state by :meth:`FusedTick.tick`, and the direct-feedthrough
outputs ``tau_int_estimate`` (5) and ``fault`` (1) of one cached call of the
feedthrough kernel, ``feedthrough(config, u, x) -> [τ_int (5), fault]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (Context, DiscreteValues, LeafSystem,
                                       ValueProducer)

from exo_drake.ports import SENSOR_PORTS

NQ = 5


class FusedTick(LeafSystem):
    """A controller tick in one LeafSystem (module docstring).

    Args:
        config: the blocks' configuration the kernels take.
        period: the control period [s].
        initial_state: the default discrete state.
        update_kernel, feedthrough_kernel: :func:`exo_drake.dynamics.jit.kernel`
            functions; compiled (or loaded) here, not in the first tick.
            The default :meth:`tick` calls ``update_kernel(config, u, x,
            t)``.
    """

    def __init__(self, config: Any, *, period: float,
                 initial_state: np.ndarray, update_kernel,
                 feedthrough_kernel) -> None:
        super().__init__()
        self._cfg = config
        self._period = float(period)
        self._update_kernel = update_kernel.entry()
        self._feedthrough = feedthrough_kernel.entry()
        self._u = self.DeclareVectorInputPort(
            "sensors", sum(SENSOR_PORTS.values()))
        self._i_x = self.DeclareDiscreteState(initial_state)
        self.DeclareStateOutputPort("state", self._i_x)
        self._cache = self.DeclareCacheEntry(
            "tick feedthrough",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc_feedthrough),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        deps = {self._cache.ticket()}
        self.DeclareVectorOutputPort(
            "tau_int_estimate", NQ,
            lambda c, o: o.SetFromVector(self._cache.Eval(c)[:NQ]),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "fault", 1, lambda c, o: o.SetAtIndex(0, self._cache.Eval(c)[NQ]),
            prerequisites_of_calc=deps)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> Any:
        return self._cfg

    def _calc_feedthrough(self, context: Context, value) -> None:
        value.set_value(self._feedthrough(
            self._cfg, self._u.Eval(context),
            context.get_discrete_state_vector().get_value()))

    def tick(self, u: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """The new state vector after one tick at time ``t`` from the
        sensor vector ``u`` and the state ``x``."""
        return self._update_kernel(self._cfg, u, x, t)

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        xd.get_mutable_vector(0).SetFromVector(self.tick(
            self._u.Eval(context),
            context.get_discrete_state_vector().get_value(),
            context.get_time()))

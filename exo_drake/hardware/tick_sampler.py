"""TickSampler: what the controller used at each tick, for the logs.

Behind the LCM interface the decoder takes status k in an unrestricted
update at t_k, after a logger's publish at t_k. This system copies its
inputs into discrete state in a periodic discrete update (offset 0): the
values the controller's own discrete updates use at t_k, from the same
caches. A logger at ``period`` records tick k at t_{k+1} (one row late;
:mod:`exo_drake.runs.lockstep` shifts it).
"""

from __future__ import annotations

from typing import Mapping

from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem


class TickSampler(ExoLeafSystem):
    """Inputs and outputs ``name`` (size n) for every entry of ``sizes``;
    output = the input sampled by the periodic discrete update."""

    def __init__(self, sizes: Mapping[str, int], *, period: float) -> None:
        super().__init__()
        if not sizes:
            raise ValueError("sizes: need at least one signal")
        self._period = float(period)
        self._groups = {}
        for name, n in sizes.items():
            self.DeclareVectorInputPort(name, BasicVector(int(n)))
            idx = self.DeclareDiscreteState(int(n))
            self._groups[name] = idx
            self.DeclareStateOutputPort(name, idx)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    def _update(self, context, discrete_state) -> None:
        for name, idx in self._groups.items():
            discrete_state.get_mutable_vector(idx).SetFromVector(
                self.GetInputPort(name).Eval(context))

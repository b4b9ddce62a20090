"""TickSampler: what the controller used at each tick, for the logs.

A logger (``LogVectorOutput``) samples at *publish* events, and Drake runs
the publish events of time ``t_k`` before that time's updates. In the
directly wired simulation that is exactly what the controller computes
with at ``t_k`` (the station's sensors are zero-order holds updated at
``t_k`` as well). Behind the LCM interface it is not: the
:class:`~exo_drake.hardware.decoder.StatusDecoder` takes the new status in
an *unrestricted* update at ``t_k``, before the controller's discrete
updates of ``t_k`` -- so a logger at ``t_k`` would see the decoder's
previous message in the controller's direct-feedthrough outputs
(``tau_int_estimate``, ``fault``).

This system copies its vector inputs into its discrete state in a periodic
*discrete* update at ``period`` (offset 0): Drake evaluates the inputs
after the unrestricted updates of ``t_k`` and before any discrete state of
``t_k`` changes -- the very values the controller's own discrete updates
(QP, gait state machine) use at ``t_k``, from the same caches, so nothing
is computed twice. Output ``name`` is the value of tick ``t_k`` from
``t_k`` on; a logger at period ``period`` therefore records tick k at
``t_{k+1}`` (one row late; :func:`exo_drake.runs.lockstep` shifts it).
"""

from __future__ import annotations

from typing import Mapping

from pydrake.systems.framework import BasicVector, LeafSystem


class TickSampler(LeafSystem):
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

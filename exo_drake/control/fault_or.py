"""Bitwise OR of Fault masks (exo_drake.ports.Fault) carried as floats.

Input ports ``fault_0`` … ``fault_{n-1}`` (1 each), output ``fault`` (1):
the OR of the inputs' bits. A non-finite or negative input (never produced
by this project's systems) contributes no bits. Stateless, direct
feedthrough; the controller Diagrams export its output as ``fault``.
"""

from __future__ import annotations

import math

from pydrake.systems.framework import BasicVector, Context, LeafSystem


def fault_bits(x: float) -> int:
    """A Fault mask from its float encoding (0 for NaN/inf/negative)."""
    if not math.isfinite(x) or x < 0:
        return 0
    return int(round(x))


class FaultOr(LeafSystem):
    """OR of ``num_inputs`` fault masks (see the module docstring)."""

    def __init__(self, num_inputs: int) -> None:
        super().__init__()
        if num_inputs < 1:
            raise ValueError(f"num_inputs: must be >= 1, got {num_inputs}")
        self._ins = [self.DeclareVectorInputPort(f"fault_{i}", 1)
                     for i in range(num_inputs)]
        self.DeclareVectorOutputPort(
            "fault", 1, self._calc,
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context: Context, out: BasicVector) -> None:
        bits = 0
        for port in self._ins:
            bits |= fault_bits(float(port.Eval(context)[0]))
        out.SetAtIndex(0, float(bits))
